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
#include <nanobind/stl/vector.h>

#include "core_calls.hpp"
#include "placements.hpp"
#include "numpy_out.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <tuple>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using smoothik::In1;
using smoothik::In2;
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

// The rows of a frame task (kind: 0 pose [m, rad], 1 position of local_point [m], 2 orientation
// [rad]) into e (rows,) and A (rows, nv; row-major): from data.J (6, nv; strides js0, js1), the
// frame's support mask (nv,: 1 where a velocity coordinate moves the frame; stride ss), its
// placement (R, t) and the target (Rt, p_target).  Errors in world axes: p - p*, log3(R R*');
// Jacobians for a step dq of the configuration.  p_out: the point the linear rows move (the
// frame's origin or local_point) [m].
void frame_kernel(const double* J, int64_t js0, int64_t js1, size_t nv, const double* support,
                  int64_t ss, const M3& R, const double t[3], const double local[3], const M3& Rt,
                  const double p_target[3], int kind, double* e, double* A, double p_out[3]) {
  const bool linear = kind != kOrientation, angular = kind != kPosition;
  // The point whose velocity the linear rows give: the frame's origin or local_point.
  double p[3];
  for (int i = 0; i < 3; ++i) {
    p[i] = t[i];
    if (kind == kPosition) {
      for (int k = 0; k < 3; ++k) p[i] += R.a[i][k] * local[k];
    }
    p_out[i] = p[i];
  }
  double jr[3][3] = {};  // Jlog3(R_err) R_err': world angular velocity -> rotation error rate
  if (linear) {
    for (int i = 0; i < 3; ++i) e[i] = p[i] - p_target[i];
  }
  if (angular) {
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

  const size_t ang0 = linear ? 3 : 0;
  for (size_t j = 0; j < nv; ++j) {
    const bool moves = support[j * ss] != 0.0;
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
}

// (error, jacobian) of one frame task, as frame_kernel.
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
  double t[3], local[3], p_target[3], p[3];
  read3(translation, "translation", t);
  read3(local_point, "local_point", local);
  read3(target_position, "target_position", p_target);
  const M3 Rt = kind == kPosition ? M3{} : read33(target_rotation, "target_rotation");
  const size_t rows = kind == kPose ? 6 : 3;
  double *e, *A;
  Out error = new_array({rows}, e);
  Out jacobian = new_array({rows, nv}, A);
  frame_kernel(joint_jacobians.data(), joint_jacobians.stride(0), joint_jacobians.stride(1), nv,
               support.data(), support.stride(0), R, t, local, Rt, p_target, kind, e, A, p);
  return {error, jacobian};
}

// -- the rows of a whole stack -----------------------------------------------------------------
// One of smoothik's own tasks, its constant parts resolved once (smoothik.tasks.compiled builds
// it when the task is first used on a robot): what it reads from the kinematics and how its
// rows' right-hand side is made from its error.
enum SpecKind : int { kSpecCom = 3, kSpecJoints = 4 };

struct TaskSpec {
  int kind = 0;         // 0 pose, 1 position, 2 orientation, 3 centre of mass, 4 joints
  size_t rows = 0;      // rows of the task
  int frame = -1;       // frame index (kinds 0-2)
  bool effector = false;  // rows 0-2 are a position effector (its point is returned)
  std::vector<double> support;  // (nv,) kinds 0-2
  double local[3] = {0, 0, 0};
  M3 target_rotation{};
  double target_position[3] = {0, 0, 0};
  double gain = 1.0, max_step = 0.0, max_rotation_step = 0.0;
  std::vector<double> weights;  // (rows,)
  std::vector<int> select;      // com: the axes; joints: the q index of each row
  std::vector<int> columns;     // joints: the velocity index of each row
  std::vector<double> values;   // joints: the target of each row [rad or m]
};

using IntArr = smoothik::IndexIn;

std::vector<int> read_ints(const IntArr& x) {
  std::vector<int> out(x.shape(0));
  for (size_t i = 0; i < out.size(); ++i) out[i] = static_cast<int>(x.data()[i * x.stride(0)]);
  return out;
}

std::vector<double> read_vec(const In1& x) {
  std::vector<double> out(x.shape(0));
  for (size_t i = 0; i < out.size(); ++i) out[i] = x.data()[i * x.stride(0)];
  return out;
}

TaskSpec make_spec(int kind, int frame, const In1& support, const In1& local_point,
                   const In2& target_rotation, const In1& target_position, double gain,
                   double max_step, double max_rotation_step, const In1& weights,
                   const IntArr& select, const IntArr& columns, const In1& values, bool effector) {
  TaskSpec s;
  s.kind = kind;
  s.frame = frame;
  s.effector = effector;
  s.gain = gain;
  s.max_step = max_step;
  s.max_rotation_step = max_rotation_step;
  s.weights = read_vec(weights);
  switch (kind) {
    case kPose: case kPosition: case kOrientation:
      s.rows = kind == kPose ? 6 : 3;
      if (frame < 0) throw nb::value_error("a frame task needs a frame index >= 0");
      s.support = read_vec(support);
      read3(local_point, "local_point", s.local);
      s.target_rotation = read33(target_rotation, "target_rotation");
      read3(target_position, "target_position", s.target_position);
      if (effector && kind == kOrientation) throw nb::value_error("an orientation moves no point");
      break;
    case kSpecCom:
      s.select = read_ints(select);
      s.rows = s.select.size();
      read3(target_position, "target_position", s.target_position);
      for (int a : s.select) {
        if (a < 0 || a > 2) throw nb::value_error("centre-of-mass axes are 0, 1 or 2");
      }
      break;
    case kSpecJoints:
      s.select = read_ints(select);
      s.columns = read_ints(columns);
      s.values = read_vec(values);
      s.rows = s.select.size();
      if (s.columns.size() != s.rows || s.values.size() != s.rows) {
        throw nb::value_error("a joint task needs one q index, velocity index and value a row");
      }
      break;
    default:
      throw nb::value_error("kind must be 0 pose, 1 position, 2 orientation, 3 com or 4 joints");
  }
  if (s.weights.size() != s.rows) throw nb::value_error("one weight a row");
  if (effector && s.rows < 3) throw nb::value_error("an effector has 3 rows");
  return s;
}

// v scaled down, if needed, to Euclidean norm max_norm: smoothik.tasks.base.clamp_norm's
// arithmetic (NumPy's dot of 3 values sums them in order).
void clamp_norm(double* v, size_t n, double max_norm) {
  double sq = 0.0;
  for (size_t i = 0; i < n; ++i) sq += v[i] * v[i];
  const double norm = std::sqrt(sq);
  if (norm > max_norm) {
    const double f = max_norm / norm;
    for (size_t i = 0; i < n; ++i) v[i] *= f;
  }
}

using smoothik::CArr1;
using smoothik::CArr2;

// The rows (A, b, w, e) of every level: a TaskSpec's from the kinematics, any other task's as the
// Python reference gave them (a tuple of C-contiguous float64 A, b, w, e).  joint_jacobians is
// data.J, placements the frames' placements (smoothik.robot's PlacementView of data.oMf, or
// data.oMf itself; placements.hpp), com and com_jacobian the centre of mass and its Jacobian,
// q the configuration.  Returns the levels' (A, b, w, e) and the points of the TaskSpecs'
// effectors, in stack order (n, 3) [m].
struct LevelOut {
  Out A, b, w, e;
};

std::vector<LevelOut> build_levels(nb::handle levels, const In2& joint_jacobians,
                                   nb::handle placements, const In1& com,
                                   const In2& com_jacobian, const In1& q, Out& effector_points) {
  const size_t nv = joint_jacobians.shape(1);
  if (joint_jacobians.shape(0) != 6) throw nb::value_error("joint_jacobians must be (6, nv)");
  if (com.shape(0) != 3 || com_jacobian.shape(0) != 3 || com_jacobian.shape(1) != nv) {
    throw nb::value_error("com must be (3,) and com_jacobian (3, nv)");
  }
  nb::sequence level_seq = nb::borrow<nb::sequence>(levels);
  const size_t n_levels = nb::len(level_seq);
  struct Item {
    const TaskSpec* spec = nullptr;
    CArr2 A;
    CArr1 b, w, e;
    size_t rows = 0;
  };
  std::vector<std::vector<Item>> items(n_levels);
  size_t n_effectors = 0;
  for (size_t k = 0; k < n_levels; ++k) {
    nb::object level = level_seq[k];
    const size_t n_tasks = nb::len(level);
    items[k].resize(n_tasks);
    for (size_t i = 0; i < n_tasks; ++i) {
      nb::object task = level[i];
      Item& it = items[k][i];
      if (nb::isinstance<TaskSpec>(task)) {
        it.spec = nb::inst_ptr<TaskSpec>(task);
        it.rows = it.spec->rows;
        if (it.spec->kind <= kOrientation && it.spec->support.size() != nv) {
          throw nb::value_error("a task's support does not match the robot's nv");
        }
        if (it.spec->kind == kSpecJoints) {
          for (size_t r = 0; r < it.rows; ++r) {
            if (it.spec->select[r] < 0 || static_cast<size_t>(it.spec->select[r]) >= q.shape(0) ||
                it.spec->columns[r] < 0 || static_cast<size_t>(it.spec->columns[r]) >= nv) {
              throw nb::value_error("a joint task's indices are outside the robot");
            }
          }
        }
        n_effectors += it.spec->effector ? 1 : 0;
      } else {
        auto rows = nb::cast<std::tuple<CArr2, CArr1, CArr1, CArr1>>(task);
        it.A = std::get<0>(rows);
        it.b = std::get<1>(rows);
        it.w = std::get<2>(rows);
        it.e = std::get<3>(rows);
        it.rows = it.b.shape(0);
        if (it.A.shape(0) != it.rows || it.A.shape(1) != nv || it.w.shape(0) != it.rows ||
            it.e.shape(0) != it.rows) {
          throw nb::value_error("a task's rows must be A (m, nv), b, w and e (m,)");
        }
      }
    }
  }
  const smoothik::PlacementSource frames(placements);
  double* points;
  effector_points = new_array({n_effectors, 3}, points);
  size_t eff = 0;
  const double* J = joint_jacobians.data();
  const int64_t js0 = joint_jacobians.stride(0), js1 = joint_jacobians.stride(1);
  std::vector<LevelOut> out_levels;
  out_levels.reserve(n_levels);
  for (size_t k = 0; k < n_levels; ++k) {
    size_t m = 0;
    for (const Item& it : items[k]) m += it.rows;
    double *A, *b, *w, *e;
    Out A_out = new_array({m, nv}, A), b_out = new_array({m}, b), w_out = new_array({m}, w),
        e_out = new_array({m}, e);
    size_t row = 0;
    for (const Item& it : items[k]) {
      double* Ar = A + row * nv;
      double* br = b + row;
      double* er = e + row;
      if (it.spec == nullptr) {
        std::copy(it.A.data(), it.A.data() + it.rows * nv, Ar);
        std::copy(it.b.data(), it.b.data() + it.rows, br);
        std::copy(it.w.data(), it.w.data() + it.rows, w + row);
        std::copy(it.e.data(), it.e.data() + it.rows, er);
        row += it.rows;
        continue;
      }
      const TaskSpec& s = *it.spec;
      std::copy(s.weights.begin(), s.weights.end(), w + row);
      if (s.kind <= kOrientation) {
        M3 R;
        double t[3], p[3];
        frames.read(s.frame, R.a, t);
        frame_kernel(J, js0, js1, nv, s.support.data(), 1, R, t, s.local, s.target_rotation,
                     s.target_position, s.kind, er, Ar, p);
        for (size_t i = 0; i < s.rows; ++i) br[i] = -s.gain * er[i];
        if (s.kind == kPose) {
          clamp_norm(br, 3, s.max_step);
          clamp_norm(br + 3, 3, s.max_rotation_step);
        } else {
          clamp_norm(br, 3, s.kind == kPosition ? s.max_step : s.max_rotation_step);
        }
        if (s.effector) std::copy(p, p + 3, points + 3 * eff++);
      } else if (s.kind == kSpecCom) {
        const double* Jc = com_jacobian.data();
        const int64_t c0 = com_jacobian.stride(0), c1 = com_jacobian.stride(1);
        for (size_t i = 0; i < s.rows; ++i) {
          const int a = s.select[i];
          er[i] = com.data()[a * com.stride(0)] - s.target_position[a];
          for (size_t j = 0; j < nv; ++j) Ar[i * nv + j] = Jc[a * c0 + j * c1];
          br[i] = -s.gain * er[i];
        }
        clamp_norm(br, s.rows, s.max_step);
      } else {  // joints: e = q[select] - values, one 1 a row, each step clipped
        std::fill(Ar, Ar + s.rows * nv, 0.0);
        for (size_t i = 0; i < s.rows; ++i) {
          er[i] = q.data()[s.select[i] * q.stride(0)] - s.values[i];
          Ar[i * nv + s.columns[i]] = 1.0;
          br[i] = std::min(std::max(-s.gain * er[i], -s.max_step), s.max_step);
        }
      }
      row += s.rows;
    }
    out_levels.push_back({A_out, b_out, w_out, e_out});
  }
  return out_levels;
}

nb::tuple stack_rows(nb::handle levels, const In2& joint_jacobians, nb::handle placements,
                     const In1& com, const In2& com_jacobian, const In1& q) {
  Out points;
  std::vector<LevelOut> out = build_levels(levels, joint_jacobians, placements, com,
                                           com_jacobian, q, points);
  nb::list out_levels;
  for (const LevelOut& lv : out) out_levels.append(nb::make_tuple(lv.A, lv.b, lv.w, lv.e));
  return nb::make_tuple(nb::tuple(out_levels), points);
}

}  // namespace

// The refinement's rows (smoothik.refine.Refiner): the Jacobian A of one level's tasks at q' and
// the miss meant - e(q') [m or rad], or None when every |miss| < miss_tol (rounding).
nb::object smoothik::refine_rows(nb::handle level, const In2& joint_jacobians,
                                 nb::handle placements, const In1& com, const In2& com_jacobian,
                                 const In1& q, const In1& meant, double miss_tol) {
  Out points;
  std::vector<LevelOut> out = build_levels(nb::make_tuple(level), joint_jacobians, placements,
                                           com, com_jacobian, q, points);
  LevelOut& lv = out[0];
  const size_t m = lv.e.shape(0);
  if (meant.shape(0) != m) throw nb::value_error("meant must have one value a row");
  double* miss = lv.e.data();
  double largest = 0.0;
  bool nan = false;  // a NaN is no rounding (np.max keeps it)
  for (size_t i = 0; i < m; ++i) {
    miss[i] = meant.data()[i * meant.stride(0)] - miss[i];
    nan = nan || std::isnan(miss[i]);
    largest = std::max(largest, std::abs(miss[i]));
  }
  if (!nan && largest < miss_tol) return nb::none();
  return nb::make_tuple(lv.A, lv.e);
}

void bind_task_rows(nb::module_& m) {
  nb::class_<TaskSpec>(m, "TaskSpec",
                       "One of smoothik's own tasks resolved for a robot (see stack_rows).")
      .def(nb::new_(&make_spec), "kind"_a, "frame"_a, "support"_a, "local_point"_a,
           "target_rotation"_a, "target_position"_a, "gain"_a, "max_step"_a,
           "max_rotation_step"_a, "weights"_a, "select"_a, "columns"_a, "values"_a,
           "effector"_a,
           "kind 0 pose, 1 position, 2 orientation (frame, support, local_point, targets), 3 "
           "centre of mass (select: its axes, target_position), 4 joints (select: q indices, "
           "columns: velocity indices, values: targets); one weight a row.")
      .def_prop_ro("kind", [](const TaskSpec& s) { return s.kind; })
      .def_prop_ro("rows", [](const TaskSpec& s) { return s.rows; })
      .def_prop_ro("frame", [](const TaskSpec& s) { return s.frame; })
      .def_prop_ro("effector", [](const TaskSpec& s) { return s.effector; });
  m.def("refine_rows", &smoothik::refine_rows, "level"_a, "joint_jacobians"_a, "placements"_a,
        "com"_a, "com_jacobian"_a, "q"_a, "meant"_a, "miss_tol"_a,
        "(A, meant - e) of one level's tasks (as stack_rows) at q, or None when every |miss| "
        "< miss_tol (smoothik.refine.Refiner).");
  m.def("stack_rows", &stack_rows, "levels"_a, "joint_jacobians"_a, "placements"_a, "com"_a,
        "com_jacobian"_a, "q"_a,
        "The rows (A, b, w, e) of every level from TaskSpecs and precomputed tasks' rows, and "
        "the effectors' points (n, 3) [m] (smoothik.stack.build_stack).");
  m.def("frame_rows", &frame_rows, "joint_jacobians"_a, "support"_a, "rotation"_a,
        "translation"_a, "local_point"_a, "target_rotation"_a, "target_position"_a, "kind"_a,
        "(error, jacobian) of a frame task from data.J and the frame's placement: kind 0 pose "
        "(6 rows: position [m], rotation [rad]), 1 position of local_point (3), 2 orientation "
        "(3); world axes, as smoothik.tasks.frame.");
}
