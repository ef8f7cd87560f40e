// smoothik._core: the compiled hot path of smoothik (nanobind bindings).
// This unit imports NumPy's C API for all of them (numpy_out.hpp).
#define SMOOTHIK_NUMPY_IMPORT
#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <nanobind/nanobind.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "core_calls.hpp"
#include "dual_qp.hpp"
#include "guard_at.hpp"
#include "hierarchy.hpp"
#include "numpy_out.hpp"
#include "placements.hpp"

namespace nb = nanobind;
using namespace nb::literals;

// selfcollision.cpp
void bind_self_collision(nb::module_& m);
// task_rows.cpp
void bind_task_rows(nb::module_& m);
// limits.cpp
void bind_limits(nb::module_& m);
// obstacles.cpp
void bind_obstacles(nb::module_& m);
// guard.cpp
void bind_guard(nb::module_& m);
// correction.cpp
void bind_correction(nb::module_& m);
// promotion.cpp
void bind_promotion(nb::module_& m);
// coal_shapes.cpp
void bind_coal_shapes(nb::module_& m);
using smoothik::Mat;
using smoothik::RMat;
using smoothik::Vec;

PyTypeObject*& smoothik::placement_view_type() {
  static PyTypeObject* type = nullptr;
  return type;
}

namespace {

using VecRef = Eigen::Ref<const Vec>;
using RMatRef = Eigen::Ref<const RMat>;
// A Python fallback gets row-major arrays, as numpy makes them.
using RMatOut = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// A new NumPy array holding v: through new_array, several times cheaper than nanobind's Eigen
// caster (which exports through NumPy's Python-level constructor), on every solve.
smoothik::NumpyOut to_numpy(const Vec& v) {
  double* data;
  smoothik::NumpyOut out = smoothik::new_array({static_cast<size_t>(v.size())}, data);
  std::copy(v.data(), v.data() + v.size(), data);
  return out;
}

// The level statuses by code (hierarchy.hpp, LevelStatus) as smoothik.core names them:
// interned strings made once and held for the module's life.
PyObject* status_name(int code) {
  static PyObject* names[5] = {nullptr, nullptr, nullptr, nullptr, nullptr};
  static const char* const text[5] = {"closed_form", "solved", "solved_fallback", "no_freedom",
                                      "empty"};
  if (code < 0 || code > 4) throw nb::value_error("unknown level status");
  if (names[code] == nullptr) {
    names[code] = PyUnicode_InternFromString(text[code]);
    if (names[code] == nullptr) throw nb::python_error();
  }
  return names[code];
}

// A tuple of Python objects made by `item` from each of `values` (a new reference each).
template <class T, class Item>
nb::tuple tuple_of(const std::vector<T>& values, Item item) {
  PyObject* t = PyTuple_New(static_cast<Py_ssize_t>(values.size()));
  if (t == nullptr) throw nb::python_error();
  nb::tuple out = nb::steal<nb::tuple>(t);
  for (size_t i = 0; i < values.size(); ++i) {
    PyObject* o = item(values[i]);
    if (o == nullptr) throw nb::python_error();
    PyTuple_SET_ITEM(t, static_cast<Py_ssize_t>(i), o);
  }
  return out;
}

// A read-only NumPy copy of v (a HierarchySolution's x and residuals are read-only).
smoothik::NumpyOut to_readonly_numpy(const Vec& v) {
  smoothik::NumpyOut out = to_numpy(v);
  PyArray_CLEARFLAGS(reinterpret_cast<PyArrayObject*>(out.ptr()), NPY_ARRAY_WRITEABLE);
  return out;
}

// The solve's tuple, the fields of smoothik.hierarchy.HierarchySolution as they are: (x,
// residuals, status names, iterations, ranks, times, n_fallback), x and residuals read-only,
// the others tuples (building them in Python was about a third of a solve's Python time).
nb::tuple solution_tuple(const smoothik::HierarchyOutput& out) {
  auto name = [](int code) {
    PyObject* o = status_name(code);
    Py_INCREF(o);
    return o;
  };
  auto integer = [](int v) { return PyLong_FromLong(v); };
  auto real = [](double v) { return PyFloat_FromDouble(v); };
  return nb::make_tuple(to_readonly_numpy(out.x), to_readonly_numpy(out.residuals),
                        tuple_of(out.status, name), tuple_of(out.iterations, integer),
                        tuple_of(out.ranks, integer), tuple_of(out.times, real), out.n_fallback);
}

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
  return solution_tuple(out);
}

// The inputs of HierarchySolver.solve read without copies when they are already what the Python
// validation would make of them (float64 C-contiguous arrays of the right shapes, finite rows,
// positive weights, ordered bounds, the inequalities feasible at the start point).  A level is a
// tuple or list (A, b) / (A, b, w), or an object with attributes A, b and w (smoothik.problem's
// LevelRows).  Anything else returns None: the Python validation then runs, and raises the error
// it names or converts.
using smoothik::CArr1;
using smoothik::CArr2;

bool read_weight(nb::handle w, Eigen::Index m, Vec& sqrt_w, Eigen::Index at) {
  if (w.is_none()) {
    sqrt_w.segment(at, m).setOnes();
    return true;
  }
  // A float subclass too: numpy's float64 scalars are one.
  if (PyFloat_Check(w.ptr()) || PyLong_CheckExact(w.ptr())) {
    const double v = PyFloat_AsDouble(w.ptr());
    if (PyErr_Occurred()) {
      PyErr_Clear();
      return false;
    }
    if (!(std::isfinite(v) && v > 0.0)) return false;
    sqrt_w.segment(at, m).setConstant(std::sqrt(v));
    return true;
  }
  CArr1 arr;
  if (!nb::try_cast(w, arr, false) || static_cast<Eigen::Index>(arr.shape(0)) != m) return false;
  for (Eigen::Index i = 0; i < m; ++i) {
    const double v = arr.data()[i];
    if (!(std::isfinite(v) && v > 0.0)) return false;
    sqrt_w[at + i] = std::sqrt(v);
  }
  return true;
}

// solve_levels with the fallback given in C++: the output, or nothing when the inputs need the
// Python validation.
std::optional<smoothik::HierarchyOutput> solve_levels_with(
    nb::handle levels, nb::handle lower, nb::handle upper, double damping, nb::handle g_mat_h,
    nb::handle g_lower_h, nb::handle g_upper_h, double rank_tol, double eps_abs, int max_iter,
    const smoothik::Fallback& fb) {
  const std::optional<smoothik::HierarchyOutput> none;
  if (!(PyList_CheckExact(levels.ptr()) || PyTuple_CheckExact(levels.ptr()))) return none;
  if (!(std::isfinite(damping) && damping >= 0.0) || max_iter < 1) return none;
  const Py_ssize_t n_levels = PySequence_Fast_GET_SIZE(levels.ptr());
  if (n_levels == 0) return none;
  std::vector<CArr2> a_list(n_levels);
  std::vector<CArr1> b_list(n_levels);
  // Owned: an attribute read from a LevelRows is a new reference.
  std::vector<nb::object> w_list(n_levels);
  std::vector<int> starts{0};
  Eigen::Index n = -1;
  for (Py_ssize_t k = 0; k < n_levels; ++k) {
    nb::handle level(PySequence_Fast_GET_ITEM(levels.ptr(), k));
    nb::object a_h, b_h;
    if (PyTuple_CheckExact(level.ptr()) || PyList_CheckExact(level.ptr())) {
      const Py_ssize_t len = PySequence_Fast_GET_SIZE(level.ptr());
      if (len != 2 && len != 3) return none;
      a_h = nb::borrow(PySequence_Fast_GET_ITEM(level.ptr(), 0));
      b_h = nb::borrow(PySequence_Fast_GET_ITEM(level.ptr(), 1));
      w_list[k] = len == 3 ? nb::borrow(PySequence_Fast_GET_ITEM(level.ptr(), 2)) : nb::none();
    } else {
      // A LevelRows (or anything with A, b and w): a missing attribute reads as None, refused.
      a_h = nb::getattr(level, "A", nb::none());
      b_h = nb::getattr(level, "b", nb::none());
      w_list[k] = nb::getattr(level, "w", nb::none());
      if (a_h.is_none() || b_h.is_none()) return none;
    }
    if (!nb::try_cast(a_h, a_list[k], false) || !nb::try_cast(b_h, b_list[k], false)) {
      return none;
    }
    const auto m = static_cast<Eigen::Index>(a_list[k].shape(0));
    const auto cols = static_cast<Eigen::Index>(a_list[k].shape(1));
    if (n < 0) n = cols;
    if (cols != n || static_cast<Eigen::Index>(b_list[k].shape(0)) != m) return none;
    starts.push_back(starts.back() + static_cast<int>(m));
  }
  const Eigen::Index total = starts.back();
  if (total == 0) return none;
  RMat a(total, n);
  Vec b(total), sqrt_w(total);
  for (Py_ssize_t k = 0; k < n_levels; ++k) {
    const Eigen::Index m = starts[k + 1] - starts[k];
    // The weights of a level without rows are validated too (the Python validation does).
    if (!read_weight(w_list[k], m, sqrt_w, starts[k])) return none;
    if (!m) continue;
    a.middleRows(starts[k], m) = Eigen::Map<const RMat>(a_list[k].data(), m, n);
    b.segment(starts[k], m) = Eigen::Map<const Vec>(b_list[k].data(), m);
  }
  if (!smoothik::all_finite(a) || !smoothik::all_finite(b)) return none;
  const bool has_ineq = !g_mat_h.is_none();
  RMat g_mat(0, n);
  Vec g_lower(0), g_upper(0);
  if (has_ineq) {
    CArr2 gm;
    CArr1 gl, gu;
    if (!nb::try_cast(g_mat_h, gm, false) || !nb::try_cast(g_lower_h, gl, false) ||
        !nb::try_cast(g_upper_h, gu, false)) {
      return none;
    }
    const auto p = static_cast<Eigen::Index>(gm.shape(0));
    if (static_cast<Eigen::Index>(gm.shape(1)) != n || static_cast<Eigen::Index>(gl.shape(0)) != p ||
        static_cast<Eigen::Index>(gu.shape(0)) != p) {
      return none;
    }
    g_mat = Eigen::Map<const RMat>(gm.data(), p, n);
    g_lower = Eigen::Map<const Vec>(gl.data(), p);
    g_upper = Eigen::Map<const Vec>(gu.data(), p);
  }
  const bool bounded = !lower.is_none() || !upper.is_none() || g_mat.rows() > 0;
  Vec lo = Vec::Constant(n, -std::numeric_limits<double>::infinity());
  Vec hi = Vec::Constant(n, std::numeric_limits<double>::infinity());
  for (int side = 0; side < 2; ++side) {
    nb::handle h = side == 0 ? lower : upper;
    if (h.is_none()) continue;
    CArr1 arr;
    if (!nb::try_cast(h, arr, false) || static_cast<Eigen::Index>(arr.shape(0)) != n) {
      return none;
    }
    (side == 0 ? lo : hi) = Eigen::Map<const Vec>(arr.data(), n);
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    // hi - lo >= 0 fails on NaN, crossed bounds and infinities on the wrong side.
    if (!(hi[i] - lo[i] >= 0.0)) return none;
  }
  if (g_mat.rows()) {
    // The start point x = clip(0, lo, hi) must satisfy the general rows (else Python raises).
    const Vec x0 = Vec::Zero(n).cwiseMax(lo).cwiseMin(hi);
    const Vec gx = g_mat * x0;
    for (Eigen::Index j = 0; j < gx.size(); ++j) {
      if (std::max(g_lower[j] - gx[j], gx[j] - g_upper[j]) > 1e-10) return none;
    }
  }
  smoothik::HierarchyInput in{a,       b,       sqrt_w,  starts,   bounded, lo,     hi,
                              g_mat,   g_lower, g_upper, damping,  rank_tol, eps_abs, max_iter};
  return smoothik::solve_hierarchy(in, fb, false);
}

nb::object solve_levels(nb::handle levels, nb::handle lower, nb::handle upper, double damping,
                        nb::handle g_mat_h, nb::handle g_lower_h, nb::handle g_upper_h,
                        double rank_tol, double eps_abs, int max_iter, nb::object fallback) {
  smoothik::Fallback fb = [&fallback](int k, const Vec& x, double base, const Mat& zv,
                                      const Vec& h, const Vec& g) {
    nb::object ans = fallback(k, x, base, RMatOut(zv), h, g);
    auto t = nb::cast<std::tuple<Vec, int, double>>(ans);
    return smoothik::FallbackAnswer{std::get<0>(t), std::get<1>(t), std::get<2>(t)};
  };
  const std::optional<smoothik::HierarchyOutput> out = solve_levels_with(
      levels, lower, upper, damping, g_mat_h, g_lower_h, g_upper_h, rank_tol, eps_abs, max_iter,
      fb);
  if (!out) return nb::none();
  return solution_tuple(*out);
}

// A level the compiled solve hands back (refine_step): the caller takes the reference's path.
struct NeedsReference {};

// The refinement's correction (smoothik.refine.Refiner) in one call: the level's rows at q' and
// the miss (refine_rows), the joint bounds at q' with the joints still outside their limits held
// (joint_bounds; Refiner's "outside" rule), the guard rows inequalities_of(lower, upper) gives
// ((G, lower, upper) or None; called only when the miss is not rounding), and the one-level
// solve.  Returns None when the miss is rounding, the correction delta (nv,) [rad or m], or
// False when the solve needs the Python path (its validation, or the Python chain for the
// level): the same arrays go to the same solve as Refiner's step by step, so the bits are the
// same.
nb::object refine_step(nb::handle level, const smoothik::In2& joint_jacobians,
                       nb::handle placements, const smoothik::In1& com,
                       const smoothik::In2& com_jacobian, const smoothik::In1& q_next,
                       const smoothik::In1& meant, double miss_tol, const smoothik::IndexIn& idx_q,
                       const smoothik::IndexIn& idx_v, const smoothik::In1& lower_q,
                       const smoothik::In1& upper_q, const smoothik::In1& max_step,
                       double damping, nb::object inequalities_of, double rank_tol,
                       double eps_abs, int max_iter, nb::object guard) {
  nb::object rows = smoothik::refine_rows(level, joint_jacobians, placements, com, com_jacobian,
                                          q_next, meant, miss_tol);
  if (rows.is_none()) return nb::none();
  nb::tuple bounds = smoothik::joint_bounds(q_next, idx_q, idx_v, lower_q, upper_q, max_step, 0.0);
  nb::object lower = bounds[0], upper = bounds[1];
  if (nb::cast<int>(bounds[2]) > 0) {
    // A joint still outside its limits is being brought back at the step bound already: the
    // correction may not move it by another step (strictly outside, as JointLimits.outside_v).
    double* lo = nb::cast<smoothik::NumpyOut>(lower).data();
    double* hi = nb::cast<smoothik::NumpyOut>(upper).data();
    for (size_t j = 0; j < idx_q.shape(0); ++j) {
      const double qi = q_next.data()[idx_q.data()[j * idx_q.stride(0)] * q_next.stride(0)];
      if (qi < lower_q.data()[j * lower_q.stride(0)] ||
          qi > upper_q.data()[j * upper_q.stride(0)]) {
        const int64_t iv = idx_v.data()[j * idx_v.stride(0)];
        lo[iv] = hi[iv] = 0.0;
      }
    }
  }
  nb::object g_mat = nb::none(), g_lower = nb::none(), g_upper = nb::none();
  if (!inequalities_of.is_none()) {
    // The guard rows in C++ when the observers and obstacles allow (GuardAt), else Python's.
    nb::object rows_g = nb::bool_(false);
    if (!guard.is_none()) {
      rows_g = nb::cast<const smoothik::GuardAt&>(guard).rows(
          placements, joint_jacobians, nb::cast<smoothik::In1>(lower),
          nb::cast<smoothik::In1>(upper));
    }
    if (rows_g.is(Py_False)) rows_g = inequalities_of(lower, upper);
    if (!rows_g.is_none()) {
      nb::tuple t = nb::cast<nb::tuple>(rows_g);
      if (nb::len(t) != 3) throw nb::value_error("inequalities_of must give (G, lower, upper)");
      g_mat = t[0];
      g_lower = t[1];
      g_upper = t[2];
    }
  }
  smoothik::Fallback fb = [](int, const Vec&, double, const Mat&, const Vec&,
                             const Vec&) -> smoothik::FallbackAnswer { throw NeedsReference{}; };
  std::optional<smoothik::HierarchyOutput> out;
  try {
    out = solve_levels_with(nb::make_tuple(rows), lower, upper, damping, g_mat, g_lower, g_upper,
                            rank_tol, eps_abs, max_iter, fb);
  } catch (const NeedsReference&) {
    return nb::bool_(false);
  }
  if (!out) return nb::bool_(false);
  return nb::cast(to_numpy(out->x));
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
  if (_import_array() < 0) throw nb::python_error();
  m.doc() =
      "smoothik's compiled hot path: the level hierarchy, its exact dual QP solver, the frame "
      "tasks' rows and the self-collision kernels.";
  bind_self_collision(m);
  bind_task_rows(m);
  bind_limits(m);
  bind_obstacles(m);
  bind_guard(m);
  bind_correction(m);
  bind_promotion(m);
  bind_coal_shapes(m);
  m.def(
      "register_placement_view",
      [](nb::handle type) {
        if (!PyType_Check(type.ptr()) ||
            !PyType_IsSubtype(reinterpret_cast<PyTypeObject*>(type.ptr()), &PyTuple_Type)) {
          throw nb::type_error("the placement view must be a tuple type");
        }
        Py_INCREF(type.ptr());  // held for the module's life, as the kernels read its instances
        smoothik::placement_view_type() = reinterpret_cast<PyTypeObject*>(type.ptr());
      },
      "type"_a,
      "The type (smoothik.robot.PlacementView) whose instances the kernels read as frame "
      "placements at addresses; called once by smoothik.robot.");
  m.def(
      "gather_placements",
      [](nb::handle placements, const smoothik::IndexIn& frames) {
        const smoothik::PlacementSource source(placements);
        const size_t n = frames.shape(0);
        double* h;
        smoothik::NumpyOut out = smoothik::new_array({n, 4, 4}, h);
        for (size_t i = 0; i < n; ++i) {
          double R[3][3], t[3];
          source.read(frames.data()[i * frames.stride(0)], R, t);
          double* hi = h + 16 * i;
          for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) hi[4 * r + c] = R[r][c];
            hi[4 * r + 3] = t[r];
          }
          hi[12] = hi[13] = hi[14] = 0.0;
          hi[15] = 1.0;
        }
        return out;
      },
      "placements"_a, "frames"_a,
      "(N, 4, 4) homogeneous placements of the frames (as SE3.homogeneous) from a placement "
      "view or a sequence of SE3.");
  m.def("solve_hierarchy", &solve_hierarchy, "a"_a, "b"_a, "sqrt_w"_a, "starts"_a, "bounded"_a,
        "lower"_a, "upper"_a, "g_mat"_a, "g_lower"_a, "g_upper"_a, "damping"_a, "rank_tol"_a,
        "eps_abs"_a, "max_iter"_a, "fallback"_a.none(), "force_fallback"_a = false,
        "The strict-priority hierarchy of smoothik.hierarchy (see smoothik.core).");
  m.def("solve_levels", &solve_levels, "levels"_a.none(), "lower"_a.none(), "upper"_a.none(),
        "damping"_a, "g_mat"_a.none(), "g_lower"_a.none(), "g_upper"_a.none(), "rank_tol"_a,
        "eps_abs"_a, "max_iter"_a, "fallback"_a,
        "HierarchySolver.solve's inputs as given, without copies: the solve's tuple, or None "
        "when they need the Python validation.");
  m.def("refine_step", &refine_step, "level"_a, "joint_jacobians"_a, "placements"_a, "com"_a,
        "com_jacobian"_a, "q_next"_a, "meant"_a, "miss_tol"_a, "idx_q"_a, "idx_v"_a,
        "lower_q"_a, "upper_q"_a, "max_step"_a, "damping"_a, "inequalities_of"_a.none(),
        "rank_tol"_a, "eps_abs"_a, "max_iter"_a, "guard"_a.none() = nb::none(),
        "The refinement's correction in one call (smoothik.refine.Refiner): None when the miss "
        "is rounding, delta (nv,) [rad or m], or False when the solve needs the Python path.");
  m.def("dual_qp", &dual_qp, "h"_a, "g"_a, "c"_a, "l"_a, "u"_a, "max_iter"_a = 300,
        "min 1/2 y'diag(h)y + g'y s.t. l <= C y <= u (Goldfarb-Idnani): (y or None, lam, "
        "status, iterations); status 0 optimal, 1 infeasible, 2 iteration limit, 3 bad input.");
}
