// Kernels of one translation unit that another composes without going back through Python
// (module.cpp's refine_step: the refinement's rows, the joint bounds and the solve in one call).
#pragma once

#include <nanobind/nanobind.h>

#include "numpy_out.hpp"

namespace smoothik {

// task_rows.cpp: (A, meant - e) of one level's tasks at q, or None when every |miss| < miss_tol.
nanobind::object refine_rows(nanobind::handle level, const In2& joint_jacobians,
                             nanobind::handle placements, const In1& com, const In2& com_jacobian,
                             const In1& q, const In1& meant, double miss_tol);

// limits.cpp: (lower, upper, outside) on dq at q (smoothik.limits.JointLimits.bounds) and the
// number of joints beyond their limits by more than tol [rad or m].
nanobind::tuple joint_bounds(const In1& q, const IndexIn& idx_q, const IndexIn& idx_v,
                             const In1& lower_q, const In1& upper_q, const In1& max_step,
                             double tol);

}  // namespace smoothik
