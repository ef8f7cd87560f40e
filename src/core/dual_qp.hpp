// Exact dual active-set solver (Goldfarb-Idnani) for the small dense level QPs of smoothik:
//
//     min_y  1/2 y' diag(h) y + g' y    s.t.   l <= C y <= u,
//
// with h > 0 (the level's curvature, regularised by the caller).  Written for smoothik (a few to
// ~40 variables, bound and inequality rows); no third-party solver code.
#pragma once

#include <Eigen/Dense>

namespace smoothik {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;  // column-major

// Whether every coefficient is finite: x * 0 is 0 for a finite x and NaN otherwise, summed in
// one vectorised pass (Eigen's allFinite compares x - x with itself, several times slower).
template <class Derived>
bool all_finite(const Eigen::DenseBase<Derived>& m) {
  return (m.derived().array() * 0.0).sum() == 0.0;
}

enum class QPStatus : int {
  optimal = 0,
  infeasible = 1,     // no step length available: reported, never trusted (caller falls back)
  max_iter = 2,
  bad_input = 3,      // h not positive, or a NaN/inf crept in
};

struct QPResult {
  QPStatus status = QPStatus::bad_input;
  int iterations = 0;
  Vec y;    // solution (meaningful when optimal)
  Vec lam;  // multipliers per row of C: > 0 upper bound active, < 0 lower, 0 inactive
};

// Solves the QP above; `C` is (m, r), `l`, `u` (m,) with -inf / +inf for absent sides.
QPResult dual_qp(const Vec& h, const Vec& g, const Mat& C, const Vec& l, const Vec& u,
                 int max_iter);

// The same method for a dense Hessian H: J0 is any square matrix with J0 J0' = H^-1 (L^-T for
// H = L L', say) and y0 = -H^-1 g, the unconstrained optimum.
QPResult dual_qp_from(Mat J0, Vec y0, const Mat& C, const Vec& l, const Vec& u, int max_iter);

// The optimality conditions smoothik's Python reference checks on an exact solver's answer
// (hierarchy._kkt_ok): relative stationarity h y + g + C' lam = 0 and every non-zero multiplier
// on a row at the bound its sign names.  Feasibility is the caller's (on the true bounds).
bool kkt_ok(const Vec& y, const Vec& lam, const Vec& h, const Vec& g, const Mat& C,
            const Vec& l, const Vec& u, double tol);

// The same conditions given the objective's gradient at y (H y + g for a dense H).
bool kkt_ok_grad(const Vec& grad, const Vec& y, const Vec& lam, const Mat& C, const Vec& l,
                 const Vec& u, double tol);

}  // namespace smoothik
