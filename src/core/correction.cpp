// One point's displacement corrected against K obstacles (smoothik.correction.correct_checked)
// in C++, for the built-in viscosity laws: the per-obstacle rules of docs/design.md §3, the
// viscosity-weighted average, and the safety check of the "bounded" overlap rule.  Where that
// check fails (the average would push into an obstacle or toward a zone's obstacle: a QP
// projection, rare) it returns None and the Python reference corrects the point.  The NumPy
// function stays the reference (tests/test_correction.py compares the two).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include "correction.hpp"
#include "numpy_out.hpp"
#include "obstacles.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace smoothik {

CorrectionState correct_point_into(const double dlt[3], const double* d0, const double* d1,
                                   const double* nrm, const double* dz, size_t k, int law,
                                   bool hard_only, bool paper, double out[3], double* eta,
                                   int& closest) {
  constexpr double kSafetyTolerance = 1e-12;  // smoothik.correction.SAFETY_TOLERANCE [m]
  // K is a handful of obstacles: the scratch lives on the stack up to 16 of them.
  constexpr size_t kOnStack = 16;
  double dn_stack[kOnStack], pull_stack[kOnStack];
  unsigned char acting_stack[kOnStack];
  std::vector<double> dn_heap, pull_heap;
  std::vector<unsigned char> acting_heap;
  double* dn = dn_stack;
  double* pull = pull_stack;
  unsigned char* acting_of = acting_stack;
  if (k > kOnStack) {
    dn_heap.resize(k);
    pull_heap.resize(k);
    acting_heap.resize(k);
    dn = dn_heap.data();
    pull = pull_heap.data();
    acting_of = acting_heap.data();
  }
  bool any_acting = false, any_hard = false;
  for (size_t i = 0; i < k; ++i) {
    const double* n = nrm + 3 * i;
    dn[i] = (n[0] * dlt[0] + n[1] * dlt[1]) + n[2] * dlt[2];  // normal part
    // margin < 0 exactly when obstacle i acts: d' < 0 (hard), or d' < D while approaching.
    const double margin = hard_only ? d1[i] : d1[i] - dz[i] * (dn[i] < 0.0 ? 1.0 : 0.0);
    const bool acting = margin < 0.0, hard = d1[i] < 0.0;
    acting_of[i] = acting;
    any_acting = any_acting || acting;
    any_hard = any_hard || hard;
    if (hard_only) {
      eta[i] = hard ? 1.0 : 0.0;
      pull[i] = d1[i] * eta[i];
      continue;
    }
    double s = std::min(std::max(1.0 - d1[i] / dz[i], 0.0), 1.0);
    if (law == kSmoothstepLaw) s = s * s * (3.0 - 2.0 * s);
    eta[i] = acting ? s : 0.0;  // a built-in law is 1 where d' <= 0
    // The part of the normal motion inside the zone: all of it when the point started inside.
    const double dn_in = std::min(std::max(d0[i] - dz[i], 0.0) + dn[i], 0.0);
    pull[i] = hard ? d1[i] : (eta[i] * eta[i]) * dn_in;
  }
  double weight = 0.0;
  for (size_t i = 0; i < k; ++i) weight += eta[i];
  closest = -1;
  if (!any_acting || !(weight > 0.0)) {
    std::copy(dlt, dlt + 3, out);
    std::fill(eta, eta + k, 0.0);
    return kFree;
  }
  double shift[3] = {0.0, 0.0, 0.0};
  for (size_t j = 0; j < 3; ++j) {
    for (size_t i = 0; i < k; ++i) shift[j] += pull[i] * nrm[3 * i + j];
    shift[j] *= -1.0 / weight;
  }
  double closest_d = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < k; ++i) {
    if (acting_of[i] && d1[i] < closest_d) {
      closest_d = d1[i];
      closest = static_cast<int>(i);
    }
  }
  if (!paper) {
    // Every obstacle: out of it (linearly predicted); a zone holding the end point: no more
    // approach toward it than asked.
    for (size_t i = 0; i < k; ++i) {
      const double* n = nrm + 3 * i;
      double bound = -d1[i];
      if (!hard_only && d1[i] < dz[i]) bound = std::max(bound, std::min(-dn[i], 0.0));
      const double along = (n[0] * shift[0] + n[1] * shift[1]) + n[2] * shift[2];
      if (along - bound < -kSafetyTolerance) return kNeedsProjection;
    }
  }
  for (size_t j = 0; j < 3; ++j) out[j] = dlt[j] + shift[j];
  return any_hard ? kHard : kZone;
}

}  // namespace smoothik

namespace {

using smoothik::In1;
using smoothik::In2;

// (state, corrected delta (3,), eta (K,), closest) or None (the safety projection is needed).
nb::object correct_point(const In1& delta, const In1& start_distance, const In1& end_distance,
                         const In2& end_normal, const In1& zone, int law, bool hard_only,
                         bool paper) {
  const size_t k = end_distance.shape(0);
  if (delta.shape(0) != 3 || start_distance.shape(0) != k || end_normal.shape(0) != k ||
      end_normal.shape(1) != 3 || zone.shape(0) != k || k == 0) {
    throw nb::value_error("correct_point: delta (3,), distances and zone (K,), normals (K, 3), "
                          "K >= 1");
  }
  if (law != smoothik::kLinearLaw && law != smoothik::kSmoothstepLaw) {
    throw nb::value_error("law: 0 linear, 1 smoothstep");
  }
  const double dlt[3] = {delta.data()[0], delta.data()[delta.stride(0)],
                         delta.data()[2 * delta.stride(0)]};
  // The inputs gathered contiguous (any strides come in: rows of the callers' arrays).
  std::vector<double> d0(k), d1(k), dz(k), nrm(3 * k);
  for (size_t i = 0; i < k; ++i) {
    d0[i] = start_distance.data()[i * start_distance.stride(0)];
    d1[i] = end_distance.data()[i * end_distance.stride(0)];
    dz[i] = zone.data()[i * zone.stride(0)];
    for (size_t j = 0; j < 3; ++j) {
      nrm[3 * i + j] = end_normal.data()[i * end_normal.stride(0) + j * end_normal.stride(1)];
    }
  }
  double *out, *eta;
  smoothik::NumpyOut out_arr = smoothik::new_array({3}, out);
  smoothik::NumpyOut eta_arr = smoothik::new_array({k}, eta);
  int closest = -1;
  const smoothik::CorrectionState state = smoothik::correct_point_into(
      dlt, d0.data(), d1.data(), nrm.data(), dz.data(), k, law, hard_only, paper, out, eta,
      closest);
  if (state == smoothik::kNeedsProjection) return nb::none();
  return nb::make_tuple(static_cast<int>(state), out_arr, eta_arr, closest);
}

// Every effector point's asked displacement corrected against the kernel's obstacles
// (smoothik.stack.correct_effectors): the points (E, 3) [m] and their asked displacements
// (E, 3) [m] measured (as balls of radius 0) before and after, each corrected as
// correct_point corrects it.  Returns (state (E,), corrected (E, 3), start distance (E, K),
// end distance (E, K), end normal (E, K, 3)); state -1 where the bounded rule's projection is
// needed (the caller corrects that point with the reference, from the distances returned).
nb::tuple correct_points(const smoothik::ObstacleKernel& kernel, const In2& points,
                         const In2& asked, const In1& zone, int law, bool hard_only,
                         bool paper) {
  const size_t e = points.shape(0), k = kernel.size();
  if (points.shape(1) != 3 || asked.shape(0) != e || asked.shape(1) != 3 ||
      zone.shape(0) != k || k == 0) {
    throw nb::value_error("correct_points: points and asked (E, 3), zone (K,), K >= 1 the "
                          "kernel's obstacles");
  }
  if (law != smoothik::kLinearLaw && law != smoothik::kSmoothstepLaw) {
    throw nb::value_error("law: 0 linear, 1 smoothstep");
  }
  int64_t* state;
  double *out, *d0, *d1, *n1;
  smoothik::IndexOut state_out = smoothik::new_index_array({e}, state);
  smoothik::NumpyOut out_arr = smoothik::new_array({e, 3}, out);
  smoothik::NumpyOut d0_arr = smoothik::new_array({e, k}, d0);
  smoothik::NumpyOut d1_arr = smoothik::new_array({e, k}, d1);
  smoothik::NumpyOut n1_arr = smoothik::new_array({e, k, 3}, n1);
  std::vector<double> dz(k), eta(k);
  for (size_t j = 0; j < k; ++j) dz[j] = zone.data()[j * zone.stride(0)];
  for (size_t i = 0; i < e; ++i) {
    double p[3], dlt[3], end[3], unused[3];
    for (size_t c = 0; c < 3; ++c) {
      p[c] = points.data()[i * points.stride(0) + c * points.stride(1)];
      dlt[c] = asked.data()[i * asked.stride(0) + c * asked.stride(1)];
      end[c] = p[c] + dlt[c];
    }
    for (size_t j = 0; j < k; ++j) {
      d0[i * k + j] = kernel.distance_to(j, p, unused);
      d1[i * k + j] = kernel.distance_to(j, end, n1 + 3 * (i * k + j));
    }
    int closest = -1;
    state[i] = smoothik::correct_point_into(dlt, d0 + i * k, d1 + i * k, n1 + 3 * i * k,
                                            dz.data(), k, law, hard_only, paper, out + 3 * i,
                                            eta.data(), closest);
  }
  return nb::make_tuple(state_out, out_arr, d0_arr, d1_arr, n1_arr);
}

}  // namespace

void bind_correction(nb::module_& m) {
  m.def("correct_point", &correct_point, "delta"_a, "start_distance"_a, "end_distance"_a,
        "end_normal"_a, "zone"_a, "law"_a, "hard_only"_a, "paper"_a,
        "(state 0 free / 1 zone / 2 hard, corrected delta (3,) [m], eta (K,), closest) of "
        "smoothik.correction.correct_checked for law 0 linear or 1 smoothstep; None where the "
        "bounded rule's safety projection is needed.");
  m.def("correct_points", &correct_points, "kernel"_a, "points"_a, "asked"_a, "zone"_a, "law"_a,
        "hard_only"_a, "paper"_a,
        "(state (E,), corrected (E, 3) [m], start distance (E, K), end distance (E, K), end "
        "normal (E, K, 3)) of E effector points and their asked displacements against the "
        "kernel's obstacles (smoothik.stack.correct_effectors); state as correct_point's, -1 "
        "where the bounded rule's projection is needed.");
}
