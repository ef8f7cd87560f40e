// The refinement's guard rows at q' computed in C++ (smoothik.refine.Refiner._guard): the
// observers measured as smoothik.observers._measure_native measures them (the spheres by the
// obstacles' closed forms, the capsules and cylinders through coal), then the rows of
// smoothik.guard.approach_rows, the same kernels on the same arrays, so the same bits.
#pragma once

#include <nanobind/nanobind.h>

#include <vector>

#include "numpy_out.hpp"

namespace smoothik {

// approach_rows (guard.cpp): (observer_index, obstacle_index, rows, lower) or None.
nanobind::object approach_rows(const In2& joint_jacobians, const In2& support,
                               const In2& distances, const In3& normals, const In3& anchors,
                               const In1& zones, double reach);

// One observer set against one obstacle batch, made once (smoothik.guard.guard_kernel; the IK
// keeps the last one with the set and the batch).
struct GuardAt {
  nanobind::object kernel;        // the batch's ObstacleKernel
  nanobind::object coal;          // its CoalObstacles, or None (no other shapes to measure)
  IndexIn sphere_frames;          // (S,) the sphere observers' frames
  In2 sphere_centres;             // (S, 3) their centres in their frames [m]
  In1 sphere_radii;               // (S,) [m]
  nanobind::object sphere_rows;   // (S,) their rows among the N observers (int64 array)
  size_t n_observers = 0;
  IndexIn shape_frames, shape_kinds;  // the M capsule / cylinder observers (coal_shapes)
  In2 shape_sizes, shape_translations;
  In3 shape_rotations;
  IndexIn shape_rows;             // (M,) their rows among the N observers
  double gjk_tolerance = 0.0;
  std::vector<double> epa_tolerances;
  In2 support;                    // (N, nv) each observer frame's support
  In1 zones;                      // (K,) [m]
  double reach = 0.0;

  // (G, lower, upper) of the close pairs at the configuration of placements / joint_jacobians,
  // None when no pair is close, or False when the Python path must decide: the correction's
  // start point clip(0, lower, upper) is not 0 (the rows are then relaxed to it by a matrix
  // product, BLAS's sums), or coal handed an observer back.
  nanobind::object rows(nanobind::handle placements, const In2& joint_jacobians,
                        const In1& lower, const In1& upper) const;
};

}  // namespace smoothik
