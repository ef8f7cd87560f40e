// Capsule and cylinder observers against the obstacles through coal's C++ library, the very
// one the coal Python module runs (libcoal, its exact version pinned at build and run time:
// pyproject.toml; bind_coal_shapes exports COAL_VERSION as smoothik._core.coal_version, which
// smoothik.core checks at import).
//
// smoothik.observers._measure_shape is the reference: it calls coal.distance from Python for
// each pair, about 12 µs of Python around the 1-2 µs of coal's own work.  Here the same
// queries run on the same inputs (the shapes' coal parameters and the obstacles' placements
// read back from the coal objects Python built, the observer's placement composed with the
// reference's own order of sums), with the same retries and checks, so the results are the
// reference's bit for bit (tests/test_coal_shapes.py).  A pair the reference handles by a
// path of its own (coal giving no normal, or failing at every EPA tolerance) is left to it:
// observe_shapes returns those observers.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <coal/collision_data.h>
#include <coal/distance.h>
#include <coal/shape/geometric_shapes.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "guard_at.hpp"
#include "numpy_out.hpp"
#include "obstacles.hpp"
#include "placements.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using smoothik::In1;
using smoothik::In2;
using smoothik::In3;
using smoothik::IndexIn;

// smoothik.geometry.query.ABSURD_DISTANCE: at or below it a query failed (coal gives -DBL_MAX
// when EPA fails).
constexpr double kAbsurdDistance = -1e6;

enum ShapeKind : int { kSphere = 0, kCapsule = 1, kCylinder = 2, kHalfSpace = 3 };

// A coal geometry of `kind` with the exact parameters of the Python one: built, then its
// members set to the values read back (a constructor may round them: Halfspace normalises n).
std::shared_ptr<coal::ShapeBase> make_shape(int64_t kind, double radius, double half_length,
                                            const double plane[4]) {
  switch (kind) {
    case kSphere: {
      auto s = std::make_shared<coal::Sphere>(radius);
      s->radius = radius;
      return s;
    }
    case kCapsule: {
      auto s = std::make_shared<coal::Capsule>(radius, 2.0 * half_length);
      s->radius = radius;
      s->halfLength = half_length;
      return s;
    }
    case kCylinder: {
      auto s = std::make_shared<coal::Cylinder>(radius, 2.0 * half_length);
      s->radius = radius;
      s->halfLength = half_length;
      return s;
    }
    case kHalfSpace: {
      auto s = std::make_shared<coal::Halfspace>(coal::Vec3s(plane[0], plane[1], plane[2]),
                                                 plane[3]);
      s->n = coal::Vec3s(plane[0], plane[1], plane[2]);
      s->d = plane[3];
      return s;
    }
    default:
      throw nb::value_error("kinds are 0 sphere, 1 capsule, 2 cylinder or 3 half-space");
  }
}

// K obstacles as coal geometries placed in the world (smoothik.geometry.ObstacleBatch's
// `native_coal`, built once per batch).
class CoalObstacles {
 public:
  // kinds (K,); sizes (K, 2): radius [m], half length [m] (coal's halfLength); planes (K, 4):
  // a half-space's coal n and d; rotations (K, 3, 3), translations (K, 3) [m]: the coal
  // placements.  Each row read back from the coal objects the Python reference queries.
  CoalObstacles(const IndexIn& kinds, const In2& sizes, const In2& planes, const In3& rotations,
                const In2& translations) {
    const size_t k = kinds.shape(0);
    if (sizes.shape(0) != k || sizes.shape(1) != 2 || planes.shape(0) != k ||
        planes.shape(1) != 4 || rotations.shape(0) != k || rotations.shape(1) != 3 ||
        rotations.shape(2) != 3 || translations.shape(0) != k || translations.shape(1) != 3) {
      throw nb::value_error("sizes (K, 2), planes (K, 4), rotations (K, 3, 3) and "
                            "translations (K, 3): one row an obstacle");
    }
    for (size_t j = 0; j < k; ++j) {
      double plane[4];
      for (int i = 0; i < 4; ++i) plane[i] = planes(j, i);
      shapes_.push_back(make_shape(kinds(j), sizes(j, 0), sizes(j, 1), plane));
      coal::Matrix3s rot;
      coal::Vec3s tr;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) rot(r, c) = rotations(j, r, c);
        tr(r) = translations(j, r);
      }
      placements_.emplace_back(rot, tr);
    }
  }

  size_t size() const { return shapes_.size(); }

  // The M capsule / cylinder observers (kinds (M,) 1 or 2, sizes (M, 2) radius and half length
  // [m], their coal frames in their links rotations_local (M, 3, 3) and translations_local
  // (M, 3) [m]) on the frames `frames` of `placements`, against every obstacle: observer m
  // fills row rows[m] of anchors (N, K, 3), local (N, K, 3), distances (N, K) and normals
  // (N, K, 3), as smoothik.observers._measure_shape does.  EPA is tried at each tolerance of
  // epa_tolerances in turn.  Returns the observers (indices m) left to the reference.
  std::vector<int64_t> observe_shapes(nb::handle placements, const IndexIn& frames,
                                      const IndexIn& kinds, const In2& sizes,
                                      const In3& rotations_local, const In2& translations_local,
                                      const IndexIn& rows, double gjk_tolerance,
                                      const std::vector<double>& epa_tolerances,
                                      nb::handle anchors_out, nb::handle local_out,
                                      nb::handle distances_out, nb::handle normals_out) const {
    const size_t m = frames.shape(0), k = shapes_.size();
    if (kinds.shape(0) != m || sizes.shape(0) != m || sizes.shape(1) != 2 ||
        rotations_local.shape(0) != m || rotations_local.shape(1) != 3 ||
        rotations_local.shape(2) != 3 || translations_local.shape(0) != m ||
        translations_local.shape(1) != 3 || rows.shape(0) != m || epa_tolerances.empty() ||
        !PyArray_Check(distances_out.ptr())) {
      throw nb::value_error("one row of frames, kinds, sizes, rotations_local, "
                            "translations_local and rows an observer; an EPA tolerance");
    }
    const size_t n = static_cast<size_t>(
        PyArray_DIM(reinterpret_cast<PyArrayObject*>(distances_out.ptr()), 0));
    const char* what = "the output arrays must be float64 C arrays (N, K, 3) and (N, K)";
    double* anchors = smoothik::writable_array(anchors_out, {n, k, 3}, what);
    double* local = smoothik::writable_array(local_out, {n, k, 3}, what);
    double* distances = smoothik::writable_array(distances_out, {n, k}, what);
    double* normals = smoothik::writable_array(normals_out, {n, k, 3}, what);
    std::vector<coal::DistanceRequest> requests(epa_tolerances.size());
    for (size_t t = 0; t < requests.size(); ++t) {
      requests[t].enable_signed_distance = true;
      requests[t].gjk_tolerance = gjk_tolerance;
      requests[t].epa_tolerance = epa_tolerances[t];
    }
    const smoothik::PlacementSource source(placements);
    std::vector<int64_t> left;
    coal::DistanceResult res;
    for (size_t o = 0; o < m; ++o) {
      const int64_t row = rows(o);
      if (row < 0 || static_cast<size_t>(row) >= n) {
        throw nb::value_error("a row is outside the output arrays");
      }
      const int64_t kind = kinds(o);
      if (kind != kCapsule && kind != kCylinder) {
        throw nb::value_error("observer kinds are 1 capsule or 2 cylinder");
      }
      // On the stack, with the Python shape's exact parameters (as make_shape sets them).
      coal::Capsule capsule(sizes(o, 0), 2.0 * sizes(o, 1));
      coal::Cylinder cylinder(sizes(o, 0), 2.0 * sizes(o, 1));
      capsule.radius = cylinder.radius = sizes(o, 0);
      capsule.halfLength = cylinder.halfLength = sizes(o, 1);
      const coal::ShapeBase* shape = kind == kCapsule ? static_cast<coal::ShapeBase*>(&capsule)
                                                      : &cylinder;
      double R[3][3], t[3];
      source.read(frames(o), R, t);
      // DistanceQuery.placement_of: R Rl and R tl + t, each sum left to right.
      coal::Matrix3s rot;
      coal::Vec3s tr;
      for (int i = 0; i < 3; ++i) {
        for (int c = 0; c < 3; ++c) {
          rot(i, c) = (R[i][0] * rotations_local(o, 0, c) + R[i][1] * rotations_local(o, 1, c)) +
                      R[i][2] * rotations_local(o, 2, c);
        }
        tr(i) = ((R[i][0] * translations_local(o, 0) + R[i][1] * translations_local(o, 1)) +
                 R[i][2] * translations_local(o, 2)) + t[i];
      }
      const coal::Transform3s placement(rot, tr);
      bool done = true;
      for (size_t j = 0; j < k && done; ++j) {
        bool found = false;
        double d = 0.0;
        for (const coal::DistanceRequest& request : requests) {
          res.clear();
          d = coal::distance(shapes_[j].get(), placements_[j], shape, placement, request, res);
          const coal::Vec3s& p1 = res.nearest_points[0];
          if (d > kAbsurdDistance && std::isfinite(((d + p1[0]) + p1[1]) + p1[2])) {
            found = true;
            break;
          }
        }
        double nrm[3] = {res.normal[0], res.normal[1], res.normal[2]};
        const double norm = std::sqrt((nrm[0] * nrm[0] + nrm[1] * nrm[1]) + nrm[2] * nrm[2]);
        if (!found || norm < 0.5) {  // a failed query or no direction: the reference's path
          done = false;
          break;
        }
        if (norm != 1.0) {
          for (double& v : nrm) v /= norm;
        }
        const coal::Vec3s& p2 = res.nearest_points[1];
        const double w[3] = {p2[0] - t[0], p2[1] - t[1], p2[2] - t[2]};
        const size_t at = static_cast<size_t>(row) * k + j;
        distances[at] = d;
        for (int i = 0; i < 3; ++i) {
          normals[3 * at + i] = nrm[i];
          anchors[3 * at + i] = p2[i];
          // R' (p2 - t), each sum left to right (_measure_shape).
          local[3 * at + i] = (R[0][i] * w[0] + R[1][i] * w[1]) + R[2][i] * w[2];
        }
      }
      if (!done) left.push_back(static_cast<int64_t>(o));
    }
    return left;
  }

 private:
  std::vector<std::shared_ptr<coal::ShapeBase>> shapes_;
  std::vector<coal::Transform3s> placements_;
};

}  // namespace

nb::object smoothik::GuardAt::rows(nb::handle placements, const In2& joint_jacobians,
                                   const In1& lower, const In1& upper) const {
  const size_t nv = lower.shape(0);
  if (upper.shape(0) != nv) throw nb::value_error("lower and upper must be (nv,)");
  for (size_t i = 0; i < nv; ++i) {
    // Guard.held_at relaxes the rows to a start point clip(0, lower, upper) other than 0.
    const double start = std::min(std::max(0.0, lower(i)), upper(i));
    if (start != 0.0) return nb::bool_(false);
  }
  const ObstacleKernel& obstacles = nb::cast<const ObstacleKernel&>(kernel);
  const size_t m = shape_frames.shape(0);
  // _measure_native: the spheres (in their rows when other shapes share the arrays), then
  // the capsules and cylinders through coal.
  nb::tuple measured =
      m == 0 ? obstacles.observe_spheres(placements, sphere_frames, sphere_centres, sphere_radii,
                                         nb::none(), 0)
             : obstacles.observe_spheres(placements, sphere_frames, sphere_centres, sphere_radii,
                                         sphere_rows, n_observers);
  if (m > 0) {
    if (coal.is_none()) return nb::bool_(false);
    const std::vector<int64_t> left = nb::cast<const CoalObstacles&>(coal).observe_shapes(
        placements, shape_frames, shape_kinds, shape_sizes, shape_rotations, shape_translations,
        shape_rows, gjk_tolerance, epa_tolerances, measured[0], measured[1], measured[2],
        measured[3]);
    if (!left.empty()) return nb::bool_(false);
  }
  nb::object found = approach_rows(joint_jacobians, support, nb::cast<In2>(measured[2]),
                                   nb::cast<In3>(measured[3]), nb::cast<In3>(measured[0]), zones,
                                   reach);
  if (found.is_none()) return found;
  nb::tuple t = nb::cast<nb::tuple>(found);
  const size_t r = nb::len(nb::handle(t[3]));
  double* up;
  NumpyOut upper_out = new_array({r}, up);
  std::fill(up, up + r, std::numeric_limits<double>::infinity());
  return nb::make_tuple(t[2], t[3], upper_out);
}

void bind_coal_shapes(nb::module_& m) {
  nb::class_<smoothik::GuardAt>(m, "GuardAt",
                                "One observer set against one obstacle batch: the refinement's "
                                "guard rows at a configuration in C++ (smoothik.refine).")
      .def(
          "__init__",
          [](smoothik::GuardAt* g, nb::object kernel, nb::object coal, const IndexIn& s_frames,
             const In2& s_centres, const In1& s_radii, nb::object s_rows, size_t n,
             const IndexIn& frames, const IndexIn& kinds, const In2& sizes, const In3& rotations,
             const In2& translations, const IndexIn& rows, double gjk,
             const std::vector<double>& epa, const In2& support, const In1& zones,
             double reach) {
            new (g) smoothik::GuardAt{kernel, coal, s_frames, s_centres, s_radii, s_rows, n,
                                      frames, kinds, sizes, translations, rotations, rows, gjk,
                                      epa, support, zones, reach};
          },
          "kernel"_a, "coal"_a.none(), "sphere_frames"_a, "sphere_centres"_a,
          "sphere_radii"_a, "sphere_rows"_a, "n_observers"_a, "shape_frames"_a,
          "shape_kinds"_a, "shape_sizes"_a, "shape_rotations"_a, "shape_translations"_a,
          "shape_rows"_a, "gjk_tolerance"_a, "epa_tolerances"_a, "support"_a, "zones"_a,
          "reach"_a)
      .def("rows", &smoothik::GuardAt::rows, "placements"_a, "joint_jacobians"_a, "lower"_a,
           "upper"_a,
           "(G, lower, upper) of the close pairs, None when none is close, False when the "
           "Python path must decide (the start point is not 0, or coal handed an observer "
           "back).");
  m.attr("coal_version") = COAL_VERSION;
  nb::class_<CoalObstacles>(m, "CoalObstacles",
                            "K obstacles as coal geometries: capsule and cylinder observers "
                            "measured against them through coal's C++ library.")
      .def(nb::init<const IndexIn&, const In2&, const In2&, const In3&, const In2&>(),
           "kinds"_a, "sizes"_a, "planes"_a, "rotations"_a, "translations"_a,
           "kinds (K,): 0 sphere, 1 capsule, 2 cylinder, 3 half-space; sizes (K, 2): radius, "
           "half length [m]; planes (K, 4): a half-space's n, d; rotations (K, 3, 3), "
           "translations (K, 3) [m]: the coal placements.")
      .def("__len__", &CoalObstacles::size)
      .def("observe_shapes", &CoalObstacles::observe_shapes, "placements"_a, "frames"_a,
           "kinds"_a, "sizes"_a, "rotations_local"_a, "translations_local"_a, "rows"_a,
           "gjk_tolerance"_a, "epa_tolerances"_a, "anchors"_a, "local"_a, "distances"_a,
           "normals"_a,
           "Fill the rows of the capsule / cylinder observers in (anchors, local, distances, "
           "normals) as smoothik.observers._measure_shape does; returns the observers left to "
           "it (coal gave no normal, or failed at every EPA tolerance).");
}
