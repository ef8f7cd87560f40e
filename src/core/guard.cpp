// The guard's linearised non-penetration rows (smoothik.guard.approach_rows) in one call.
//
// For every observer-obstacle pair closer than `reach` zones, the row n' J_a dq >= -max(d, 0):
// n the pair's unit normal (obstacle -> observer), J_a the Jacobian of its anchor a, d its
// signed distance [m].  J_a comes from data.J (the joints' Jacobians, world axes at the origin)
// masked by the observer frame's support: n' (v_O + omega x a) = [n', -(n x a)'] J_w dq.  The
// NumPy function stays the reference (tests/test_guard_rows.py compares the two).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include "guard_at.hpp"
#include "numpy_out.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

using smoothik::In1;
using smoothik::In2;
using smoothik::In3;

// (observer_index, obstacle_index, rows, lower) of the close pairs, in row-major pair order
// (np.nonzero's), or None when no pair is close.
nb::object smoothik::approach_rows(const In2& joint_jacobians, const In2& support,
                                   const In2& distances, const In3& normals, const In3& anchors,
                                   const In1& zones, double reach) {
  const size_t n = distances.shape(0), k = distances.shape(1), nv = joint_jacobians.shape(1);
  if (joint_jacobians.shape(0) != 6 || support.shape(0) != n || support.shape(1) != nv ||
      normals.shape(0) != n || normals.shape(1) != k || normals.shape(2) != 3 ||
      anchors.shape(0) != n || anchors.shape(1) != k || anchors.shape(2) != 3 ||
      zones.shape(0) != k) {
    throw nb::value_error("approach_rows: data.J (6, nv), support (N, nv), distances (N, K), "
                          "normals and anchors (N, K, 3), zones (K,)");
  }
  auto d_at = [&](size_t i, size_t j) {
    return distances.data()[i * distances.stride(0) + j * distances.stride(1)];
  };
  std::vector<std::pair<size_t, size_t>> close;
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < k; ++j) {
      if (d_at(i, j) < reach * zones.data()[j * zones.stride(0)]) close.emplace_back(i, j);
    }
  }
  if (close.empty()) return nb::none();
  const size_t r = close.size();
  int64_t *obs, *obst;
  double *rows, *lower;
  smoothik::IndexOut obs_out = smoothik::new_index_array({r}, obs);
  smoothik::IndexOut obst_out = smoothik::new_index_array({r}, obst);
  smoothik::NumpyOut rows_out = smoothik::new_array({r, nv}, rows);
  smoothik::NumpyOut lower_out = smoothik::new_array({r}, lower);
  const double* jac = joint_jacobians.data();
  const int64_t js0 = joint_jacobians.stride(0), js1 = joint_jacobians.stride(1);
  for (size_t row = 0; row < r; ++row) {
    const auto [i, j] = close[row];
    obs[row] = static_cast<int64_t>(i);
    obst[row] = static_cast<int64_t>(j);
    double nrm[3], a[3];
    for (size_t c = 0; c < 3; ++c) {
      nrm[c] = normals.data()[i * normals.stride(0) + j * normals.stride(1) +
                              c * normals.stride(2)];
      a[c] = anchors.data()[i * anchors.stride(0) + j * anchors.stride(1) +
                            c * anchors.stride(2)];
    }
    // [n, -(n x a)]: the row's weights on the world twist [v_O; omega].
    const double w[6] = {nrm[0], nrm[1], nrm[2], -(nrm[1] * a[2] - nrm[2] * a[1]),
                         -(nrm[2] * a[0] - nrm[0] * a[2]), -(nrm[0] * a[1] - nrm[1] * a[0])};
    double* out = rows + row * nv;
    for (size_t col = 0; col < nv; ++col) {
      const double s = support.data()[i * support.stride(0) + col * support.stride(1)];
      double acc = 0.0;
      if (s != 0.0) {
        for (int t = 0; t < 6; ++t) acc += w[t] * jac[t * js0 + col * js1];
      }
      out[col] = acc * s;
    }
    lower[row] = -std::max(d_at(i, j), 0.0);
  }
  return nb::make_tuple(obs_out, obst_out, rows_out, lower_out);
}

void bind_guard(nb::module_& m) {
  m.def("approach_rows", &smoothik::approach_rows, "joint_jacobians"_a, "support"_a,
        "distances"_a, "normals"_a, "anchors"_a, "zones"_a, "reach"_a,
        "(observer_index, obstacle_index, rows, lower) of the pairs closer than reach zones: "
        "the guard rows n' J_a dq >= lower = -max(d, 0) (smoothik.guard.approach_rows), or None "
        "when no pair is close.");
}
