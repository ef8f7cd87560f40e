// The joint bounds on a step dq at q, in C++: smoothik.limits.JointLimits.bounds's arithmetic
// (the same operations in the same order, so the same bits) in one call instead of ten NumPy
// calls, with the count of the joints outside their limits (JointLimits.outside_v).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include "core_calls.hpp"
#include "numpy_out.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using smoothik::In1;
using Idx = smoothik::IndexIn;

// (lower, upper, outside): lower = -max_step and upper = max_step, and for each limited joint
// j (q index idx_q[j], velocity index idx_v[j]) with lo = lower_q - q, hi = upper_q - q and
// cap = max_step[idx_v]: lower = min(max(lo, -cap), cap), upper = max(min(hi, cap), -cap).
// outside: how many of those joints are below lower_q - tol or above upper_q + tol.
}  // namespace

nb::tuple smoothik::joint_bounds(const In1& q, const Idx& idx_q, const Idx& idx_v,
                                 const In1& lower_q, const In1& upper_q, const In1& max_step,
                                 double tol) {
  const size_t nv = max_step.shape(0), n = idx_q.shape(0), nq = q.shape(0);
  if (idx_v.shape(0) != n || lower_q.shape(0) != n || upper_q.shape(0) != n) {
    throw nb::value_error("idx_q, idx_v, lower_q and upper_q must have one entry a joint");
  }
  double *lower, *upper;
  smoothik::NumpyOut lo_out = smoothik::new_array({nv}, lower);
  smoothik::NumpyOut hi_out = smoothik::new_array({nv}, upper);
  const int64_t ms = max_step.stride(0);
  for (size_t i = 0; i < nv; ++i) {
    upper[i] = max_step.data()[i * ms];
    lower[i] = -upper[i];
  }
  int outside = 0;
  for (size_t j = 0; j < n; ++j) {
    const int64_t iq = idx_q.data()[j * idx_q.stride(0)], iv = idx_v.data()[j * idx_v.stride(0)];
    if (iq < 0 || static_cast<size_t>(iq) >= nq || iv < 0 || static_cast<size_t>(iv) >= nv) {
      throw nb::value_error("a joint index is outside q or dq");
    }
    const double qi = q.data()[iq * q.stride(0)];
    const double lq = lower_q.data()[j * lower_q.stride(0)];
    const double uq = upper_q.data()[j * upper_q.stride(0)];
    const double cap = max_step.data()[iv * ms];
    lower[iv] = std::min(std::max(lq - qi, -cap), cap);
    upper[iv] = std::max(std::min(uq - qi, cap), -cap);
    if (qi < lq - tol || qi > uq + tol) ++outside;
  }
  return nb::make_tuple(lo_out, hi_out, outside);
}

void bind_limits(nb::module_& m) {
  m.def("joint_bounds", &smoothik::joint_bounds, "q"_a, "idx_q"_a, "idx_v"_a, "lower_q"_a,
        "upper_q"_a, "max_step"_a, "tol"_a,
        "(lower, upper, outside) on dq at q, as smoothik.limits.JointLimits.bounds, and the "
        "number of joints beyond their limits by more than tol [rad or m].");
}
