// Goldfarb-Idnani dual active-set method (Math. Programming 27, 1983) for a diagonal Hessian.
//
// Invariants: J = L^{-T} Q with L = diag(sqrt(h)), and Q' L^{-1} N_A = [R; 0] for the normals N_A
// of the q active constraints (R upper triangular).  Columns q.. of J span the null space of
// N_A' in the metric of diag(h): the primal step direction is z = J2 J2' n.  Constraints are
// one-sided, n' y >= b: a row's lower side is (c, l), its upper side (-c, -u).
#include "dual_qp.hpp"

#include <cmath>
#include <limits>
#include <vector>

namespace smoothik {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// A row counts as violated when n'y - b < -kPrimalTol (1 + |b|): far inside the 2 eps_abs by
// which the caller pulls the bounds in, and far above the rounding of n'y.
constexpr double kPrimalTol = 1e-12;
// A constraint whose direction in the free space is below this fraction of its size is taken as
// dependent on the active ones (then only the multipliers move).
constexpr double kDependentTol = 1e-12;
// A constraint that cannot be added (dependent on the active ones, no multiplier to give way)
// while it is violated by no more than this (1 + |b|) is left aside: at the degenerate vertices
// of these level QPs (rows active at y = 0, nearly dependent) such violations are rounding, the
// caller pulled the bounds in by 2 eps_abs = 2e-9 and checks the answer on the true bounds.
constexpr double kSkipTol = 1e-10;

struct Givens {
  double c, s;
};

// Rotation taking (a, b) to (rho, 0); rho is returned through a.
inline Givens make_givens(double& a, double& b) {
  const double rho = std::hypot(a, b);
  if (rho == 0.0) return {1.0, 0.0};
  Givens gv{a / rho, b / rho};
  a = rho;
  b = 0.0;
  return gv;
}

inline void rotate_columns(Mat& J, Eigen::Index i, Eigen::Index j, const Givens& gv) {
  for (Eigen::Index k = 0; k < J.rows(); ++k) {
    const double a = J(k, i), b = J(k, j);
    J(k, i) = gv.c * a + gv.s * b;
    J(k, j) = -gv.s * a + gv.c * b;
  }
}

}  // namespace

QPResult dual_qp(const Vec& h, const Vec& g, const Mat& C, const Vec& l, const Vec& u,
                 int max_iter) {
  if (!(h.array() > 0.0).all() || !all_finite(h) || !all_finite(g) || !all_finite(C)) {
    QPResult res;
    res.lam = Vec::Zero(C.rows());
    res.status = QPStatus::bad_input;
    return res;
  }
  Mat J = Mat::Zero(h.size(), h.size());
  J.diagonal() = h.cwiseSqrt().cwiseInverse();
  return dual_qp_from(std::move(J), -g.cwiseQuotient(h), C, l, u, max_iter);
}

QPResult dual_qp_from(Mat J, Vec y, const Mat& C, const Vec& l, const Vec& u, int max_iter) {
  QPResult res;
  const Eigen::Index r = y.size();
  const Eigen::Index m = C.rows();
  res.lam = Vec::Zero(m);
  if (J.rows() != r || J.cols() != r || !all_finite(J) || !all_finite(y) || !all_finite(C)) {
    res.status = QPStatus::bad_input;
    return res;
  }
  Mat R = Mat::Zero(r, r);
  Eigen::Index q = 0;
  std::vector<Eigen::Index> act;  // active constraints: 2 * row + (1 for the upper side)
  std::vector<double> mult;       // their multipliers, >= 0
  act.reserve(r);
  mult.reserve(r);
  std::vector<char> row_active(m, 0);
  std::vector<char> skipped(2 * m, 0);  // constraints left aside (see kSkipTol)
  Vec row_norm = C.rowwise().norm();
  Vec n(r), d(r), z(r), rv(r), c_y(m);

  int it = 0;
  while (true) {
    // Step 1: the most violated constraint (violation scaled by the row's norm), on C y made
    // in one product down C's contiguous columns rather than row by row.
    Eigen::Index p = -1;
    double worst = 0.0, b_p = 0.0;
    c_y.noalias() = C * y;
    for (Eigen::Index i = 0; i < m; ++i) {
      if (row_active[i] || row_norm[i] == 0.0) continue;
      const double cy = c_y[i];
      if (std::isfinite(l[i]) && !skipped[2 * i]) {
        const double s = cy - l[i];
        if (s < -kPrimalTol * (1.0 + std::abs(l[i])) && s / row_norm[i] < worst) {
          worst = s / row_norm[i];
          p = 2 * i;
          b_p = l[i];
        }
      }
      if (std::isfinite(u[i]) && !skipped[2 * i + 1]) {
        const double s = u[i] - cy;
        if (s < -kPrimalTol * (1.0 + std::abs(u[i])) && s / row_norm[i] < worst) {
          worst = s / row_norm[i];
          p = 2 * i + 1;
          b_p = -u[i];
        }
      }
    }
    if (p < 0) break;  // primal feasible and dual feasible throughout: optimal
    const Eigen::Index row = p / 2;
    const double sign = (p % 2) ? -1.0 : 1.0;
    n = sign * C.row(row).transpose();
    double mult_p = 0.0;
    // Step 2: move towards satisfying constraint p, dropping blocking constraints on the way.
    while (true) {
      if (++it > max_iter) {
        res.status = QPStatus::max_iter;
        res.iterations = it;
        return res;
      }
      d.noalias() = J.transpose() * n;
      const double d2_sq = d.tail(r - q).squaredNorm();
      const bool dependent = d2_sq <= kDependentTol * kDependentTol * d.squaredNorm();
      if (!dependent) {
        z.noalias() = J.rightCols(r - q) * d.tail(r - q);
      }
      if (q > 0) {
        rv.head(q) = R.topLeftCorner(q, q).triangularView<Eigen::Upper>().solve(d.head(q));
      }
      // Partial step: the largest dual step keeping the active multipliers >= 0.
      double t1 = kInf;
      Eigen::Index drop = -1;
      for (Eigen::Index j = 0; j < q; ++j) {
        if (rv[j] > 0.0) {
          const double t = mult[j] / rv[j];
          if (t < t1) {
            t1 = t;
            drop = j;
          }
        }
      }
      // Full step: the primal step that makes constraint p hold with equality.
      double t2 = kInf;
      if (!dependent) {
        const double s_p = n.dot(y) - b_p;
        t2 = -s_p / d2_sq;  // z'n = |J2'n|^2
      }
      const double t = std::min(t1, t2);
      if (!std::isfinite(t)) {
        // Only before any step for p (mult_p == 0): later, the multipliers already account
        // for p and leaving it would break stationarity.
        if (mult_p == 0.0 && n.dot(y) - b_p >= -kSkipTol * (1.0 + std::abs(b_p))) {
          skipped[p] = 1;  // rounding at a degenerate vertex: leave it aside
          break;
        }
        res.status = QPStatus::infeasible;
        res.iterations = it;
        return res;
      }
      for (Eigen::Index j = 0; j < q; ++j) mult[j] -= t * rv[j];
      mult_p += t;
      if (!dependent) y.noalias() += t * z;
      if (!dependent && t2 <= t1) {
        // Add p: rotate d[q+1..] into d[q], the same rotations on J's columns.
        for (Eigen::Index j = r - 1; j > q; --j) {
          if (d[j] == 0.0) continue;
          const Givens gv = make_givens(d[j - 1], d[j]);
          rotate_columns(J, j - 1, j, gv);
        }
        R.col(q).head(q + 1) = d.head(q + 1);
        act.push_back(p);
        mult.push_back(mult_p);
        row_active[row] = 1;
        ++q;
        break;
      }
      // Drop the blocking constraint and restore R's triangular form.
      row_active[act[drop] / 2] = 0;
      act.erase(act.begin() + drop);
      mult.erase(mult.begin() + drop);
      for (Eigen::Index j = drop; j < q - 1; ++j) R.col(j).head(j + 2) = R.col(j + 1).head(j + 2);
      --q;
      for (Eigen::Index j = drop; j < q; ++j) {
        const Givens gv = make_givens(R(j, j), R(j + 1, j));
        for (Eigen::Index k = j + 1; k < q; ++k) {
          const double a = R(j, k), b = R(j + 1, k);
          R(j, k) = gv.c * a + gv.s * b;
          R(j + 1, k) = -gv.s * a + gv.c * b;
        }
        rotate_columns(J, j, j + 1, gv);
      }
      R.col(q).setZero();
      R.row(q).setZero();
    }
  }
  for (Eigen::Index j = 0; j < q; ++j) {
    const Eigen::Index row = act[j] / 2;
    res.lam[row] = (act[j] % 2) ? mult[j] : -mult[j];
  }
  res.y = std::move(y);
  res.iterations = it;
  res.status = res.y.allFinite() ? QPStatus::optimal : QPStatus::bad_input;
  return res;
}

bool kkt_ok(const Vec& y, const Vec& lam, const Vec& h, const Vec& g, const Mat& C,
            const Vec& l, const Vec& u, double tol) {
  return kkt_ok_grad(h.cwiseProduct(y) + g, y, lam, C, l, u, tol);
}

bool kkt_ok_grad(const Vec& grad, const Vec& y, const Vec& lam, const Mat& C, const Vec& l,
                 const Vec& u, double tol) {
  Vec resid = grad;
  double gap_sq = 0.0;
  for (Eigen::Index i = 0; i < C.rows(); ++i) {
    if (lam[i] == 0.0) continue;
    resid.noalias() += lam[i] * C.row(i).transpose();
    const double bound = lam[i] > 0.0 ? u[i] : l[i];
    const double gap = (C.row(i).dot(y) - bound) / (1.0 + std::abs(bound));
    gap_sq += gap * gap;  // an infinite bound gives NaN: rejected below
  }
  const double rr = resid.squaredNorm();
  const double gg = grad.squaredNorm();
  if (!(rr <= tol * tol * (1.0 + gg) && rr < kInf)) return false;
  return gap_sq <= tol * tol;
}

}  // namespace smoothik
