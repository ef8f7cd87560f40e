// The observers' promotions (smoothik.promotion.find_promotions, observer motion "jacobian")
// in one call: every anchor's displacement under pass 1's step, where it would end, the screen
// for observers entering a zone or an obstacle, each candidate's correction against every
// obstacle and the Jacobian of its anchor.
//
// The displacement of anchor a of observer i is v_O + omega x a, [v_O; omega] = J_w (s_i * dq):
// data.J (the joints' Jacobians, world axes at the origin) masked by the support s_i of the
// observer's frame.  A sphere's anchor is its centre, the same point for every obstacle: its
// end is measured exactly; a capsule's or a cylinder's end is predicted at first order (the
// anchor translates, its normal kept), and its candidate is corrected with the distances of
// *that* anchor to every other obstacle.  The NumPy functions stay the reference
// (tests/test_promotion_kernel.py compares the two).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include "correction.hpp"
#include "numpy_out.hpp"
#include "obstacles.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using smoothik::In1;
using smoothik::In2;
using smoothik::In3;
using smoothik::ObstacleKernel;
using Flags = nb::ndarray<const bool, nb::ndim<1>, nb::device::cpu>;

// (index, obstacle, state, delta, relative delta, start, end, end normals, corrected,
// jacobian) of every candidate observer, or None when no observer enters a zone.  state is
// smoothik::CorrectionState: -1 where the "bounded" rule's projection is needed (the caller
// corrects that candidate with the reference), 0 free (not promoted), 1 zone, 2 hard.
nb::object observer_promotions(const ObstacleKernel& kernel, const In2& joint_jacobians,
                               const In2& support, const In1& dq, const In3& anchors,
                               const In2& distances, const In3& normals, const Flags& is_sphere,
                               const In1& radii, const In1& zones, int law, bool hard_only,
                               bool paper, nb::handle obstacle_motion,
                               nb::handle start_distances) {
  const size_t n = distances.shape(0), k = distances.shape(1), nv = joint_jacobians.shape(1);
  if (kernel.size() != k || joint_jacobians.shape(0) != 6 || support.shape(0) != n ||
      support.shape(1) != nv || dq.shape(0) != nv || anchors.shape(0) != n ||
      anchors.shape(1) != k || anchors.shape(2) != 3 || normals.shape(0) != n ||
      normals.shape(1) != k || normals.shape(2) != 3 || is_sphere.shape(0) != n ||
      radii.shape(0) != n || zones.shape(0) != k || k == 0) {
    throw nb::value_error("observer_promotions: data.J (6, nv), support (N, nv), dq (nv,), "
                          "anchors and normals (N, K, 3), distances (N, K), is_sphere and radii "
                          "(N,), zones (K,), K the kernel's obstacles, K >= 1");
  }
  if (law != smoothik::kLinearLaw && law != smoothik::kSmoothstepLaw) {
    throw nb::value_error("law: 0 linear, 1 smoothstep");
  }
  const bool moved = !obstacle_motion.is_none();
  std::vector<double> motion, start;  // (K, 3) obstacle displacements, (N, K) start distances
  if (moved) {
    if (start_distances.is_none()) {
      throw nb::value_error("obstacle_motion needs start_distances (N, K): the distances to "
                            "the obstacles where they were");
    }
    const In2 om = nb::cast<In2>(obstacle_motion);
    const In2 d0 = nb::cast<In2>(start_distances);
    if (om.shape(0) != k || om.shape(1) != 3 || d0.shape(0) != n || d0.shape(1) != k) {
      throw nb::value_error("obstacle_motion (K, 3) and start_distances (N, K) come together");
    }
    motion.resize(3 * k);
    start.resize(n * k);
    for (size_t j = 0; j < k; ++j) {
      for (size_t c = 0; c < 3; ++c) {
        motion[3 * j + c] = om.data()[j * om.stride(0) + c * om.stride(1)];
      }
    }
    for (size_t i = 0; i < n; ++i) {
      for (size_t j = 0; j < k; ++j) {
        start[i * k + j] = d0.data()[i * d0.stride(0) + j * d0.stride(1)];
      }
    }
  }
  auto d_at = [&](size_t i, size_t j) {
    return distances.data()[i * distances.stride(0) + j * distances.stride(1)];
  };
  auto d_start = [&](size_t i, size_t j) { return moved ? start[i * k + j] : d_at(i, j); };
  auto anchor = [&](size_t i, size_t j, size_t c) {
    return anchors.data()[i * anchors.stride(0) + j * anchors.stride(1) +
                          c * anchors.stride(2)];
  };
  auto normal = [&](size_t i, size_t j, size_t c) {
    return normals.data()[i * normals.stride(0) + j * normals.stride(1) +
                          c * normals.stride(2)];
  };
  auto zone = [&](size_t j) { return zones.data()[j * zones.stride(0)]; };
  const double* jac = joint_jacobians.data();
  const int64_t js0 = joint_jacobians.stride(0), js1 = joint_jacobians.stride(1);
  auto support_at = [&](size_t i, size_t col) {
    return support.data()[i * support.stride(0) + col * support.stride(1)];
  };

  // Every pair's displacement, end distance and end normal; the candidates.
  std::vector<double> disp(n * k * 3), end(n * k), end_normal(n * k * 3);
  std::vector<size_t> candidates;
  for (size_t i = 0; i < n; ++i) {
    double twist[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    for (size_t col = 0; col < nv; ++col) {
      const double s = support_at(i, col) * dq.data()[col * dq.stride(0)];
      if (s == 0.0) continue;
      for (int t = 0; t < 6; ++t) twist[t] += s * jac[t * js0 + col * js1];
    }
    const bool sphere = is_sphere.data()[i * is_sphere.stride(0)];
    bool entering = false;
    for (size_t j = 0; j < k; ++j) {
      double* dd = &disp[3 * (i * k + j)];
      const double a[3] = {anchor(i, j, 0), anchor(i, j, 1), anchor(i, j, 2)};
      dd[0] = twist[0] + (twist[4] * a[2] - twist[5] * a[1]);
      dd[1] = twist[1] + (twist[5] * a[0] - twist[3] * a[2]);
      dd[2] = twist[2] + (twist[3] * a[1] - twist[4] * a[0]);
      double* ne = &end_normal[3 * (i * k + j)];
      if (sphere) {  // its centre (the anchor facing obstacle 0) moved, measured exactly
        const double* d_centre = &disp[3 * i * k];
        const double c[3] = {anchor(i, 0, 0) + d_centre[0], anchor(i, 0, 1) + d_centre[1],
                             anchor(i, 0, 2) + d_centre[2]};
        end[i * k + j] = kernel.distance_to(j, c, ne) - radii.data()[i * radii.stride(0)];
      } else {
        for (size_t c = 0; c < 3; ++c) ne[c] = normal(i, j, c);
        end[i * k + j] = d_at(i, j) + ((ne[0] * dd[0] + ne[1] * dd[1]) + ne[2] * dd[2]);
      }
      const double* om = moved ? &motion[3 * j] : nullptr;
      const double rel[3] = {dd[0] - (om ? om[0] : 0.0), dd[1] - (om ? om[1] : 0.0),
                             dd[2] - (om ? om[2] : 0.0)};
      const bool inside = end[i * k + j] < 0.0;
      const bool approach = (ne[0] * rel[0] + ne[1] * rel[1]) + ne[2] * rel[2] < 0.0;
      entering = entering || inside || (!hard_only && approach && end[i * k + j] < zone(j));
    }
    if (entering) candidates.push_back(i);
  }
  if (candidates.empty()) return nb::none();

  const size_t p = candidates.size();
  int64_t *index, *obstacle, *state;
  double *delta, *rel, *start_of, *end_of, *normals_of, *corrected, *jacobian;
  smoothik::IndexOut index_out = smoothik::new_index_array({p}, index);
  smoothik::IndexOut obstacle_out = smoothik::new_index_array({p}, obstacle);
  smoothik::IndexOut state_out = smoothik::new_index_array({p}, state);
  smoothik::NumpyOut delta_out = smoothik::new_array({p, 3}, delta);
  smoothik::NumpyOut rel_out = smoothik::new_array({p, 3}, rel);
  smoothik::NumpyOut start_out = smoothik::new_array({p, k}, start_of);
  smoothik::NumpyOut end_out = smoothik::new_array({p, k}, end_of);
  smoothik::NumpyOut normals_out = smoothik::new_array({p, k, 3}, normals_of);
  smoothik::NumpyOut corrected_out = smoothik::new_array({p, 3}, corrected);
  smoothik::NumpyOut jacobian_out = smoothik::new_array({p, 3, nv}, jacobian);
  std::vector<double> zone_of(k), eta(k);
  for (size_t j = 0; j < k; ++j) zone_of[j] = zone(j);
  for (size_t c = 0; c < p; ++c) {
    const size_t i = candidates[c];
    // The closest obstacle at the end (the first of equals, as argmin).
    size_t kc = 0;
    for (size_t j = 1; j < k; ++j) {
      if (end[i * k + j] < end[i * k + kc]) kc = j;
    }
    index[c] = static_cast<int64_t>(i);
    obstacle[c] = static_cast<int64_t>(kc);
    const double* dd = &disp[3 * (i * k + kc)];
    for (size_t x = 0; x < 3; ++x) {
      delta[3 * c + x] = dd[x];
      rel[3 * c + x] = dd[x] - (moved ? motion[3 * kc + x] : 0.0);
    }
    double* d0 = start_of + c * k;
    double* d1 = end_of + c * k;
    double* n1 = normals_of + c * k * 3;
    if (is_sphere.data()[i * is_sphere.stride(0)]) {
      for (size_t j = 0; j < k; ++j) {
        d0[j] = d_start(i, j);
        d1[j] = end[i * k + j];
        for (size_t x = 0; x < 3; ++x) n1[3 * j + x] = end_normal[3 * (i * k + j) + x];
      }
    } else {
      // The anchor facing obstacle kc, measured against every obstacle (as a point), before
      // (to each obstacle where it was) and after its displacement; kc keeps the pair's own.
      const double a[3] = {anchor(i, kc, 0), anchor(i, kc, 1), anchor(i, kc, 2)};
      const double a_end[3] = {a[0] + dd[0], a[1] + dd[1], a[2] + dd[2]};
      double scratch[3];
      for (size_t j = 0; j < k; ++j) {
        d1[j] = kernel.distance_to(j, a_end, n1 + 3 * j);
        if (moved) {
          const double a_then[3] = {a[0] + motion[3 * j], a[1] + motion[3 * j + 1],
                                    a[2] + motion[3 * j + 2]};
          d0[j] = kernel.distance_to(j, a_then, scratch);
        } else {
          d0[j] = kernel.distance_to(j, a, scratch);
        }
      }
      d0[kc] = d_start(i, kc);
      d1[kc] = end[i * k + kc];
      for (size_t x = 0; x < 3; ++x) n1[3 * kc + x] = end_normal[3 * (i * k + kc) + x];
    }
    int closest = -1;
    state[c] = smoothik::correct_point_into(&rel[3 * c], d0, d1, n1, zone_of.data(), k, law,
                                            hard_only, paper, &corrected[3 * c], eta.data(),
                                            closest);
    // The anchor's Jacobian: v_O + omega x a over the frame's support.
    const double a[3] = {anchor(i, kc, 0), anchor(i, kc, 1), anchor(i, kc, 2)};
    double* rows = jacobian + c * 3 * nv;
    for (size_t col = 0; col < nv; ++col) {
      const double s = support_at(i, col);
      const double* jc = jac + col * js1;
      const double w[3] = {jc[3 * js0], jc[4 * js0], jc[5 * js0]};
      rows[col] = s * (jc[0] + (w[1] * a[2] - w[2] * a[1]));
      rows[nv + col] = s * (jc[js0] + (w[2] * a[0] - w[0] * a[2]));
      rows[2 * nv + col] = s * (jc[2 * js0] + (w[0] * a[1] - w[1] * a[0]));
    }
  }
  return nb::make_tuple(index_out, obstacle_out, state_out, delta_out, rel_out, start_out,
                        end_out, normals_out, corrected_out, jacobian_out);
}

}  // namespace

void bind_promotion(nb::module_& m) {
  m.def("observer_promotions", &observer_promotions, "kernel"_a, "joint_jacobians"_a,
        "support"_a, "dq"_a, "anchors"_a, "distances"_a, "normals"_a, "is_sphere"_a, "radii"_a,
        "zones"_a, "law"_a, "hard_only"_a, "paper"_a, "obstacle_motion"_a.none() = nb::none(),
        "start_distances"_a.none() = nb::none(),
        "(index, obstacle, state, delta, relative delta, start distances, end distances, end "
        "normals, corrected delta, anchor Jacobian) of the observers pass 1's step dq takes "
        "into a zone or an obstacle (smoothik.promotion.find_promotions, observer motion "
        "\"jacobian\"), or None when none does. state: -1 the reference corrects it (the "
        "bounded rule's projection), 0 free, 1 zone, 2 hard.");
}
