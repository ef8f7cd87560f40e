#include "hierarchy.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace smoothik {
namespace {

// The constants of smoothik/hierarchy.py, with the same names.
constexpr double kBoundTol = 1e-10;
constexpr double kFixedWidth = 1e-12;
constexpr double kKktTol = 1e-9;
constexpr double kInf = std::numeric_limits<double>::infinity();

// The box rows that can bind (finite and not fixed) and the general rows, as one stack
// lower_in <= R_in x <= upper_in (hierarchy._Limits).
struct Limits {
  const Eigen::Ref<const Vec>& lo;
  const Eigen::Ref<const Vec>& hi;
  const Eigen::Ref<const RMat>& gen;
  const Eigen::Ref<const Vec>& glo;
  const Eigen::Ref<const Vec>& ghi;
  std::vector<Eigen::Index> rows_in;

  // Largest excursion of x beyond the box and the general rows (0 inside).
  double excess(const Vec& x) const {
    double e = 0.0;
    for (Eigen::Index i = 0; i < x.size(); ++i) {
      e = std::max(e, std::max(lo[i] - x[i], x[i] - hi[i]));
    }
    if (gen.rows()) {
      const Vec gx = gen * x;
      for (Eigen::Index i = 0; i < gx.size(); ++i) {
        e = std::max(e, std::max(glo[i] - gx[i], gx[i] - ghi[i]));
      }
    }
    return e;
  }

  // C = R_in Z V and l <= C y <= u at x, pulled in by margin where there is room.
  void level_rows(const Vec& x, const Mat& zv, double margin, Mat& c, Vec& l, Vec& u) const {
    const Eigen::Index nb = static_cast<Eigen::Index>(rows_in.size());
    const Eigen::Index m = nb + gen.rows();
    c.resize(m, zv.cols());
    l.resize(m);
    u.resize(m);
    for (Eigen::Index j = 0; j < nb; ++j) {
      const Eigen::Index i = rows_in[j];
      c.row(j) = zv.row(i);
      l[j] = std::min(lo[i] - x[i] + margin, 0.0);
      u[j] = std::max(hi[i] - x[i] - margin, 0.0);
    }
    if (gen.rows()) {
      c.bottomRows(gen.rows()).noalias() = gen * zv;
      const Vec v = gen * x;
      for (Eigen::Index j = 0; j < gen.rows(); ++j) {
        l[nb + j] = std::min(glo[j] - v[j] + margin, 0.0);
        u[nb + j] = std::max(ghi[j] - v[j] - margin, 0.0);
      }
    }
  }
};

// M = U diag(s) V' with U thin (m x min(m, r)), V full (r x r), s sorted down.  A wide M (the
// usual level: a few rows, many free directions) goes through the QR of M' first, M' = Q [R; 0]:
// the SVD of the small R' gives U, s and the first columns of V, and Q's last columns are the
// rest of V (the null space of M) at the cost of one Householder QR instead of a full r x r SVD.
void level_svd(const Mat& m_mat, Mat& u, Vec& s, Mat& v) {
  const Eigen::Index m = m_mat.rows(), r = m_mat.cols();
  if (m < r) {
    Eigen::HouseholderQR<Mat> qr(m_mat.transpose());
    v = qr.householderQ();  // r x r
    const Mat rt = qr.matrixQR().topRows(m).triangularView<Eigen::Upper>().toDenseMatrix()
                       .transpose();  // m x m
    Eigen::JacobiSVD<Mat> small(rt, Eigen::ComputeFullU | Eigen::ComputeFullV);
    u = small.matrixU();
    s = small.singularValues();
    v.leftCols(m) = v.leftCols(m) * small.matrixV();
  } else {
    // Tall and well conditioned (a posture level, say): the eigenvectors of M'M are V and
    // s = sqrt(eig), U = M V / s, several times cheaper than a Jacobi SVD.  Only when every
    // singular value is above 1e-4 s_max: the squares lose the accuracy of the small ones
    // (eps s_max^2), so a level whose rank is in question goes to the Jacobi SVD below,
    // and the rank decision (s > rank_tol max(1, s_max), rank_tol ~1e-9) is the same.
    Eigen::SelfAdjointEigenSolver<Mat> eig(m_mat.transpose() * m_mat);
    if (eig.info() == Eigen::Success) {
      const Vec& lam = eig.eigenvalues();  // ascending
      const double lam_max = lam[r - 1];
      if (lam_max > 0.0 && lam[0] > 1e-8 * lam_max) {
        s = lam.reverse().cwiseSqrt();
        v = eig.eigenvectors().rowwise().reverse();
        u = (m_mat * v) * s.cwiseInverse().asDiagonal();
        return;
      }
    }
    // Tall: Jacobi on M (after its own QR preconditioner); r x r V is thin and full alike.
    Eigen::JacobiSVD<Mat> svd(m_mat, Eigen::ComputeThinU | Eigen::ComputeFullV);
    u = svd.matrixU();
    s = svd.singularValues();
    v = svd.matrixV();
  }
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

HierarchyOutput solve_hierarchy(const HierarchyInput& in, const Fallback& fallback,
                                bool force_fallback) {
  const Eigen::Index n = in.a.cols();
  const int n_levels = static_cast<int>(in.starts.size()) - 1;
  const double lam = in.damping;
  HierarchyOutput out;
  out.status.reserve(n_levels);
  out.iterations.reserve(n_levels);
  out.ranks.reserve(n_levels);
  out.times.reserve(n_levels);

  Vec x = Vec::Zero(n);
  Limits limits{in.lower, in.upper, in.g_mat, in.g_lower, in.g_upper, {}};
  std::vector<Eigen::Index> free_cols;
  bool any_fixed = false;
  if (in.bounded) {
    for (Eigen::Index i = 0; i < n; ++i) {
      x[i] = std::min(std::max(in.lower[i], 0.0), in.upper[i]);
      const double width = in.upper[i] - in.lower[i];
      const bool finite = std::isfinite(in.lower[i]) || std::isfinite(in.upper[i]);
      if (finite && width > kFixedWidth) limits.rows_in.push_back(i);
      if (width > kFixedWidth) {
        free_cols.push_back(i);
      } else {
        any_fixed = true;
      }
    }
  }
  double excess = (in.bounded && in.g_mat.rows()) ? limits.excess(x) : 0.0;

  // z_basis: an orthonormal basis of the null space of the levels solved so far; `identity`
  // stands for Z = I (nothing solved yet, nothing fixed) without forming it.
  bool identity = !any_fixed;
  Mat z_basis;
  Eigen::Index r = n;
  if (any_fixed) {
    r = static_cast<Eigen::Index>(free_cols.size());
    z_basis = Mat::Zero(n, r);
    for (Eigen::Index j = 0; j < r; ++j) z_basis(free_cols[j], j) = 1.0;
  }

  Mat m_mat, zv, c_mat, u_mat, v_mat;
  Vec c, h, g, y, x_new, l_vec, u_vec, s;
  for (int k = 0; k < n_levels; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    const Eigen::Index i0 = in.starts[k], i1 = in.starts[k + 1];
    const Eigen::Index mk = i1 - i0;
    if (mk == 0 || r == 0) {
      out.status.push_back(mk == 0 ? kEmpty : kNoFreedom);
      out.iterations.push_back(0);
      out.ranks.push_back(0);
      out.times.push_back(seconds_since(t0));
      continue;
    }
    const auto a_k = in.a.middleRows(i0, mk);
    const auto sw = in.sqrt_w.segment(i0, mk);
    if (identity) {
      m_mat = sw.asDiagonal() * a_k;
    } else {
      m_mat.noalias() = sw.asDiagonal() * (a_k * z_basis);
    }
    c = (in.b.segment(i0, mk) - a_k * x).cwiseProduct(sw);
    // z = V y with M = U S V': the level's Hessian becomes diag(s^2 + lambda).  The whole of V
    // is needed (its last columns span the next null space), U only up to the rank.
    level_svd(m_mat, u_mat, s, v_mat);
    const double s_max = s.size() ? s[0] : 0.0;
    Eigen::Index rank = 0;
    for (Eigen::Index i = 0; i < s.size(); ++i) {
      if (s[i] > in.rank_tol * std::max(1.0, s_max)) ++rank;
    }
    if (identity) {
      zv = v_mat;
    } else {
      zv.noalias() = z_basis * v_mat;
    }
    h = Vec::Constant(r, lam);
    h.head(rank) += s.head(rank).cwiseAbs2();
    if (lam > 0.0) {
      g.noalias() = lam * (zv.transpose() * x);
    } else {
      g = Vec::Zero(r);
    }
    if (rank) {
      g.head(rank) -= s.head(rank).cwiseProduct(u_mat.leftCols(rank).transpose() * c);
    }
    // Unconstrained optimum (directions without curvature, lambda = 0, are left at 0).
    y.resize(r);
    for (Eigen::Index i = 0; i < r; ++i) y[i] = h[i] > 0.0 ? -g[i] / h[i] : 0.0;
    x_new = x + zv * y;
    int n_it = 0;
    int status = kClosedForm;
    if (in.bounded) {
      double new_excess = limits.excess(x_new);
      if (new_excess > kBoundTol) {
        const double tol_in = std::max(kBoundTol, excess);
        bool done = false;
        if (!force_fallback) {
          limits.level_rows(x, zv, 2.0 * in.eps_abs, c_mat, l_vec, u_vec);
          // Curvature-free directions (damping 0) get a negligible one; h[0] is the largest.
          const Vec h_reg = h.cwiseMax(1e-12 * std::max(1.0, h[0]));
          QPResult qp = dual_qp(h_reg, g, c_mat, l_vec, u_vec, in.max_iter);
          n_it = qp.iterations;
          if (qp.status == QPStatus::optimal &&
              kkt_ok(qp.y, qp.lam, h_reg, g, c_mat, l_vec, u_vec, kKktTol)) {
            Vec x_try = x + zv * qp.y;
            const double ex = limits.excess(x_try);
            if (ex <= tol_in) {
              x_new = std::move(x_try);
              new_excess = ex;
              status = kSolved;
              done = true;
            }
          }
        }
        if (!done) {
          // The Python chain decides this level (it raises SolverError when nothing works).
          FallbackAnswer fb = fallback(k, x, excess, zv, h, g);
          x_new = std::move(fb.x);
          n_it += fb.iterations;
          new_excess = fb.excess;
          status = kSolvedFallback;
          ++out.n_fallback;
        }
      }
      excess = new_excess;
    }
    x = x_new;
    z_basis = zv.rightCols(r - rank);
    identity = false;
    r -= rank;
    out.status.push_back(status);
    out.iterations.push_back(n_it);
    out.ranks.push_back(static_cast<int>(rank));
    out.times.push_back(seconds_since(t0));
  }
  if (in.bounded) x = x.cwiseMax(in.lower).cwiseMin(in.upper);
  out.residuals = Vec::Zero(n_levels);
  const Vec res = in.a * x - in.b;
  for (int k = 0; k < n_levels; ++k) {
    out.residuals[k] = res.segment(in.starts[k], in.starts[k + 1] - in.starts[k]).norm();
  }
  out.x = std::move(x);
  return out;
}

}  // namespace smoothik
