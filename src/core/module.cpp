// smoothik._core: the compiled hot path of smoothik (nanobind bindings).
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "dual_qp.hpp"
#include "hierarchy.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using smoothik::Mat;
using smoothik::RMat;
using smoothik::Vec;

namespace {

using VecRef = Eigen::Ref<const Vec>;
using RMatRef = Eigen::Ref<const RMat>;
// A Python fallback gets row-major arrays, as numpy makes them.
using RMatOut = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

nb::tuple solve_hierarchy(RMatRef a, VecRef b, VecRef sqrt_w, const std::vector<int>& starts,
                          bool bounded, VecRef lower, VecRef upper, RMatRef g_mat, VecRef g_lower,
                          VecRef g_upper, double damping, double rank_tol, double eps_abs,
                          int max_iter, nb::object fallback, bool force_fallback) {
  const Eigen::Index n = a.cols();
  const Eigen::Index total = starts.empty() ? -1 : starts.back();
  if (starts.size() < 2 || starts.front() != 0 || total != a.rows() || b.size() != a.rows() ||
      sqrt_w.size() != a.rows() || (bounded && (lower.size() != n || upper.size() != n)) ||
      (g_mat.rows() && g_mat.cols() != n) || g_lower.size() != g_mat.rows() ||
      g_upper.size() != g_mat.rows() || max_iter < 1) {
    throw nb::value_error("smoothik._core.solve_hierarchy: inconsistent shapes");
  }
  for (size_t k = 1; k < starts.size(); ++k) {
    if (starts[k] < starts[k - 1]) throw nb::value_error("starts must be non-decreasing");
  }
  smoothik::HierarchyInput in{a,       b,       sqrt_w,  starts,   bounded, lower,  upper,
                              g_mat,   g_lower, g_upper, damping,  rank_tol, eps_abs, max_iter};
  smoothik::Fallback fb = [&fallback](int k, const Vec& x, double base, const Mat& zv,
                                      const Vec& h, const Vec& g) {
    if (fallback.is_none()) throw nb::value_error("a level needs the fallback and none was given");
    nb::object ans = fallback(k, x, base, RMatOut(zv), h, g);
    auto t = nb::cast<std::tuple<Vec, int, double>>(ans);
    return smoothik::FallbackAnswer{std::get<0>(t), std::get<1>(t), std::get<2>(t)};
  };
  smoothik::HierarchyOutput out = smoothik::solve_hierarchy(in, fb, force_fallback);
  return nb::make_tuple(out.x, out.residuals, out.status, out.iterations, out.ranks, out.times,
                        out.n_fallback);
}

nb::tuple dual_qp(VecRef h, VecRef g, RMatRef c, VecRef l, VecRef u, int max_iter) {
  if (g.size() != h.size() || c.cols() != h.size() || l.size() != c.rows() ||
      u.size() != c.rows() || max_iter < 1) {
    throw nb::value_error("smoothik._core.dual_qp: inconsistent shapes");
  }
  smoothik::QPResult res = smoothik::dual_qp(h, g, Mat(c), l, u, max_iter);
  nb::object y = res.status == smoothik::QPStatus::optimal ? nb::cast(res.y) : nb::none();
  return nb::make_tuple(y, res.lam, static_cast<int>(res.status), res.iterations);
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "smoothik's compiled hot path: the level hierarchy and its exact dual QP solver.";
  m.def("solve_hierarchy", &solve_hierarchy, "a"_a, "b"_a, "sqrt_w"_a, "starts"_a, "bounded"_a,
        "lower"_a, "upper"_a, "g_mat"_a, "g_lower"_a, "g_upper"_a, "damping"_a, "rank_tol"_a,
        "eps_abs"_a, "max_iter"_a, "fallback"_a.none(), "force_fallback"_a = false,
        "The strict-priority hierarchy of smoothik.hierarchy (see smoothik.core).");
  m.def("dual_qp", &dual_qp, "h"_a, "g"_a, "c"_a, "l"_a, "u"_a, "max_iter"_a = 300,
        "min 1/2 y'diag(h)y + g'y s.t. l <= C y <= u (Goldfarb-Idnani): (y or None, lam, "
        "status, iterations); status 0 optimal, 1 infeasible, 2 iteration limit, 3 bad input.");
}
