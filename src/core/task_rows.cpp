// The rows of smoothik's frame tasks in C++: the error and the Jacobian of a pose, of a point's
// position or of an orientation, in one call instead of some twenty NumPy and Pinocchio calls.
//
// Inputs are what Pinocchio computed for the update: data.J (the joints' Jacobians, world axes
// at the world origin, from computeJointJacobians) and the frame's placement oMf[frame].  The
// reference is smoothik.tasks.frame: getFrameJacobian in LOCAL_WORLD_ALIGNED, pin.log3 and
// pin.Jlog3.  Mathematically the same; the last bits may differ (tests/test_task_rows.py
// compares the two implementations and checks the Jacobians by finite differences).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "numpy_out.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <tuple>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

// Any strides: Pinocchio's arrays come column-major, a user's targets either way.
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::device::cpu>;
using In1 = nb::ndarray<const double, nb::ndim<1>, nb::device::cpu>;
using Out = smoothik::NumpyOut;

enum Kind : int { kPose = 0, kPosition = 1, kOrientation = 2 };

constexpr double kPi = 3.14159265358979323846;

struct M3 {
  double a[3][3];
};

M3 read33(const In2& x, const char* name) {
  if (x.shape(0) != 3 || x.shape(1) != 3) {
    throw nb::value_error((std::string(name) + " must be 3 x 3").c_str());
  }
  const double* p = x.data();
  const int64_t s0 = x.stride(0), s1 = x.stride(1);
  M3 m;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) m.a[i][j] = p[i * s0 + j * s1];
  }
  return m;
}

void read3(const In1& x, const char* name, double out[3]) {
  if (x.shape(0) != 3) throw nb::value_error((std::string(name) + " must have 3 values").c_str());
  const int64_t s = x.stride(0);
  for (int i = 0; i < 3; ++i) out[i] = x.data()[i * s];
}

using smoothik::new_array;

// w = log3(R) [rad] and its angle theta = |w|.  atan2 of (sin, cos) is accurate at every angle;
// near pi, where R - R' vanishes, the axis comes from the symmetric part (1 - cos) a a'.
void log3(const M3& r, double w[3], double& theta) {
  const double (&R)[3][3] = r.a;
  const double v[3] = {R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1]};  // 2 sin a
  const double c = std::min(1.0, std::max(-1.0, 0.5 * (R[0][0] + R[1][1] + R[2][2] - 1.0)));
  const double s = 0.5 * std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  theta = std::atan2(s, c);
  if (theta < 1e-4) {
    // theta / (2 sin theta) by its series (1 + theta²/6 + 7 theta⁴/360) / 2.
    const double t2 = theta * theta;
    const double f = 0.5 * (1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0);
    for (int i = 0; i < 3; ++i) w[i] = f * v[i];
    return;
  }
  if (theta < kPi - 1e-3) {
    const double f = theta / (2.0 * s);
    for (int i = 0; i < 3; ++i) w[i] = f * v[i];
    return;
  }
  // B = (R + R')/2 - c I = (1 - c) a a': the axis from B's largest diagonal entry, its sign
  // from v = 2 sin(theta) a.
  double b[3][3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) b[i][j] = 0.5 * (R[i][j] + R[j][i]) - (i == j ? c : 0.0);
  }
  int k = 0;
  if (b[1][1] > b[k][k]) k = 1;
  if (b[2][2] > b[k][k]) k = 2;
  const double one_c = 1.0 - c;
  double a[3];
  a[k] = std::sqrt(std::max(b[k][k], 0.0) / one_c);
  for (int j = 0; j < 3; ++j) {
    if (j != k) a[j] = b[k][j] / (one_c * a[k]);
  }
  const double dot = a[0] * v[0] + a[1] * v[1] + a[2] * v[2];
  const double sign = dot < 0.0 ? -1.0 : 1.0;
  const double norm = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  for (int i = 0; i < 3; ++i) w[i] = sign * theta * a[i] / norm;
}

// pin.Jlog3: d log3(R exp(dw)) / d dw = I + [w]x / 2 + (1/theta² - (1 + cos) / (2 theta sin)) [w]x².
void jlog3(const double w[3], double theta, double J[3][3]) {
  double coef;
  if (theta < 1e-4) {
    coef = 1.0 / 12.0 + theta * theta / 720.0;  // its series
  } else {
    coef = 1.0 / (theta * theta) - (1.0 + std::cos(theta)) / (2.0 * theta * std::sin(theta));
  }
  const double W[3][3] = {{0.0, -w[2], w[1]}, {w[2], 0.0, -w[0]}, {-w[1], w[0], 0.0}};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double w2 = 0.0;
      for (int k = 0; k < 3; ++k) w2 += W[i][k] * W[k][j];
      J[i][j] = (i == j ? 1.0 : 0.0) + 0.5 * W[i][j] + coef * w2;
    }
  }
}

// (error, jacobian) of a frame task (kind: 0 pose [m, rad], 1 position of local_point [m],
// 2 orientation [rad]) from data.J (6, nv), the frame's support mask (nv,: 1 where a velocity
// coordinate moves the frame), its placement (R, t) and the target (R*, p*).  Errors in world
// axes: p - p*, log3(R R*'); Jacobians for a step dq of the configuration.
std::tuple<Out, Out> frame_rows(const In2& joint_jacobians, const In1& support, const In2& rotation,
                                const In1& translation, const In1& local_point,
                                const In2& target_rotation, const In1& target_position, int kind) {
  if (kind != kPose && kind != kPosition && kind != kOrientation) {
    throw nb::value_error("kind must be 0 (pose), 1 (position) or 2 (orientation)");
  }
  const size_t nv = joint_jacobians.shape(1);
  if (joint_jacobians.shape(0) != 6 || support.shape(0) != nv) {
    throw nb::value_error("joint_jacobians must be (6, nv) and support (nv,)");
  }
  const M3 R = read33(rotation, "rotation");
  double t[3], local[3], p_target[3];
  read3(translation, "translation", t);
  read3(local_point, "local_point", local);
  read3(target_position, "target_position", p_target);
  const bool linear = kind != kOrientation, angular = kind != kPosition;
  const size_t rows = kind == kPose ? 6 : 3;
  double *e, *A;
  Out error = new_array({rows}, e);
  Out jacobian = new_array({rows, nv}, A);

  // The point whose velocity the linear rows give: the frame's origin or local_point.
  double p[3];
  for (int i = 0; i < 3; ++i) {
    p[i] = t[i];
    if (kind == kPosition) {
      for (int k = 0; k < 3; ++k) p[i] += R.a[i][k] * local[k];
    }
  }
  double jr[3][3] = {};  // Jlog3(R_err) R_err': world angular velocity -> rotation error rate
  if (linear) {
    for (int i = 0; i < 3; ++i) e[i] = p[i] - p_target[i];
  }
  if (angular) {
    const M3 Rt = read33(target_rotation, "target_rotation");
    M3 err;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        double sum = 0.0;
        for (int k = 0; k < 3; ++k) sum += R.a[i][k] * Rt.a[j][k];
        err.a[i][j] = sum;
      }
    }
    double w[3], theta, jl[3][3];
    log3(err, w, theta);
    jlog3(w, theta, jl);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        double sum = 0.0;
        for (int k = 0; k < 3; ++k) sum += jl[i][k] * err.a[j][k];
        jr[i][j] = sum;
      }
    }
    double* ea = e + (linear ? 3 : 0);
    for (int i = 0; i < 3; ++i) ea[i] = w[i];
  }

  const double* J = joint_jacobians.data();
  const int64_t js0 = joint_jacobians.stride(0), js1 = joint_jacobians.stride(1);
  const int64_t ss = support.stride(0);
  const size_t ang0 = linear ? 3 : 0;
  for (size_t j = 0; j < nv; ++j) {
    const bool moves = support.data()[j * ss] != 0.0;
    double v[3], omega[3];
    for (int i = 0; i < 3; ++i) {
      v[i] = J[i * js0 + j * js1];
      omega[i] = J[(i + 3) * js0 + j * js1];
    }
    if (linear) {
      // Velocity of p: v_O + omega x p (data.J's linear part is at the world origin).
      const double vp[3] = {v[0] + omega[1] * p[2] - omega[2] * p[1],
                            v[1] + omega[2] * p[0] - omega[0] * p[2],
                            v[2] + omega[0] * p[1] - omega[1] * p[0]};
      for (int i = 0; i < 3; ++i) A[i * nv + j] = moves ? vp[i] : 0.0;
    }
    if (angular) {
      for (int i = 0; i < 3; ++i) {
        const double r = jr[i][0] * omega[0] + jr[i][1] * omega[1] + jr[i][2] * omega[2];
        A[(ang0 + i) * nv + j] = moves ? r : 0.0;
      }
    }
  }
  return {error, jacobian};
}

}  // namespace

void bind_task_rows(nb::module_& m) {
  m.def("frame_rows", &frame_rows, "joint_jacobians"_a, "support"_a, "rotation"_a,
        "translation"_a, "local_point"_a, "target_rotation"_a, "target_position"_a, "kind"_a,
        "(error, jacobian) of a frame task from data.J and the frame's placement: kind 0 pose "
        "(6 rows: position [m], rotation [rad]), 1 position of local_point (3), 2 orientation "
        "(3); world axes, as smoothik.tasks.frame.");
}
