#include "hierarchy.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <vector>

namespace smoothik {
namespace {

// The constants of smoothik/hierarchy.py, with the same names.
constexpr double kBoundTol = 1e-10;
constexpr double kFixedWidth = 1e-12;
constexpr double kKktTol = 1e-9;

// The margin a rank certificate keeps above (or below) the reference's tolerance: 1.1 where
// M = sqrt(W) A Z is the reference's to the bit (nothing solved above: Z = I or a selection of
// joints), 2 below solved levels, whose rounding Z carries (wide_level_damped).
double rank_margin(bool exact_rows) { return exact_rows ? 1.1 : 2.0; }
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
  mutable Vec gx;  // G x, kept between calls (sized once)

  // Largest excursion of x beyond the box and the general rows (0 inside).
  double excess(const Vec& x) const {
    double e = 0.0;
    for (Eigen::Index i = 0; i < x.size(); ++i) {
      e = std::max(e, std::max(lo[i] - x[i], x[i] - hi[i]));
    }
    if (gen.rows()) {
      gx.noalias() = gen * x;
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
    // The box rows gathered column by column (contiguous in C and in Z V).
    for (Eigen::Index col = 0; col < zv.cols(); ++col) {
      const double* from = zv.col(col).data();
      double* to = c.col(col).data();
      for (Eigen::Index j = 0; j < nb; ++j) to[j] = from[rows_in[j]];
    }
    for (Eigen::Index j = 0; j < nb; ++j) {
      const Eigen::Index i = rows_in[j];
      l[j] = std::min(lo[i] - x[i] + margin, 0.0);
      u[j] = std::max(hi[i] - x[i] - margin, 0.0);
    }
    if (gen.rows()) {
      // A few rows times a few dozen columns: dot products of contiguous rows and columns,
      // without the packing of a general matrix product.
      c.bottomRows(gen.rows()).noalias() = gen.lazyProduct(zv);
      gx.noalias() = gen * x;
      for (Eigen::Index j = 0; j < gen.rows(); ++j) {
        l[nb + j] = std::min(glo[j] - gx[j] + margin, 0.0);
        u[nb + j] = std::max(ghi[j] - gx[j] - margin, 0.0);
      }
    }
  }
};

// The Householder QR of a level-sized matrix (a few dozen rows, a dozen columns), M = Q R, in
// Eigen's layout and with Eigen's reflectors (makeHouseholder's sign and scaling): R on and above
// the diagonal, reflector k's essential part v_k below it, its coefficient tau_k, and
// Q = H_0 H_1 ... with H_k = I - tau_k [1; v_k] [1; v_k]' acting on rows k and below.  Written
// out, with Q formed and applied by the same loops, because at these sizes Eigen's kernels
// spend about as many instructions again on setting up their per-column block expressions and
// matrix-vector products as on the arithmetic.
class SmallQR {
 public:
  explicit SmallQR(Mat a) : qr_(std::move(a)) { factor(); }
  const Mat& matrixQR() const { return qr_; }

  // Q itself (rows x rows).
  Mat q() const {
    Mat q = Mat::Identity(qr_.rows(), qr_.rows());
    // From the last reflector back: H_k then touches only the block Q(k:, k:).
    for (Eigen::Index k = tau_.size() - 1; k >= 0; --k) {
      for (Eigen::Index j = k; j < q.cols(); ++j) reflect(k, q.col(j).data());
    }
    return q;
  }

  // b <- b Q (b has rows() columns), applied column by column: contiguous columns of b.
  template <class Block>
  void apply_on_the_right(Block&& b) const {
    const Eigen::Index rows = qr_.rows();
    Vec w(b.rows());
    for (Eigen::Index k = 0; k < tau_.size(); ++k) {
      const double tau = tau_[k];
      if (tau == 0.0) continue;
      const double* v = qr_.col(k).data();
      // w = b [1; v_k] on columns k and after; then b -= tau w [1; v_k]'.  (Assigned as
      // a block: w never resizes.)
      w.head(w.size()) = b.col(k);
      for (Eigen::Index j = k + 1; j < rows; ++j) w += v[j] * b.col(j);
      w *= tau;
      b.col(k) -= w;
      for (Eigen::Index j = k + 1; j < rows; ++j) b.col(j) -= v[j] * w;
    }
  }

  // Q' d.
  Vec apply_transpose(Vec d) const {
    for (Eigen::Index k = 0; k < tau_.size(); ++k) reflect(k, d.data());
    return d;
  }

 private:
  // x <- H_k x for a column x of rows() entries.
  void reflect(Eigen::Index k, double* x) const {
    const double tau = tau_[k];
    if (tau == 0.0) return;
    const double* v = qr_.col(k).data();
    double w = x[k];
    for (Eigen::Index i = k + 1; i < qr_.rows(); ++i) w += v[i] * x[i];
    w *= tau;
    x[k] -= w;
    for (Eigen::Index i = k + 1; i < qr_.rows(); ++i) x[i] -= w * v[i];
  }

  void factor() {
    const Eigen::Index rows = qr_.rows(), cols = qr_.cols();
    const Eigen::Index size = std::min(rows, cols);
    tau_.resize(size);
    // makeHouseholder's threshold: a tail this small is taken as zero (no reflection).
    constexpr double kTiny = std::numeric_limits<double>::min();
    for (Eigen::Index k = 0; k < size; ++k) {
      double* v = qr_.col(k).data();
      double tail_sq = 0.0;
      for (Eigen::Index i = k + 1; i < rows; ++i) tail_sq += v[i] * v[i];
      const double c0 = v[k];
      double tau = 0.0, beta = c0;
      if (tail_sq <= kTiny) {
        for (Eigen::Index i = k + 1; i < rows; ++i) v[i] = 0.0;
      } else {
        beta = std::sqrt(c0 * c0 + tail_sq);
        if (c0 >= 0.0) beta = -beta;
        const double scale = 1.0 / (c0 - beta);
        for (Eigen::Index i = k + 1; i < rows; ++i) v[i] *= scale;
        tau = (beta - c0) / beta;
      }
      tau_[k] = tau;
      v[k] = beta;
      for (Eigen::Index j = k + 1; j < cols; ++j) reflect(k, qr_.col(j).data());
    }
  }

  Mat qr_;
  Vec tau_;
};

// The SVD of M (rows >= cols), U thin: the eigenvectors of M'M give V nearly, several times
// cheaper than a Jacobi SVD, and one-sided Jacobi rotations on the columns of M V finish it.
// The squares alone would lose the small singular values (their error is eps s_max² in s²,
// about 1e-8 s_max in s, far above the rank tolerance ~1e-9); the columns of M V, nearly
// orthogonal already, converge in a sweep or two, and their norms are the singular values
// to eps s_max, as a Jacobi SVD's.  False (the caller's Jacobi SVD) if the eigensolver or the
// sweeps fail.
bool small_svd(const Mat& m_mat, Mat& u, Vec& s, Mat& v) {
  const Eigen::Index rows = m_mat.rows(), r = m_mat.cols();
  if (r == 0 || rows < r) return false;
  Eigen::SelfAdjointEigenSolver<Mat> eig(m_mat.transpose() * m_mat);
  if (eig.info() != Eigen::Success) return false;
  v = eig.eigenvectors().rowwise().reverse();  // largest first
  Mat a = m_mat * v;                           // columns a_i = s_i u_i, nearly
  constexpr double kOrthTol = 1e-15;
  Vec sq = a.colwise().squaredNorm().transpose();  // kept up to date through the rotations
  bool converged = false;
  for (int sweep = 0; sweep < 30 && !converged; ++sweep) {
    converged = true;
    for (Eigen::Index i = 0; i + 1 < r; ++i) {
      for (Eigen::Index j = i + 1; j < r; ++j) {
        const double gamma = a.col(i).dot(a.col(j));
        if (!(std::abs(gamma) > kOrthTol * std::sqrt(sq[i] * sq[j]))) continue;
        converged = false;
        // The rotation that makes columns i and j orthogonal (Rutishauser's formulas).
        const double zeta = (sq[j] - sq[i]) / (2.0 * gamma);
        const double t = std::copysign(1.0, zeta) / (std::abs(zeta) + std::hypot(1.0, zeta));
        const double c = 1.0 / std::hypot(1.0, t), sn = c * t;
        for (Mat* x : {&a, &v}) {
          for (Eigen::Index k = 0; k < x->rows(); ++k) {
            const double xi = (*x)(k, i), xj = (*x)(k, j);
            (*x)(k, i) = c * xi - sn * xj;
            (*x)(k, j) = sn * xi + c * xj;
          }
        }
        sq[i] = a.col(i).squaredNorm();
        sq[j] = a.col(j).squaredNorm();
      }
    }
  }
  if (!converged || !all_finite(a)) return false;
  // Sorted down, as an SVD's.
  std::vector<Eigen::Index> order(r);
  Vec norms = a.colwise().norm().transpose();
  for (Eigen::Index i = 0; i < r; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&norms](Eigen::Index x, Eigen::Index y) { return norms[x] > norms[y]; });
  Mat v_sorted(r, r);
  s.resize(r);
  u.resize(rows, r);
  for (Eigen::Index i = 0; i < r; ++i) {
    const Eigen::Index o = order[i];
    s[i] = norms[o];
    v_sorted.col(i) = v.col(o);
    // A zero column's direction is arbitrary: U is read only up to the rank.
    if (norms[o] > 0.0) {
      u.col(i) = a.col(o) / norms[o];
    } else {
      u.col(i).setZero();
    }
  }
  v = std::move(v_sorted);
  return true;
}

// small_svd, or Eigen's Jacobi SVD (after its own QR preconditioner) where that declines; M has
// rows >= cols, so U thin and V full (cols x cols).
void svd_of(const Mat& m_mat, Mat& u, Vec& s, Mat& v) {
  if (small_svd(m_mat, u, s, v)) return;
  Eigen::JacobiSVD<Mat> svd(m_mat, Eigen::ComputeThinU | Eigen::ComputeFullV);
  u = svd.matrixU();
  s = svd.singularValues();
  v = svd.matrixV();
}

// M = U diag(s) V' with U thin (m x min(m, r)), V full (r x r), s sorted down; returns
// The columns of M that are exactly zero (`unused`: null directions as they are) and the
// others (`used`), each in order.
void split_zero_columns(const Mat& m_mat, std::vector<Eigen::Index>& used,
                        std::vector<Eigen::Index>& unused) {
  used.reserve(m_mat.cols());
  for (Eigen::Index j = 0; j < m_mat.cols(); ++j) {
    ((m_mat.col(j).array() == 0.0).all() ? unused : used).push_back(j);
  }
}

// The r x r basis [P_u B, P_0] of a basis B of the used coordinates (n_used x n_used): B's
// columns on the used rows, then the unit vectors of the unused ones.
Mat embed_used(const Mat& b_used, const std::vector<Eigen::Index>& used,
               const std::vector<Eigen::Index>& unused) {
  const Eigen::Index n_used = static_cast<Eigen::Index>(used.size());
  const Eigen::Index r = n_used + static_cast<Eigen::Index>(unused.size());
  Mat basis = Mat::Zero(r, r);
  for (Eigen::Index j = 0; j < n_used; ++j) {
    for (Eigen::Index i = 0; i < n_used; ++i) basis(used[i], j) = b_used(i, j);
  }
  for (Eigen::Index j = 0; j < r - n_used; ++j) basis(unused[j], n_used + j) = 1.0;
  return basis;
}

// zv = Z V (n x r), Z the null-space basis of the levels above (nullptr: Z = I, n = r).
//
// A wide M (the usual level: a few rows, many free directions) goes through the QR of M'
// first, M' = Q [R; 0], so M = R' Q₁' with Q₁ the first m columns of Q: the SVD of the small
// m x m R' = U S W' gives U, s and V = [Q₁ W, Q₂] (Q₂, the rest of Q, spans the null space of
// M).  Z V is then Z Q with its first m columns turned by W: the Householder reflectors are
// applied to Z (n r m operations) instead of forming Q and multiplying (n r² operations).
//
// With Z = I, the columns of M that are exactly zero (the joints a level's tasks do not move:
// the arms and the head for the feet) are null directions as they are: only the other columns
// are decomposed, and V is theirs with the unit vectors of the zero columns after them.
void level_decompose(const Mat& m_mat, const Mat* z_basis, Mat& u, Vec& s, Mat& zv) {
  const Eigen::Index m = m_mat.rows(), r = m_mat.cols();
  if (z_basis == nullptr && m > 0) {
    std::vector<Eigen::Index> used, unused;
    split_zero_columns(m_mat, used, unused);
    const Eigen::Index n_used = static_cast<Eigen::Index>(used.size());
    if (n_used > 0 && n_used < r) {
      Mat m_used(m, n_used);
      for (Eigen::Index j = 0; j < n_used; ++j) m_used.col(j) = m_mat.col(used[j]);
      Mat u_used, v_used;
      Vec s_used;
      level_decompose(m_used, nullptr, u_used, s_used, v_used);
      // min(m, r) singular values, as for the whole M: the ones beyond min(m, n_used) are 0.
      const Eigen::Index k = std::min(m, r), k_used = s_used.size();
      s = Vec::Zero(k);
      s.head(k_used) = s_used;
      u = Mat::Zero(m, k);
      u.leftCols(k_used) = u_used.leftCols(k_used);
      zv = embed_used(v_used, used, unused);
      return;
    }
  }
  if (m < r) {
    SmallQR qr(m_mat.transpose());
    const Mat rt = qr.matrixQR().topRows(m).triangularView<Eigen::Upper>().toDenseMatrix()
                       .transpose();  // m x m
    Mat w;
    svd_of(rt, u, s, w);
    if (z_basis == nullptr) {
      zv = qr.q();  // r x r
    } else {
      zv = *z_basis;
      qr.apply_on_the_right(zv);
    }
    zv.leftCols(m) = zv.leftCols(m) * w;
    return;
  }
  Mat v;
  svd_of(m_mat, u, s, v);
  if (z_basis == nullptr) {
    zv = std::move(v);
  } else {
    zv.noalias() = *z_basis * v;
  }
}

// The inverse of the lower triangle L of `l` (n x n; what lies above its diagonal is not read)
// by forward substitution column by column, about n³/6 multiply-adds: column j of L^-1 is zero
// above row j, which a triangular solve on the identity (n³/2, through Eigen's blocked kernel)
// does not use.  Returns |L^-1|_F², summed as the columns are made: the rank certificates'
// bound 1 / |L^-1|_F² <= s_min(L)².  `inv` (nullptr: not kept) receives L^-1.
double lower_inverse(const Mat& l, Mat* inv) {
  const Eigen::Index n = l.rows();
  Vec col(n);
  if (inv != nullptr) inv->setZero(n, n);
  double total = 0.0;
  for (Eigen::Index j = 0; j < n; ++j) {
    for (Eigen::Index i = j; i < n; ++i) {
      double v = i == j ? 1.0 : 0.0;
      for (Eigen::Index k = j; k < i; ++k) v -= l(i, k) * col[k];
      col[i] = v / l(i, i);
      total += col[i] * col[i];
    }
    if (inv != nullptr) inv->col(j).tail(n - j) = col.tail(n - j);
  }
  return total;
}

// G = X'X (both halves) as dot products of X's contiguous columns: for the few-dozen-column
// matrices of a level, several times cheaper than Eigen's blocked rank update.
void gram_of(const Mat& x, Mat& g) {
  const Eigen::Index m = x.cols();
  g.resize(m, m);
  for (Eigen::Index j = 0; j < m; ++j) {
    for (Eigen::Index i = j; i < m; ++i) g(i, j) = g(j, i) = x.col(i).dot(x.col(j));
  }
}

// An upper bound of s_max(R) = |R|_2 within a factor m^(1/16) (1.17 at m = 12), by the
// spectral radius of G = R'R: rho(G) <= |G^p|_inf^(1/p) for any p, and |G^p|_inf <=
// sqrt(m) rho(G)^p for a symmetric G, here with p = 4 (two squarings, each scaled to unit
// norm so that nothing overflows).  Rounding moves the bound by about p m eps relative.
// |R|_F bounds s_max too, but only within sqrt(rank): 1.8 on a humanoid's feet.
double spectral_norm_bound(const Mat& r_mat) {
  const Eigen::Index m = r_mat.cols();
  Mat g(m, m), sq(m, m);
  gram_of(r_mat, g);
  double log_bound = 0.0;  // log |G^(2^j)|_inf after j squarings
  for (int j = 0; j <= 2; ++j) {
    if (j > 0) gram_of(sq, g);  // G G = G'G for a symmetric G
    const double norm = g.cwiseAbs().rowwise().sum().maxCoeff();
    if (!(norm > 0.0 && std::isfinite(norm))) return norm == 0.0 ? 0.0 : kInf;
    log_bound = 2.0 * log_bound + std::log(norm);
    sq = g / norm;
  }
  return std::exp(log_bound / 8.0);  // (|G^4|_inf^(1/4))^(1/2)
}

struct TallAnswer {
  bool done = false;  // false: take the rotated path (SVD) for this level
  bool ill_conditioned = false;  // declined because the factor could not certify the rank
  Vec x;
  double excess = 0.0;
  int status = kClosedForm;
  int iterations = 0;
};

// The rest of a level solved on a factor (tall_level, wide_level), its step x + B t: kept if it
// stays within the bounds, else the dual QP on the level's rows started from J0 = make_j0()
// (H^-1 = J0 J0'), whose answer is accepted when it passes the optimality check (gradient
// grad_of(y) = H y + g) and stays within the bounds; `done` false otherwise (the SVD route then
// decides).  B is the level's basis (nullptr: the identity).
template <class MakeJ0, class GradOf>
TallAnswer finish_factored(const Vec& x, const Mat* basis, const Vec& t, double excess,
                           const HierarchyInput& in, const Limits& limits, bool qp_allowed,
                           MakeJ0 make_j0, GradOf grad_of) {
  TallAnswer ans;
  auto step = [basis](const Vec& y) -> Vec { return basis ? Vec(*basis * y) : y; };
  Vec x_new = x + step(t);
  double new_excess = 0.0;
  int status = kClosedForm, n_it = 0;
  if (in.bounded) {
    new_excess = limits.excess(x_new);
    if (new_excess > kBoundTol) {
      if (!qp_allowed) return ans;
      const double tol_in = std::max(kBoundTol, excess);
      Mat c_mat;
      Vec l_vec, u_vec;
      limits.level_rows(x, basis ? *basis : Mat(Mat::Identity(t.size(), t.size())),
                        2.0 * in.eps_abs, c_mat, l_vec, u_vec);
      QPResult qp = dual_qp_from(make_j0(), t, c_mat, l_vec, u_vec, in.max_iter);
      n_it = qp.iterations;
      if (qp.status != QPStatus::optimal) return ans;
      if (!kkt_ok_grad(grad_of(qp.y), qp.y, qp.lam, c_mat, l_vec, u_vec, kKktTol)) return ans;
      Vec x_try = x + step(qp.y);
      const double ex = limits.excess(x_try);
      if (ex > tol_in) return ans;
      x_new = std::move(x_try);
      new_excess = ex;
      status = kSolved;
    }
  }
  ans.done = true;
  ans.x = std::move(x_new);
  ans.excess = in.bounded ? new_excess : excess;
  ans.status = status;
  ans.iterations = n_it;
  return ans;
}

// A tall level (rows >= free directions, the posture say) of full column rank leaves no
// freedom below, so its Hessian H = M'M + lambda I need not be rotated to a diagonal: a
// Cholesky factor H = L L' gives the closed form and, for the dual QP, J0 = L^-T, several
// times cheaper than the eigenvectors of M'M.  The factor certifies the rank the reference's
// SVD finds: lambda_min(H) >= 1 / |L^-1|_F² and s_max² <= trace(M'M), so when
// 1 / |L^-1|_F² - lambda > 1e-4 trace(M'M) (then s_min / s_max > 1e-2: the squared condition
// costs no accuracy at 1e-9) and > (10 rank_tol max(1, s_max))², every singular value is above
// the rank tolerance.  Otherwise, or if the QP's answer fails its checks, `done` is
// false and the level goes the rotated way (whose failures reach the Python chain).
TallAnswer tall_level(const Mat& m_mat, const Vec& c, const Mat* z_basis, const Vec& x,
                      double lam, const HierarchyInput& in, const Limits& limits, double excess,
                      bool force_fallback) {
  TallAnswer ans;
  Mat hess;
  gram_of(m_mat, hess);  // M'M
  const double trace = hess.trace();
  hess.diagonal().array() += lam;
  Eigen::LLT<Mat> llt(hess);
  if (llt.info() != Eigen::Success || !(trace > 0.0)) return ans;
  Mat l_inv;
  const double bound = 1.0 / lower_inverse(llt.matrixLLT(), &l_inv) - lam;  // <= s_min²
  const double floor_rank = 10.0 * in.rank_tol * std::max(1.0, std::sqrt(trace));
  if (!(bound > 1e-4 * trace && bound > floor_rank * floor_rank)) return ans;
  // g = lambda Z'x - M'c, y = -H^-1 g (the damping pulls x + Z y toward 0).
  Vec g = -(m_mat.transpose() * c);
  if (lam > 0.0) g += lam * (z_basis ? Vec(z_basis->transpose() * x) : x);
  const Vec y = -llt.solve(g);
  return finish_factored(
      x, z_basis, y, excess, in, limits, !force_fallback,
      [&l_inv] { return Mat(l_inv.transpose()); },
      [&hess, &g](const Vec& yy) { return Vec(hess * yy + g); });
}

// M' = Q [R; 0] for a wide M (m < r rows): rt = R' (m x m, lower triangular) and zq = Z Q
// (n x r; with Z = I, Q itself).  Q's first m columns span M's rows, the others its null
// space, so M Q = [R' 0].  The columns of M that are exactly zero are null directions as they
// are: with Z = I the joints the level's tasks do not move (the arms and the head for the
// feet), below solved levels the directions of Z those joints keep (the legs and the other arm
// for an observer promoted on one arm).  Only the other columns are factored, Q = [P_u Q_u, P_0]
// (P_u, P_0 selecting the used and the zero columns), so Z Q = [Z_u Q_u, Z_0]: the reflectors
// turn the used columns of Z alone.  False when fewer columns are used than M has rows (M is
// then rank-deficient: the SVD decides).
bool wide_qr(const Mat& m_mat, const Mat* z_basis, Mat& rt, Mat& zq) {
  const Eigen::Index m = m_mat.rows(), r = m_mat.cols();
  if (m == 0 || m >= r) return false;
  auto lower_of = [m](const Mat& qr) -> Mat {
    return qr.topRows(m).triangularView<Eigen::Upper>().toDenseMatrix().transpose();
  };
  std::vector<Eigen::Index> used, unused;
  split_zero_columns(m_mat, used, unused);
  const Eigen::Index n_used = static_cast<Eigen::Index>(used.size());
  if (n_used < m) return false;
  if (n_used < r) {
    Mat m_used_t(n_used, m);
    for (Eigen::Index j = 0; j < n_used; ++j) m_used_t.row(j) = m_mat.col(used[j]).transpose();
    SmallQR qr(m_used_t);
    rt = lower_of(qr.matrixQR());
    if (z_basis == nullptr) {
      zq = embed_used(qr.q(), used, unused);  // Q_u is n_used x n_used
    } else {
      zq.resize(z_basis->rows(), r);
      for (Eigen::Index j = 0; j < n_used; ++j) zq.col(j) = z_basis->col(used[j]);
      qr.apply_on_the_right(zq.leftCols(n_used));
      for (Eigen::Index j = 0; j < r - n_used; ++j) zq.col(n_used + j) = z_basis->col(unused[j]);
    }
    return true;
  }
  SmallQR qr(m_mat.transpose());
  rt = lower_of(qr.matrixQR());
  if (z_basis == nullptr) {
    zq = qr.q();
  } else {
    zq = *z_basis;
    qr.apply_on_the_right(zq);
  }
  return true;
}

// A wide level of certified full row rank, on the QR of wide_qr: in t (the step Z Q t) its
// Hessian is blockdiag(R R' + lambda I, lambda I) and its gradient g = lambda (ZQ)'x - [R c; 0],
// so a Cholesky factor of the small m x m block, L L' = R R' + lambda I, gives the closed form
// and, for the dual QP, J0 = blockdiag(L^-T, lambda^-1/2 I), where the reference rotates R'
// by its SVD.  The rank is certified as in tall_level (R has M's singular values): then every
// one is above the rank tolerance, the level consumes m directions, and the next null space is
// Z Q's last r - m columns, the very columns the SVD route keeps.  `done` is false (the SVD
// route decides) when the factor does not certify the rank, or when a bound binds with
// lambda = 0 (no curvature in the null directions) or the QP's answer fails its checks.
TallAnswer wide_level(const Mat& rt, const Mat& zq, const Vec& c, const Vec& x, double lam,
                      const HierarchyInput& in, const Limits& limits, double excess,
                      bool force_fallback) {
  TallAnswer ans;
  const Eigen::Index m = rt.rows(), r = zq.cols();
  const double trace = rt.squaredNorm();  // |M|_F² >= s_max²
  const double floor_rank = 10.0 * in.rank_tol * std::max(1.0, std::sqrt(trace));
  // s_min <= min |R_ii|: a level that cannot pass the certificate below (a rank-deficient
  // one, the stretched legs' feet) is told without the factor.
  const double r_min_sq = rt.diagonal().cwiseAbs2().minCoeff();
  if (!(r_min_sq > 1e-4 * trace && r_min_sq > floor_rank * floor_rank)) {
    ans.ill_conditioned = true;
    return ans;
  }
  Mat h1;
  gram_of(rt, h1);  // R R' = rt' rt
  h1.diagonal().array() += lam;
  Eigen::LLT<Mat> llt(h1);
  if (llt.info() != Eigen::Success || !(trace > 0.0)) return ans;
  Mat l_inv;
  const double bound = 1.0 / lower_inverse(llt.matrixLLT(), &l_inv) - lam;  // <= s_min²
  if (!(bound > 1e-4 * trace && bound > floor_rank * floor_rank)) {
    ans.ill_conditioned = true;
    return ans;
  }
  Vec g = Vec::Zero(r);
  if (lam > 0.0) g.noalias() = lam * (zq.transpose() * x);
  g.head(m).noalias() -= rt.transpose() * c;
  Vec t(r);
  t.head(m) = -llt.solve(g.head(m));
  if (lam > 0.0) {
    t.tail(r - m) = -g.tail(r - m) / lam;
  } else {
    t.tail(r - m).setZero();
  }
  auto make_j0 = [&l_inv, lam, m, r] {
    Mat j0 = Mat::Zero(r, r);
    j0.topLeftCorner(m, m) = l_inv.transpose();
    j0.diagonal().tail(r - m).setConstant(1.0 / std::sqrt(lam));
    return j0;
  };
  auto grad_of = [&h1, &g, lam, m, r](const Vec& y) {
    Vec grad = g;
    grad.head(m).noalias() += h1 * y.head(m);
    grad.tail(r - m) += lam * y.tail(r - m);
    return grad;
  };
  // No curvature in the null directions with lambda = 0: no dual QP (the SVD route's is).
  return finish_factored(x, &zq, t, excess, in, limits, !force_fallback && lam > 0.0, make_j0,
                         grad_of);
}

// A wide level of full row rank that wide_level declined for its conditioning (the feet of a
// humanoid whose knees are nearly straight: s_min / s_max ~ 1e-9 to 1e-8), with damping
// lambda > 0.  The rank is certified on R' itself, not on R R': s_min >= 1 / |R'^-1|_F >
// margin rank_tol max(1, b) >= margin rank_tol max(1, s_max), b = |R'|_F or, where that is too
// loose, spectral_norm_bound(R'), and a computed triangular inverse is accurate to about m eps
// cond(R') (below 1e-5 relative when the bound passes, as it then caps cond(R') at 1 / rank_tol).
// `exact_rows`: M is the reference's to the bit (Z = I or a selection of joints, nothing solved
// above), so the reference's singular values are these to eps s_max and a margin of 1.1 is far
// above every rounding; below solved levels, the null space Z carries their rounding, amplified
// by their conditioning, and the margin is 2.  (The feet's s_min is 1.2 to 10 times the rank
// tolerance: tall_level's factor 10 would turn them away.)  The step's range part t1
// minimises |R' t1 - c|² + lambda |t1 + x1|² (x1 the first m entries of (ZQ)'x), solved as
// the least-squares problem [R'; sqrt(lambda) I] t1 ≈ [c; -sqrt(lambda) x1] by a QR factor
// T: backward stable in cond([R'; sqrt(lambda) I]) = sqrt(cond(H)), where the Cholesky factor
// of H = R R' + lambda I (wide_level's) is so in cond(H), too coarse for 1e-9 here.  The null
// part and the dual QP are wide_level's, with J0 = blockdiag(T^-1, lambda^-1/2 I) (T'T = H).
// The SVD route, several times dearer, gives the same answer to rounding; it still decides
// when this declines (no damping, cond(H) over 1e10, the rank not certified, the closed form
// not stationary, or the QP's answer failing its checks).
TallAnswer wide_level_damped(const Mat& rt, const Mat& zq, const Vec& c, const Vec& x,
                             double lam, const HierarchyInput& in, const Limits& limits,
                             double excess, bool force_fallback, bool exact_rows) {
  constexpr double kMaxHessianCondition = 1e10;  // cond(H) <= (trace + lambda) / lambda
  TallAnswer ans;
  const Eigen::Index m = rt.rows(), r = zq.cols();
  const double trace = rt.squaredNorm();  // |M|_F² >= s_max²
  if (!(lam > 0.0 && trace > 0.0 && (trace + lam) / lam <= kMaxHessianCondition)) return ans;
  const double inv_sq = lower_inverse(rt, nullptr);  // 1 / inv_sq <= s_min²
  if (!std::isfinite(inv_sq)) return ans;
  const double margin = rank_margin(exact_rows);
  double s_max_bound = std::sqrt(trace);
  double floor_rank = margin * in.rank_tol * std::max(1.0, s_max_bound);
  if (!(1.0 / inv_sq > floor_rank * floor_rank) && s_max_bound > 1.0) {
    // |R'|_F may be loose: the tighter bound (a few small products) before the SVD route.
    s_max_bound = std::min(s_max_bound, spectral_norm_bound(rt));
    floor_rank = margin * in.rank_tol * std::max(1.0, s_max_bound);
  }
  if (!(1.0 / inv_sq > floor_rank * floor_rank)) return ans;
  const double sqrt_lam = std::sqrt(lam);
  Mat k_mat = Mat::Zero(2 * m, m);
  k_mat.topRows(m) = rt.triangularView<Eigen::Lower>();
  k_mat.bottomRows(m).diagonal().setConstant(sqrt_lam);
  SmallQR qr(k_mat);
  const Vec zx = zq.transpose() * x;
  Vec d(2 * m);
  d.head(m) = c;
  d.tail(m) = -sqrt_lam * zx.head(m);
  const Vec qd = qr.apply_transpose(d);
  const Mat t_up = qr.matrixQR().topRows(m).triangularView<Eigen::Upper>();
  // g as wide_level's (the gradient at t = 0), for the null part and the optimality check.
  Vec g = lam * zx;
  g.head(m).noalias() -= rt.transpose() * c;
  Vec t(r);
  t.head(m) = t_up.triangularView<Eigen::Upper>().solve(qd.head(m));
  t.tail(r - m) = -g.tail(r - m) / lam;
  // One step of refinement on the normal equations (R R' + lambda I) t1 = -g1, their residual
  // formed as R (R' t1) (no squared matrix) and solved on T'T: the corrected semi-normal
  // equations, which bring the answer to the SVD's accuracy where the level's residual is not
  // small (pick-a-book's recorded problems: 8.5e-9 -> 3.4e-9 of the reference, relative).  The
  // range part must then be stationary to rounding; else the SVD route decides.
  auto stationarity_of = [&rt, &g, lam, m](const Vec& t1) -> Vec {
    const Vec rt_t1 = rt.triangularView<Eigen::Lower>() * t1;
    return rt.transpose() * rt_t1 + lam * t1 + g.head(m);
  };
  const Vec w = t_up.transpose().triangularView<Eigen::Lower>().solve(stationarity_of(t.head(m)));
  t.head(m) -= t_up.triangularView<Eigen::Upper>().solve(w);
  const double stationarity = stationarity_of(t.head(m)).norm();
  if (!(stationarity <= kKktTol * (1.0 + g.head(m).norm() + trace * t.head(m).norm()))) {
    return ans;
  }
  auto make_j0 = [&t_up, sqrt_lam, m, r] {
    Mat j0 = Mat::Zero(r, r);
    Mat t_inv = Mat::Identity(m, m);
    t_up.triangularView<Eigen::Upper>().solveInPlace(t_inv);
    j0.topLeftCorner(m, m) = t_inv;
    j0.diagonal().tail(r - m).setConstant(1.0 / sqrt_lam);
    return j0;
  };
  auto grad_of = [&rt, &g, lam, m, r](const Vec& y) {  // H y + g, H = blockdiag(R R', 0) + lam
    Mat h1;
    gram_of(rt, h1);  // R R' = rt' rt
    h1.diagonal().array() += lam;
    Vec grad = g;
    grad.head(m).noalias() += h1 * y.head(m);
    grad.tail(r - m) += lam * y.tail(r - m);
    return grad;
  };
  return finish_factored(x, &zq, t, excess, in, limits, !force_fallback, make_j0, grad_of);
}

// A level of rank 0 in the null space Z (nullptr: the identity): Hessian lambda I, gradient
// lambda Z'x, so t = -Z'x, and J0 = lambda^-1/2 I for the dual QP when a bound binds (none
// without damping: `done` false, the SVD route decides).
TallAnswer rank_zero_level(const Mat* z_basis, const Vec& x, double lam, const HierarchyInput& in,
                           const Limits& limits, double excess, bool force_fallback) {
  const Eigen::Index r = z_basis ? z_basis->cols() : x.size();
  Vec g = Vec::Zero(r);
  if (lam > 0.0) g = lam * (z_basis ? Vec(z_basis->transpose() * x) : x);
  const Vec t = lam > 0.0 ? Vec(-g / lam) : Vec::Zero(r);
  auto make_j0 = [lam, r] { return Mat(Mat::Identity(r, r) / std::sqrt(lam)); };
  auto grad_of = [&g, lam](const Vec& y) { return Vec(g + lam * y); };
  return finish_factored(x, z_basis, t, excess, in, limits, !force_fallback && lam > 0.0, make_j0,
                         grad_of);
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
  Limits limits{in.lower, in.upper, in.g_mat, in.g_lower, in.g_upper, {}, {}};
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
  // Nothing solved yet: M = sqrt(W) A Z is the reference's to the bit (wide_level_damped).
  bool exact_rows = true;
  Mat z_basis;
  Eigen::Index r = n;
  if (any_fixed) {
    r = static_cast<Eigen::Index>(free_cols.size());
    z_basis = Mat::Zero(n, r);
    for (Eigen::Index j = 0; j < r; ++j) z_basis(free_cols[j], j) = 1.0;
  }

  Mat m_mat, zv, c_mat, u_mat, rt_mat, zq, w_mat;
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
      // sqrt(W) A Z by the rows' non-zeros: a task's row moves only its frame's support (a
      // posture row a single joint), so most of A is zero.
      m_mat = Mat::Zero(mk, r);
      for (Eigen::Index i = 0; i < mk; ++i) {
        for (Eigen::Index j = 0; j < n; ++j) {
          const double a_ij = a_k(i, j);
          if (a_ij != 0.0) m_mat.row(i) += a_ij * z_basis.row(j);
        }
        m_mat.row(i) *= sw[i];
      }
    }
    c = (in.b.segment(i0, mk) - a_k * x).cwiseProduct(sw);
    if (rank_margin(exact_rows) * m_mat.norm() < in.rank_tol) {
      // Every singular value is below rank_tol / margin <= the reference's tolerance: rank 0,
      // the level's rows count for nothing and its damping pulls x + Z t toward 0, t = -Z'x
      // (any orthonormal basis of the null space gives this x).  The null space stays Z.
      TallAnswer za = rank_zero_level(identity ? nullptr : &z_basis, x, lam, in, limits, excess,
                                      force_fallback);
      if (za.done) {
        x = std::move(za.x);
        excess = za.excess;
        out.status.push_back(za.status);
        out.iterations.push_back(za.iterations);
        out.ranks.push_back(0);
        out.times.push_back(seconds_since(t0));
        continue;
      }
    }
    if (mk >= r) {
      TallAnswer ta = tall_level(m_mat, c, identity ? nullptr : &z_basis, x, lam, in, limits,
                                 excess, force_fallback);
      if (ta.done) {
        // The whole of the remaining freedom is used: no null space below.
        x = std::move(ta.x);
        excess = ta.excess;
        r = 0;
        out.status.push_back(ta.status);
        out.iterations.push_back(ta.iterations);
        out.ranks.push_back(static_cast<int>(m_mat.cols()));
        out.times.push_back(seconds_since(t0));
        continue;
      }
    }
    const bool have_qr = mk < r && wide_qr(m_mat, identity ? nullptr : &z_basis, rt_mat, zq);
    if (have_qr) {
      TallAnswer wa = wide_level(rt_mat, zq, c, x, lam, in, limits, excess, force_fallback);
      if (wa.ill_conditioned) {
        wa = wide_level_damped(rt_mat, zq, c, x, lam, in, limits, excess, force_fallback,
                               exact_rows);
      }
      if (wa.done) {
        // Full row rank: the level consumes its m directions, Z Q's last r - m columns remain.
        x = std::move(wa.x);
        excess = wa.excess;
        z_basis = zq.rightCols(r - mk);
        identity = false;
        exact_rows = false;
        r -= mk;
        out.status.push_back(wa.status);
        out.iterations.push_back(wa.iterations);
        out.ranks.push_back(static_cast<int>(mk));
        out.times.push_back(seconds_since(t0));
        continue;
      }
    }
    // z = V y with M = U S V': the level's Hessian becomes diag(s^2 + lambda).  The whole of V
    // is needed (its last columns span the next null space), U only up to the rank.
    if (have_qr) {  // the SVD of the small R' on the QR already made (as level_decompose)
      svd_of(rt_mat, u_mat, s, w_mat);
      zv = std::move(zq);
      zv.leftCols(mk) = zv.leftCols(mk) * w_mat;
    } else {
      level_decompose(m_mat, identity ? nullptr : &z_basis, u_mat, s, zv);
    }
    const double s_max = s.size() ? s[0] : 0.0;
    Eigen::Index rank = 0;
    for (Eigen::Index i = 0; i < s.size(); ++i) {
      if (s[i] > in.rank_tol * std::max(1.0, s_max)) ++rank;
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
    exact_rows = false;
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
