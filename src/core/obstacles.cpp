// The obstacles' signed distances to balls in C++: the closed forms of smoothik.geometry.shapes
// (each kind's `kernel`), for N balls and K obstacles of any mix of kinds in one call.
//
// smoothik.geometry.ObstacleBatch holds one ObstacleKernel when it runs on the compiled core; the
// NumPy kernels stay the reference (tests/test_obstacle_kernels.py compares the two, degenerate
// points included: a ball at a sphere's centre, on a capsule's or a cylinder's axis, on a
// cylinder's rim).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include "numpy_out.hpp"
#include "obstacles.hpp"
#include "placements.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using smoothik::In1;
using smoothik::In2;
using Kinds = smoothik::IndexIn;
using Out = smoothik::NumpyOut;

// a . b summed as NumPy's einsum sums three products here, (a0 b0 + a2 b2) + a1 b1: the NumPy
// kernels' own bits (they contract with einsum).
inline double dot3(const double* a, const double* b) {
  return (a[0] * b[0] + a[2] * b[2]) + a[1] * b[1];
}


// |v| and v / |v|, or the fallback direction where v is exactly zero (geometry.base.unit_last).
inline double unit(const double v[3], const double* fallback, double n[3]) {
  const double r = std::sqrt(dot3(v, v));
  for (int i = 0; i < 3; ++i) n[i] = r > 0.0 ? v[i] / r : fallback[i];
  return r;
}

}  // namespace

namespace smoothik {

// Signed distance of the point p to the obstacle and the unit normal from it toward p.
double obstacle_distance(int kind, const ObstacleParams& q, const double p[3], double n[3]) {
  switch (kind) {
    case kSphere: {
      const double v[3] = {p[0] - q[0], p[1] - q[1], p[2] - q[2]};
      return unit(v, &q[4], n) - q[3];
    }
    case kCapsule: {
      double w[3] = {p[0] - q[0], p[1] - q[1], p[2] - q[2]};
      const double t = std::min(std::max(dot3(w, &q[3]) * q[6], 0.0), 1.0);
      for (int i = 0; i < 3; ++i) w[i] -= t * q[3 + i];  // p minus its projection
      return unit(w, &q[8], n) - q[7];
    }
    case kCylinder: {
      const double w[3] = {p[0] - q[0], p[1] - q[1], p[2] - q[2]};
      const double* axis = &q[3];
      const double z = dot3(w, axis);
      const double radial[3] = {w[0] - z * axis[0], w[1] - z * axis[1], w[2] - z * axis[2]};
      double ur[3];
      const double rho = unit(radial, &q[8], ur);
      const double e_r = rho - q[6];
      const double e_z = std::abs(z) - q[7];
      const double sign = z >= 0.0 ? 1.0 : -1.0;  // the nearer cap
      const double cap[3] = {sign * axis[0], sign * axis[1], sign * axis[2]};
      if (std::min(e_r, e_z) > 0.0) {  // outside the side and the cap planes: the rim
        const double d = std::hypot(e_r, e_z);
        for (int i = 0; i < 3; ++i) n[i] = (e_r * ur[i] + e_z * cap[i]) / d;
        return d;
      }
      const bool side = e_r >= e_z;  // the side wins ties (as coal does)
      for (int i = 0; i < 3; ++i) n[i] = side ? ur[i] : cap[i];
      return std::max(e_r, e_z);
    }
    default: {  // half-space {x : normal . x <= offset}
      for (int i = 0; i < 3; ++i) n[i] = q[i];
      return dot3(p, &q[0]) - q[3];
    }
  }
}

ObstacleKernel::ObstacleKernel(const Kinds& kinds, const In2& params) {
  const size_t k = kinds.shape(0);
  if (params.shape(0) != k || params.shape(1) != kObstacleParams) {
    throw nb::value_error("params must be (K, 11), one row an obstacle");
  }
  kinds_.resize(k);
  params_.resize(k);
  for (size_t j = 0; j < k; ++j) {
    const int64_t kind = kinds.data()[j * kinds.stride(0)];
    if (kind < kSphere || kind > kHalfSpace) {
      throw nb::value_error("kinds are 0 sphere, 1 capsule, 2 cylinder or 3 half-space");
    }
    kinds_[j] = static_cast<int>(kind);
    for (size_t i = 0; i < kObstacleParams; ++i) {
      params_[j][i] = params.data()[j * params.stride(0) + i * params.stride(1)];
    }
  }
}

// Every sphere observer against the K obstacles (smoothik.observers._measure): its frame's
// placement read from placements (placements.hpp: a PlacementView of data.oMf, or data.oMf),
// its centre p + R c [m] (R c summed as NumPy's einsum sums it), its radius [m].  Returns
// (anchors (N, K, 3) [m], local anchors (N, K, 3) [m], distance (N, K) [m], normal (N, K, 3)).
// With `rows` (N,) and n_rows, the arrays have n_rows rows and sphere i goes to row rows[i]:
// the other rows (observers of other shapes, which the caller measures) are zero.
nb::tuple ObstacleKernel::observe_spheres(nb::handle placements, const Kinds& frames,
                                          const In2& centres_local, const In1& radii,
                                          nb::handle rows, size_t n_rows) const {
  const size_t n = frames.shape(0), k = kinds_.size();
  if (centres_local.shape(0) != n || centres_local.shape(1) != 3 || radii.shape(0) != n) {
    throw nb::value_error("frames, centres_local (N, 3) and radii must have one row each");
  }
  std::vector<size_t> row_of(n);
  if (rows.is_none()) {
    for (size_t i = 0; i < n; ++i) row_of[i] = i;
    n_rows = n;
  } else {
    Kinds r = nb::cast<Kinds>(rows);
    if (r.shape(0) != n) throw nb::value_error("rows must have one entry a sphere");
    for (size_t i = 0; i < n; ++i) {
      const int64_t at = r.data()[i * r.stride(0)];
      if (at < 0 || static_cast<size_t>(at) >= n_rows) {
        throw nb::value_error("a row is outside the n_rows rows");
      }
      row_of[i] = static_cast<size_t>(at);
    }
  }
  double *anchors, *local, *d, *nrm;
  Out anchors_out = smoothik::new_array({n_rows, k, 3}, anchors);
  Out local_out = smoothik::new_array({n_rows, k, 3}, local);
  Out d_out = smoothik::new_array({n_rows, k}, d);
  Out n_out = smoothik::new_array({n_rows, k, 3}, nrm);
  if (!rows.is_none()) {
    std::fill(anchors, anchors + n_rows * k * 3, 0.0);
    std::fill(local, local + n_rows * k * 3, 0.0);
    std::fill(d, d + n_rows * k, 0.0);
    std::fill(nrm, nrm + n_rows * k * 3, 0.0);
  }
  // One placement read per distinct frame (observers often share a link).
  const smoothik::PlacementSource frames_in(placements);
  std::vector<std::pair<int64_t, std::array<double, 12>>> seen;
  for (size_t i = 0; i < n; ++i) {
    const int64_t fid = frames.data()[i * frames.stride(0)];
    const std::array<double, 12>* rt = nullptr;
    for (const auto& entry : seen) {
      if (entry.first == fid) rt = &entry.second;
    }
    if (rt == nullptr) {
      double rot[3][3], tr[3];
      frames_in.read(fid, rot, tr);
      std::array<double, 12> m{};
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) m[4 * r + c] = rot[r][c];
        m[4 * r + 3] = tr[r];
      }
      seen.emplace_back(fid, m);
      rt = &seen.back().second;
    }
    const double* R = rt->data();  // rows of [R | p]
    double c[3], centre[3];
    for (int j = 0; j < 3; ++j) c[j] = centres_local.data()[i * centres_local.stride(0) +
                                                           j * centres_local.stride(1)];
    for (int r = 0; r < 3; ++r) centre[r] = R[4 * r + 3] + dot3(&R[4 * r], c);
    const double radius = radii.data()[i * radii.stride(0)];
    for (size_t j = 0; j < k; ++j) {
      const size_t at = row_of[i] * k + j;
      d[at] = obstacle_distance(kinds_[j], params_[j], centre, nrm + 3 * at) - radius;
      for (int x = 0; x < 3; ++x) {
        anchors[3 * at + x] = centre[x];
        local[3 * at + x] = c[x];
      }
    }
  }
  return nb::make_tuple(anchors_out, local_out, d_out, n_out);
}

// (distance (N, K) [m], normal (N, K, 3)) of N balls (centres (N, 3) [m], radii a float or
// (N,) [m]) to the K obstacles: ObstacleBatch.sphere_distances.
nb::tuple ObstacleKernel::distances(const In2& centres, nb::handle radii) const {
  const size_t n = centres.shape(0), k = kinds_.size();
  if (centres.shape(1) != 3) throw nb::value_error("centres must be (N, 3)");
  std::vector<double> r(n, 0.0);
  if (PyFloat_Check(radii.ptr()) || PyLong_Check(radii.ptr())) {
    std::fill(r.begin(), r.end(), nb::cast<double>(radii));
  } else {
    In1 arr = nb::cast<In1>(radii);
    if (arr.shape(0) != n) throw nb::value_error("radii must be a float or (N,)");
    for (size_t i = 0; i < n; ++i) r[i] = arr.data()[i * arr.stride(0)];
  }
  double *d, *nrm;
  Out d_out = smoothik::new_array({n, k}, d);
  Out n_out = smoothik::new_array({n, k, 3}, nrm);
  const int64_t s0 = centres.stride(0), s1 = centres.stride(1);
  for (size_t i = 0; i < n; ++i) {
    const double p[3] = {centres.data()[i * s0], centres.data()[i * s0 + s1],
                         centres.data()[i * s0 + 2 * s1]};
    for (size_t j = 0; j < k; ++j) {
      d[i * k + j] = obstacle_distance(kinds_[j], params_[j], p, nrm + 3 * (i * k + j)) - r[i];
    }
  }
  return nb::make_tuple(d_out, n_out);
}

}  // namespace smoothik

using smoothik::ObstacleKernel;

void bind_obstacles(nb::module_& m) {
  nb::class_<ObstacleKernel>(m, "ObstacleKernel",
                             "K obstacles' closed-form distances to balls "
                             "(smoothik.geometry.ObstacleBatch on the compiled core).")
      .def(nb::init<const Kinds&, const In2&>(), "kinds"_a, "params"_a,
           "kinds (K,): 0 sphere, 1 capsule, 2 cylinder, 3 half-space; params (K, 11): each "
           "kind's packed values (see obstacles.cpp).")
      .def("__len__", &ObstacleKernel::size)
      .def("observe_spheres", &ObstacleKernel::observe_spheres, "placements"_a, "frames"_a,
           "centres_local"_a, "radii"_a, "rows"_a.none() = nb::none(), "n_rows"_a = 0,
           "(anchors, local anchors, distance, normal) of sphere observers on the frames of "
           "placements (smoothik.observers._measure); with rows and n_rows, in rows of "
           "n_rows-row arrays whose other rows are zero.")
      .def("distances", &ObstacleKernel::distances, "centres"_a, "radii"_a,
           "(distance (N, K) [m], normal (N, K, 3)) of the balls to the obstacles.");
}
