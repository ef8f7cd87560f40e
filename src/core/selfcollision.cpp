// The self-collision kernels of smoothik.selfcollision in C++: every sphere/capsule pair's
// closest points, distance, normal and witnesses, the witnesses' relative Jacobians and their
// relative motion under a step.
//
// Operation for operation the NumPy reference's (_closed_form, SelfCollision._measure,
// _point_jacobians_into, SelfPass.relative_motion): the same products, sums and clamps in the
// same order, so that the results are the same bit for bit (tests/test_selfcollision_kernel.py
// compares them).  The progressive self-collision scenes need that: their level problems are
// ill-posed and turn a last-bit difference into another trajectory.  No FMA contraction: the
// module is compiled for plain x86-64 and with -ffp-contract=off (CMakeLists.txt).
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "numpy_out.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using RMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RMat3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Vec = Eigen::VectorXd;
using CArr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using IArr = nb::ndarray<const int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Out = smoothik::NumpyOut;

constexpr double kEps = 1e-18;  // squared length below which a segment is a point [m²]

double clip01(double x) {
  // np.maximum then np.minimum (no NaN reaches here: placements are finite).
  x = x >= 0.0 ? x : 0.0;
  return x <= 1.0 ? x : 1.0;
}

// A row of three as NumPy's einsum("ij,ij->i") sums it on this kind of machine (its SIMD loop
// adds the third product to the first, then the second): the same order keeps the two kernels
// bit-identical here; on another CPU they agree to rounding.
double dot3(const double* u, const double* v) { return (u[0] * v[0] + u[2] * v[2]) + u[1] * v[1]; }

// Euclidean norm as np.add.reduce / np.linalg.norm sum a row of three: in order.
double norm3(const double* u) { return std::sqrt((u[0] * u[0] + u[1] * u[1]) + u[2] * u[2]); }

using smoothik::new_array;

class SelfKernel {
 public:
  SelfKernel(const RMat3& seg_a, const RMat3& seg_b, std::vector<int64_t> ia,
             std::vector<int64_t> ib, const Vec& ra, const Vec& rb,
             std::vector<bool> point_a, std::vector<bool> point_b_only, const RMat& support)
      : seg_a_(seg_a), seg_b_(seg_b), ia_(std::move(ia)), ib_(std::move(ib)), ra_(ra), rb_(rb),
        point_a_(std::move(point_a)), point_b_only_(std::move(point_b_only)), support_(support) {
    const auto n = seg_a_.rows();
    const size_t p = ia_.size();
    if (seg_b_.rows() != n || support_.rows() != n || ib_.size() != p ||
        static_cast<size_t>(ra_.size()) != p || static_cast<size_t>(rb_.size()) != p ||
        point_a_.size() != p || point_b_only_.size() != p) {
      throw nb::value_error("SelfKernel: inconsistent sizes");
    }
    for (size_t k = 0; k < p; ++k) {
      if (ia_[k] < 0 || ia_[k] >= n || ib_[k] < 0 || ib_[k] >= n) {
        throw nb::value_error("SelfKernel: observer index out of range");
      }
    }
  }

  size_t pairs() const { return ia_.size(); }

  // Every pair at placements h (N, 4, 4): (distance, normal, witness_a, witness_b, the
  // witnesses in their frames); distances only when !full.
  nb::tuple measure(const CArr& h, bool full) const {
    const auto n = static_cast<size_t>(seg_a_.rows());
    if (h.ndim() != 3 || h.shape(0) != n || h.shape(1) != 4 || h.shape(2) != 4) {
      throw nb::value_error("SelfKernel.measure: placements must be (N, 4, 4)");
    }
    const double* H = h.data();
    // Segment ends in the world, per observer: R s + t (einsum's sums, then + t).
    std::vector<double> ends(6 * n);
    for (size_t o = 0; o < n; ++o) {
      const double* M = H + 16 * o;
      for (int i = 0; i < 3; ++i) {
        const double* row = M + 4 * i;
        ends[6 * o + i] = dot3(row, seg_a_.data() + 3 * o) + row[3];
        ends[6 * o + 3 + i] = dot3(row, seg_b_.data() + 3 * o) + row[3];
      }
    }
    const size_t p = pairs();
    double *dist, *nrm = nullptr, *wa = nullptr, *wb = nullptr, *la = nullptr, *lb = nullptr;
    Out dist_a = new_array({p}, dist);
    Out nrm_a, wa_a, wb_a, la_a, lb_a;
    if (full) {
      nrm_a = new_array({p, 3}, nrm);
      wa_a = new_array({p, 3}, wa);
      wb_a = new_array({p, 3}, wb);
      la_a = new_array({p, 3}, la);
      lb_a = new_array({p, 3}, lb);
    }
    for (size_t k = 0; k < p; ++k) {
      const double* ea = &ends[6 * ia_[k]];
      const double* eb = &ends[6 * ib_[k]];
      double d1[3], d2[3], r[3];
      for (int i = 0; i < 3; ++i) {
        d1[i] = ea[3 + i] - ea[i];
        d2[i] = eb[3 + i] - eb[i];
        r[i] = ea[i] - eb[i];
      }
      const double a = dot3(d1, d1), e = dot3(d2, d2), f = dot3(d2, r), c = dot3(d1, r),
                   b = dot3(d1, d2);
      const double safe_a = a <= kEps ? 1.0 : a;
      const double safe_e = e <= kEps ? 1.0 : e;
      const double ae = a * e;
      const double denom = ae - b * b;
      double s = denom > kEps * (ae >= kEps ? ae : kEps) ? (b * f - c * e) / denom : 0.0;
      s = clip01(s);
      double t = (b * s + f) / safe_e;
      const bool below = t < 0.0;
      if (below || t > 1.0) s = clip01(((below ? 0.0 : b) - c) / safe_a);
      t = clip01(t);
      if (point_a_[k]) {  // first segment a point: s = 0, t from f (0 when both are points)
        t = e <= kEps ? 0.0 : clip01(f / safe_e);
        s = 0.0;
      } else if (point_b_only_[k]) {  // second segment a point: t = 0, s from c
        s = clip01(-c / safe_a);
        t = 0.0;
      }
      double ca[3], cb[3], gap[3];
      for (int i = 0; i < 3; ++i) {
        ca[i] = ea[i] + s * d1[i];
        cb[i] = eb[i] + t * d2[i];
        gap[i] = cb[i] - ca[i];
      }
      const double axis_d = norm3(gap);
      dist[k] = axis_d - ra_[k] - rb_[k];
      if (!full) continue;
      double* nk = nrm + 3 * k;
      if (axis_d > 1e-12) {
        for (int i = 0; i < 3; ++i) nk[i] = gap[i] / axis_d;
      } else {
        fallback_normal(d1, d2, nk);
      }
      for (int i = 0; i < 3; ++i) {
        wa[3 * k + i] = ca[i] + ra_[k] * nk[i];
        wb[3 * k + i] = cb[i] - rb_[k] * nk[i];
      }
      to_local(H + 16 * ia_[k], wa + 3 * k, la + 3 * k);
      to_local(H + 16 * ib_[k], wb + 3 * k, lb + 3 * k);
    }
    if (!full) return nb::make_tuple(dist_a);
    return nb::make_tuple(dist_a, nrm_a, wa_a, wb_a, la_a, lb_a);
  }

  // (k, 3, nv) J_a − J_b of the witnesses of pairs `index` (world points fixed in their
  // frames; j (6, nv) the joints' world twists, Pinocchio's data.J).
  Out relative_jacobians(const CArr& j, const CArr& wa, const CArr& wb, const IArr& index) const {
    const auto nv = static_cast<size_t>(support_.cols());
    const size_t p = pairs();
    if (j.ndim() != 2 || j.shape(0) != 6 || j.shape(1) != nv || wa.ndim() != 2 ||
        wa.shape(0) != p || wa.shape(1) != 3 || wb.ndim() != 2 || wb.shape(0) != p ||
        wb.shape(1) != 3) {
      throw nb::value_error("SelfKernel.relative_jacobians: inconsistent shapes");
    }
    const size_t m = index.shape(0);
    double* out;
    Out out_a = new_array({m, 3, nv}, out);
    const double* J = j.data();
    std::vector<double> ja(3 * nv), jb(3 * nv);
    for (size_t q = 0; q < m; ++q) {
      const int64_t k = index.data()[q];
      if (k < 0 || static_cast<size_t>(k) >= p) throw nb::index_error("pair index out of range");
      point_jacobian(J, wa.data() + 3 * k, ia_[k], nv, ja.data());
      point_jacobian(J, wb.data() + 3 * k, ib_[k], nv, jb.data());
      double* o = out + 3 * nv * q;
      for (size_t x = 0; x < 3 * nv; ++x) o[x] = ja[x] - jb[x];
    }
    return out_a;
  }

  // (P, 3) displacement of each A witness relative to its B witness for the observers' world
  // twists tw (N, 6) = (support * dq) @ data.J.T: v₀ + ω × w at each witness.
  Out relative_motion(const CArr& tw, const CArr& wa, const CArr& wb) const {
    const auto n = static_cast<size_t>(seg_a_.rows());
    const size_t p = pairs();
    if (tw.ndim() != 2 || tw.shape(0) != n || tw.shape(1) != 6 || wa.ndim() != 2 ||
        wa.shape(0) != p || wb.ndim() != 2 || wb.shape(0) != p) {
      throw nb::value_error("SelfKernel.relative_motion: inconsistent shapes");
    }
    double* out;
    Out out_a = new_array({p, 3}, out);
    double va[3], vb[3];
    for (size_t k = 0; k < p; ++k) {
      velocity(tw.data() + 6 * ia_[k], wa.data() + 3 * k, va);
      velocity(tw.data() + 6 * ib_[k], wb.data() + 3 * k, vb);
      for (int i = 0; i < 3; ++i) out[3 * k + i] = va[i] - vb[i];
    }
    return out_a;
  }

 private:
  // Rᵀ (w − t) of placement M (4×4, row-major), the sum over the rows of R in order.
  static void to_local(const double* M, const double* w, double* out) {
    const double u[3] = {w[0] - M[3], w[1] - M[7], w[2] - M[11]};
    for (int i = 0; i < 3; ++i) out[i] = (M[i] * u[0] + M[4 + i] * u[1]) + M[8 + i] * u[2];
  }

  // v₀ + ω × w (np.cross's products and differences).
  static void velocity(const double* twist, const double* w, double* out) {
    const double* om = twist + 3;
    out[0] = twist[0] + (om[1] * w[2] - om[2] * w[1]);
    out[1] = twist[1] + (om[2] * w[0] - om[0] * w[2]);
    out[2] = twist[2] + (om[0] * w[1] - om[1] * w[0]);
  }

  // (3, nv) Jacobian of world point `pt` fixed in observer o's frame: (J_v − p × J_ω) masked
  // by the frame's support (row i of p × ω: p_j ω_k − p_k ω_j, (j, k) = (1,2), (2,0), (0,1)).
  void point_jacobian(const double* J, const double* pt, int64_t o, size_t nv,
                      double* out) const {
    static constexpr int kJ[3] = {1, 2, 0};
    static constexpr int kK[3] = {2, 0, 1};
    const double* sup = support_.data() + nv * o;
    for (int i = 0; i < 3; ++i) {
      const double* jv = J + nv * i;
      const double* wj = J + nv * (3 + kJ[i]);
      const double* wk = J + nv * (3 + kK[i]);
      const double pj = pt[kJ[i]], pk = pt[kK[i]];
      for (size_t v = 0; v < nv; ++v) {
        const double cross = pj * wk[v] - pk * wj[v];
        out[nv * i + v] = (jv[v] - cross) * sup[v];
      }
    }
  }

  // _fallback_normals for one pair whose axes meet: their plane's normal, else any direction
  // perpendicular to the one that is not a point, else +z.
  static void fallback_normal(const double* d1, const double* d2, double* out) {
    const double n[3] = {d1[1] * d2[2] - d1[2] * d2[1], d1[2] * d2[0] - d1[0] * d2[2],
                         d1[0] * d2[1] - d1[1] * d2[0]};
    const double norm = norm3(n);
    out[0] = 0.0;
    out[1] = 0.0;
    out[2] = 1.0;
    if (norm > 1e-12) {
      for (int i = 0; i < 3; ++i) out[i] = n[i] / norm;
      return;
    }
    const double* axis = norm3(d1) > 1e-12 ? d1 : d2;
    const double na = norm3(axis);
    if (!(na > 1e-12)) return;
    const double u[3] = {axis[0] / na, axis[1] / na, axis[2] / na};
    const double x[3] = {1.0, 0.0, 0.0}, y[3] = {0.0, 1.0, 0.0};
    const double* ref = std::abs(u[0]) < 0.9 ? x : y;
    const double v[3] = {u[1] * ref[2] - u[2] * ref[1], u[2] * ref[0] - u[0] * ref[2],
                         u[0] * ref[1] - u[1] * ref[0]};
    const double nv = norm3(v);
    for (int i = 0; i < 3; ++i) out[i] = v[i] / nv;
  }

  RMat3 seg_a_, seg_b_;
  std::vector<int64_t> ia_, ib_;
  Vec ra_, rb_;
  std::vector<bool> point_a_, point_b_only_;
  RMat support_;
};

}  // namespace

void bind_self_collision(nb::module_& m) {
  nb::class_<SelfKernel>(m, "SelfKernel",
                         "One robot's sphere/capsule self-collision pairs (smoothik.selfcollision).")
      .def(nb::init<const RMat3&, const RMat3&, std::vector<int64_t>, std::vector<int64_t>,
                    const Vec&, const Vec&, std::vector<bool>, std::vector<bool>, const RMat&>(),
           "seg_a"_a, "seg_b"_a, "ia"_a, "ib"_a, "ra"_a, "rb"_a, "point_a"_a,
           "point_b_only"_a, "support"_a)
      .def_prop_ro("pairs", &SelfKernel::pairs)
      .def("measure", &SelfKernel::measure, "h"_a, "full"_a = true,
           "Every pair at placements h (N, 4, 4): (distance, normal, witness_a, witness_b, "
           "local_a, local_b), or (distance,) when not full [m].")
      .def("relative_jacobians", &SelfKernel::relative_jacobians, "j"_a, "witness_a"_a,
           "witness_b"_a, "index"_a, "(k, 3, nv) J_a - J_b of the witnesses of pairs index.")
      .def("relative_motion", &SelfKernel::relative_motion, "twists"_a, "witness_a"_a,
           "witness_b"_a, "(P, 3) relative displacement of the witnesses for observer twists.");
}
