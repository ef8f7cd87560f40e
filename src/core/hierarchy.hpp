// The level hierarchy of smoothik/hierarchy.py (HierarchySolver._solve), compiled.
//
// Same maths, same constants, same rank decision: per level an SVD of sqrt(W) A Z, the rank
// counted as the singular values > rank_tol * max(1, s_max), the closed form when no bound binds,
// else the exact dual active-set solver on the rotated level QP, its answer accepted only when it
// passes the optimality check of the Python reference and stays within the bounds.  A level whose
// answer fails goes to `fallback` (the Python chain, HierarchySolver._solve_qp).  The SVD is
// computed the cheap way that is accurate for the level; a tall level of certified full column
// rank is solved on its Hessian by a Cholesky factor instead, a wide one of certified full row
// rank on the Cholesky factor of R R' + lambda I or, ill-conditioned and damped, on the QR
// factor of [R'; sqrt(lambda) I], and a level of rank 0 (|M|_F below the tolerance) without
// any (hierarchy.cpp); the answers equal the reference's to rounding.
#pragma once

#include <Eigen/Dense>
#include <functional>
#include <string>
#include <vector>

#include "dual_qp.hpp"

namespace smoothik {

using RMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

enum LevelStatus : int {
  kClosedForm = 0,
  kSolved = 1,
  kSolvedFallback = 2,
  kNoFreedom = 3,
  kEmpty = 4,
};

struct HierarchyInput {
  Eigen::Ref<const RMat> a;     // (M, n) rows of every level, stacked
  Eigen::Ref<const Vec> b;      // (M,)
  Eigen::Ref<const Vec> sqrt_w; // (M,) square roots of the row weights
  std::vector<int> starts;      // level k owns rows starts[k] .. starts[k + 1]
  bool bounded;
  Eigen::Ref<const Vec> lower;  // (n,) (ignored when not bounded)
  Eigen::Ref<const Vec> upper;
  Eigen::Ref<const RMat> g_mat;  // (p, n) general rows (p may be 0)
  Eigen::Ref<const Vec> g_lower;
  Eigen::Ref<const Vec> g_upper;
  double damping;
  double rank_tol;
  double eps_abs;
  int max_iter;
};

struct FallbackAnswer {
  Vec x;
  int iterations;
  double excess;
};

// fallback(k, x, base_excess, zv, h, g) -> the level's new x by the Python chain (may throw).
using Fallback = std::function<FallbackAnswer(int, const Vec&, double, const Mat&, const Vec&,
                                              const Vec&)>;

struct HierarchyOutput {
  Vec x;
  Vec residuals;
  std::vector<int> status;
  std::vector<int> iterations;
  std::vector<int> ranks;
  std::vector<double> times;
  int n_fallback = 0;
};

HierarchyOutput solve_hierarchy(const HierarchyInput& in, const Fallback& fallback,
                                bool force_fallback);

}  // namespace smoothik
