"""Trust: bad input gives a clear, typed error and changes nothing; solver trouble is reported;
infeasible asks end at the best the higher levels allow.

``BAD_INPUTS`` is the issue's table, one test per row: the call must raise the given subclass
of :class:`smoothik.errors.SmoothIKError`, its message must contain the fragments (the problem
and the offending value), and the shared ``Robot`` and ``IK`` must give the very same update
afterwards as before.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import smoothik as sik
from smoothik.cli import main
from smoothik.errors import (
    EmptyStack,
    FrameNotFound,
    InvalidInput,
    JointNotFound,
    RobotLoadError,
    ShapeMismatch,
    SmoothIKError,
    SolverError,
    UnknownName,
)
from smoothik.scenes.chain import chain_observers

TIP = [0.15, 0.30, 0.0]


@pytest.fixture(scope="module")
def context() -> dict[str, Any]:
    robot = sik.load_robot("chain15")
    ik = sik.IK(robot, mode="progressive", max_joint_step=0.05)
    levels = [sik.Level([sik.PositionTask("tip", TIP, gain=0.5, max_step=0.02)]),
              sik.Level([sik.PostureTask(np.zeros(robot.nq), gain=0.05)])]
    obstacles = [sik.Sphere([0.42, 0.636, 0.0], 0.15, zone=0.2)]
    return {"robot": robot, "ik": ik, "q": np.full(robot.nq, 0.08), "levels": levels,
            "obstacles": obstacles, "observers": chain_observers()}


def _reference(ctx: dict[str, Any]) -> tuple[np.ndarray, ...]:
    """What must not change: the robot's data and the update the IK computes."""
    robot, ik = ctx["robot"], ctx["ik"]
    result = ik.step(ctx["q"], ctx["levels"], ctx["obstacles"], ctx["observers"])
    return (robot.q0.copy(), robot.lower_limits.copy(), robot.upper_limits.copy(),
            np.array([robot.nq, robot.nv, len(robot.frame_names)]), ik.limits.max_step.copy(),
            result.q, result.dq)


@dataclasses.dataclass(frozen=True)
class _WrongColumns(sik.Task):
    """A user task whose Jacobian has 4 columns instead of nv."""

    def compute_error(self, kin: Any) -> np.ndarray:
        return np.zeros(3)

    def compute_jacobian(self, kin: Any) -> np.ndarray:
        return np.zeros((3, 4))


@dataclasses.dataclass(frozen=True)
class _NaNError(sik.Task):
    def compute_error(self, kin: Any) -> np.ndarray:
        return np.array([0.0, np.nan, 0.0])

    def compute_jacobian(self, kin: Any) -> np.ndarray:
        return np.zeros((3, kin.robot.nv))


def _step(ctx: dict[str, Any], **kw: Any) -> Any:
    args = {"q": ctx["q"], "levels": ctx["levels"], "obstacles": ctx["obstacles"],
            "observers": ctx["observers"], **kw}
    return ctx["ik"].step(args["q"], args["levels"], args["obstacles"], args["observers"])


def _level(task: sik.Task) -> list[sik.Level]:
    return [sik.Level([task])]


Case = tuple[str, Callable[[dict[str, Any]], Any], type[SmoothIKError], tuple[str, ...]]

BAD_INPUTS: list[Case] = [
    # -- names
    ("unknown frame in a task",
     lambda c: _step(c, levels=_level(sik.PositionTask("tipp", TIP))),
     FrameNotFound, ("'tipp'", "did you mean", "'tip'")),
    ("unknown frame in an observer",
     lambda c: _step(c, observers=[sik.Observer("lnk_3", sik.Sphere([0, 0, 0], 0.04))]),
     FrameNotFound, ("'lnk_3'", "'link_3'")),
    ("frame that is not a string",
     lambda c: _step(c, levels=_level(sik.PositionTask(3, TIP))), InvalidInput, ("frame", "3")),
    ("unknown joint", lambda c: _step(c, levels=_level(sik.JointTask(["joint_1x"], [0.0]))),
     JointNotFound, ("'joint_1x'", "did you mean", "'joint_1'")),
    # -- configurations
    ("q of the wrong size", lambda c: _step(c, q=np.zeros(3)),
     InvalidInput, ("invalid q", "nq=15", "0., 0., 0.")),
    ("q with NaN", lambda c: _step(c, q=np.full(15, np.nan)), InvalidInput, ("q", "nan", "finite")),
    ("q with inf", lambda c: _step(c, q=np.r_[np.zeros(14), np.inf]),
     InvalidInput, ("q", "inf", "finite")),
    ("q that is not numeric", lambda c: _step(c, q="zeros"), InvalidInput, ("q", "'zeros'")),
    ("posture reference of the wrong size",
     lambda c: _step(c, levels=_level(sik.PostureTask(np.zeros(3)))),
     InvalidInput, ("q_ref", "nq=15")),
    # -- targets
    ("position target NaN", lambda c: sik.PositionTask("tip", [np.nan, 0, 0]),
     InvalidInput, ("target", "nan", "finite")),
    ("CoM target inf", lambda c: sik.CoMTask([0, np.inf, 0]), InvalidInput, ("target", "inf")),
    ("pose target translation NaN",
     lambda c: sik.FrameTask("tip", pin.SE3(np.eye(3), np.array([0.0, np.nan, 0.0]))),
     InvalidInput, ("target.translation", "nan")),
    ("rotation not orthonormal", lambda c: sik.OrientationTask("tip", 2 * np.eye(3)),
     InvalidInput, ("target_rotation", "2.", "orthonormal")),
    ("rotation with determinant -1", lambda c: sik.OrientationTask("tip", -np.eye(3)),
     InvalidInput, ("target_rotation", "-1.", "determinant +1")),
    ("pose rotation not orthonormal",
     lambda c: sik.FrameTask("tip", pin.SE3(np.diag([1.0, 1.0, 3.0]), np.zeros(3))),
     InvalidInput, ("target.rotation", "3.", "orthonormal")),
    # -- obstacles
    ("zone = 0", lambda c: sik.Sphere([0, 0, 0], 0.1, zone=0.0), InvalidInput,
     ("Sphere.zone", "0.0", "> 0")),
    ("zone < 0", lambda c: sik.HalfSpace([0, 0, 1], 0.0, zone=-0.05), InvalidInput,
     ("HalfSpace.zone", "-0.05", "> 0")),
    ("negative sphere radius", lambda c: sik.Sphere([0, 0, 0], -0.1), InvalidInput,
     ("Sphere.radius", "-0.1", ">= 0")),
    ("negative capsule radius", lambda c: sik.Capsule([0, 0, 0], [1, 0, 0], -0.2),
     InvalidInput, ("Capsule.radius", "-0.2")),
    ("negative observer radius",
     lambda c: sik.Observer("tip", sik.Sphere([0, 0, 0], -0.01)), InvalidInput,
     ("Sphere.radius", "-0.01")),
    ("zero-length normal", lambda c: sik.HalfSpace([0, 0, 0], 0.5), InvalidInput,
     ("HalfSpace.normal", "[0, 0, 0]", "non-zero")),
    ("zero-length axis", lambda c: sik.Cylinder([0, 0, 0], [0.0, 0.0, 0.0], 0.1, 0.3),
     InvalidInput, ("Cylinder.axis", "non-zero")),
    ("obstacle that is not one", lambda c: _step(c, obstacles=["wall"]),
     InvalidInput, ("obstacles", "'wall'")),
    # -- stacks
    ("empty stack", lambda c: _step(c, levels=[]), EmptyStack, ("levels", "at least one level")),
    ("all-empty stack", lambda c: _step(c, levels=[sik.Level([]), sik.Level([])]),
     EmptyStack, ("levels", "at least one row")),
    ("level whose tasks have mismatched shapes",
     lambda c: _step(c, levels=[sik.Level([sik.PositionTask("tip", TIP), _WrongColumns()])]),
     ShapeMismatch, ("_WrongColumns", "(3, 4)", "nv=15")),
    ("task with a NaN error", lambda c: _step(c, levels=_level(_NaNError())),
     InvalidInput, ("_NaNError", "nan")),
    ("hierarchy blocks with mismatched shapes",
     lambda c: sik.solve_hierarchy([(np.eye(3), np.ones(2))]),
     ShapeMismatch, ("levels[0].b", "(2,)", "(3,)")),
    ("hierarchy levels with different columns",
     lambda c: sik.solve_hierarchy([(np.eye(3), np.ones(3)), (np.eye(2), np.ones(2))]),
     ShapeMismatch, ("levels[1].A", "3 columns")),
    ("lower > upper",
     lambda c: sik.solve_hierarchy([(np.eye(2), np.ones(2))], [0.0, 2.0], [1.0, 1.0]),
     InvalidInput, ("lower[1]: 2.0", "<= upper[1] = 1.0")),
    # -- robots
    ("URDF that does not exist", lambda c: sik.load_robot("/no/such/robot.urdf"),
     RobotLoadError, ("/no/such/robot.urdf", "no such file")),
    ("URDF that does not parse", lambda c: sik.load_robot(c["broken_urdf"]),
     RobotLoadError, ("broken.urdf", "does not parse")),
    ("URDF whose joint has lower > upper", lambda c: sik.load_robot(c["crossed_urdf"]),
     RobotLoadError, ("'shoulder'", "lower limit 1.0 > upper limit -1.0")),
    ("robot name unknown", lambda c: sik.load_robot("talo"), RobotLoadError,
     ("'talo'", "did you mean 'talos'")),
    ("robot name not a string", lambda c: sik.load_robot(42), RobotLoadError,  # type: ignore
     ("42", "name or a URDF path")),
    ("unknown IK mode", lambda c: sik.IK(c["robot"], mode="soft"), UnknownName,
     ("mode", "'soft'", "'progressive'")),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("urdf")
    broken = folder / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    crossed = folder / "crossed.urdf"
    crossed.write_text(
        "<robot name='crossed'><link name='base'/><link name='arm'/>"
        "<joint name='shoulder' type='revolute'><parent link='base'/><child link='arm'/>"
        "<axis xyz='0 0 1'/><limit lower='1.0' upper='-1.0' effort='1' velocity='1'/>"
        "</joint></robot>")
    return {"broken_urdf": str(broken), "crossed_urdf": str(crossed)}


@pytest.mark.parametrize(("call", "error", "fragments"),
                         [pytest.param(call, err, frag, id=name)
                          for name, call, err, frag in BAD_INPUTS])
def test_bad_input_is_a_typed_error_and_changes_nothing(
        context: dict[str, Any], files: dict[str, str], call: Callable[[dict[str, Any]], Any],
        error: type[SmoothIKError], fragments: tuple[str, ...]) -> None:
    before = _reference(context)
    with pytest.raises(SmoothIKError) as info:
        call({**context, **files})
    assert isinstance(info.value, error), (type(info.value), error)
    message = str(info.value)
    assert "\n" not in message.strip() or "array(" in message  # numpy reprs may wrap
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    after = _reference(context)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


# -- the command line ------------------------------------------------------------------------

CLI_ERRORS = [
    ("unknown scene", ["run", "no-such-scene"], ("scene", "'no-such-scene'", "'chain-sphere'")),
    ("unknown mode", ["run", "chain-sphere", "--mode", "soft"], ("mode", "'soft'", "'hard'")),
    ("unknown observer motion", ["run", "chain-sphere", "--observer-motion", "guess"],
     ("observer_motion", "'guess'")),
    ("steps < 1", ["run", "chain-sphere", "--steps", "0"], ("steps", "0")),
    ("check with no scene", ["check", "--scenes", "0"], ("scenes", "0", ">= 1")),
    ("check with a negative seed", ["check", "--scenes", "1", "--seed", "-3"], ("seed", "-3")),
]


@pytest.mark.parametrize(("argv", "fragments"),
                         [pytest.param(argv, frag, id=name) for name, argv, frag in CLI_ERRORS])
def test_cli_bad_input_exits_2_with_one_line(capsys: pytest.CaptureFixture[str],
                                             argv: list[str], fragments: tuple[str, ...]) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("smoothik: error: "), captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def test_cli_unknown_scene_from_a_shell_has_no_traceback() -> None:
    proc = subprocess.run([sys.executable, "-m", "smoothik.cli", "run", "nowhere"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "Traceback" not in proc.stderr


# -- solver trouble is reported ----------------------------------------------------------------


def _failing_ik(robot: sik.Robot, on_failure: str = "raise") -> sik.IK:
    ik = sik.IK(robot, max_joint_step=0.001, safeguards=sik.Safeguards(on_failure=on_failure))
    ik.solver.max_iter = 1  # proxsuite cannot converge in one iteration with bounds active
    ik.solver.fallback = False
    return ik


def test_solver_error_names_level_status_and_residual(chain15: sik.Robot) -> None:
    """(test_two_pass checks the raise/keep switch; here: what the error and the flag say)."""
    levels = [sik.Level([sik.PositionTask("tip", [0.5, 0.5, 0.0])])]
    q0 = np.full(chain15.nq, 0.3)
    with pytest.raises(SolverError) as info:
        _failing_ik(chain15).step(q0, levels)
    err = info.value
    assert err.level == 0 and err.status and isinstance(err.residual, float)
    assert f"level {err.level}" in str(err) and err.status in str(err)
    assert "residual" in str(err)
    kept = _failing_ik(chain15, on_failure="keep").step(q0, levels)
    assert not kept.ok and kept.failure is not None and kept.failure.level == 0
    np.testing.assert_array_equal(kept.q, q0)  # the last safe configuration
    assert not kept.dq.any() and kept.solution is None


# -- infeasible asks are not errors ----------------------------------------------------------


def test_target_beyond_reach_ends_stretched_toward_it(chain15: sik.Robot) -> None:
    """The chain (1.5 m) is asked to put its tip 2.5 m away: no error; it ends stretched
    toward the target, 1.0 m short, and the result says so."""
    ik = sik.IK(chain15, max_joint_step=0.1)
    levels = [sik.Level([sik.PositionTask("tip", [0.0, 2.5, 0.0], name="tip", max_step=0.05)])]
    result = ik.solve(np.full(chain15.nq, 0.05), levels, max_iterations=300)
    assert result.last is not None and result.last.ok
    # Never nearer than the reach allows; close to fully stretched (the last centimetre is
    # slow: a straight chain is singular along its axis; there the tip's error swings between
    # 1.000 and 1.065 m from update to update, in either core, so no update is luckier).
    assert 1.0 - 1e-9 <= result.errors["tip"] < 1.07
    assert not result.converged or result.errors["tip"] > 0.5


def test_conflicting_levels_keep_the_higher_one(chain15: sik.Robot) -> None:
    """Two levels ask the tip to be in two places: the first is met, the second is not and
    its error is the distance between the two targets."""
    a, b = np.array([0.6, 0.9, 0.0]), np.array([0.9, 0.3, 0.0])
    ik = sik.IK(chain15, max_joint_step=0.1)
    levels = [sik.Level([sik.PositionTask("tip", a, name="first", max_step=0.05)]),
              sik.Level([sik.PositionTask("tip", b, name="second", max_step=0.05)])]
    result = ik.solve(np.full(chain15.nq, 0.1), levels, max_iterations=300)
    assert result.errors["first"] < 1e-4
    assert result.errors["second"] == pytest.approx(float(np.linalg.norm(a - b)), abs=1e-3)


@pytest.mark.parametrize("mode", ["hard", "progressive"])
def test_goal_inside_an_obstacle_ends_outside_it(chain15: sik.Robot, mode: str) -> None:
    """The tip's goal is the centre of a ball: no error, no observer inside the ball, and the
    tip stops at least a radius short of the goal."""
    ball = sik.Sphere([0.6, 0.9, 0.0], 0.15, zone=0.1)
    observers = chain_observers()
    ik = sik.IK(chain15, mode=mode, max_joint_step=0.05)
    levels = [sik.Level([sik.PositionTask("tip", ball.center, name="tip", gain=0.5,
                                          max_step=0.02)]),
              sik.Level([sik.PostureTask(np.zeros(chain15.nq), gain=0.05)])]
    result = ik.solve(np.full(chain15.nq, 0.08), levels, [ball], observers, max_iterations=150)
    from smoothik.geometry import ObstacleBatch
    from smoothik.observers import ObserverSet, observe_at

    oset = ObserverSet.from_observers(chain15, observers)
    worst = min(observe_at(oset, chain15, q, ObstacleBatch([ball])).min_clearance()
                for q in result.trajectory)
    assert worst > -1e-3
    assert result.errors["tip"] > ball.radius - 1e-3


# -- found by the sweep ------------------------------------------------------------------------
# `smoothik check --scenes 1000 --seed 0` (scene 89: human22, mode hard, update 43-45): the
# posture level's QP (level 3 of 4, 7 free directions, 33 inequality rows) is not solved by
# proxsuite nor by the exact fallbacks, although it is feasible (every level starts from a
# feasible point); the update raised SolverError.  Explicit reproduction: one step of a fresh IK
# from Q_FAIL.  Levels: feet fixed where they are at Q0_89 (1), CoM over them in xy (2), left hand
# to HAND_TARGET (3), posture (4); IK(mode="hard", max_joint_step=0.0952, avoidance=Avoidance(
# observer_motion="exact", promoted_rows="normal")); observers:
# smoothik.scenes.humanoids.human22_observers().

Q0_89 = [
    0.0, 0.0, 0.9233249317889485, 0.0, 0.0, 0.0, 1.0, 0.5081934794276858, 0.050638794696989974,
    0.7469020955822843, 0.10175129678208913, -0.012524209587731306, 0.27428885612314224,
    0.5411100150295943, 0.27036374194234064, 0.22068682198173956, 0.770705069940381,
    0.3380537617177542, 0.17420365082922712, 0.02998138295394534, -0.061403178692753746,
    0.32492591802893367, -0.11278837619788135,
]
Q_FAIL = [
    0.039422231982690605, -0.0030983885808006815, 0.8744955397162661, 0.0028735518709890858,
    -0.27567348949861575, 0.0033580392433148385, 0.9612411734105762, 0.039943967993047044,
    0.05799660471860436, 1.0257570648017535, 0.2901369999549318, 0.004269867848238379,
    -0.5644333035121786, -0.16561419883403522, -0.02763970752018821, 0.13198740567511705,
    -0.06801708972370454, 0.640399868673526, -0.034906998000003304, -0.4079949998539678,
    -0.0657941745492678, 0.6933666350358723, 0.13479913218148118,
]
HAND_TARGET = [-0.07233728412985865, 0.7305035946734207, 0.9499429953956989]
OBSTACLES_FAIL = [
    sik.Cylinder(
        [0.05068210512280022, 0.6021021777835907, 0.7207980940543882],
        [-0.325596914869439, -0.7335705512207342, -0.5965407743056726],
        0.05182292851415454,
        0.07717112605958378,
        zone=0.18880639739212465),
    sik.Sphere(
        [-0.1326098128914311, -0.3154730897025674, -0.0449430835567875],
        0.040688343332162744,
        zone=0.14691605063257934),
    sik.Sphere(
        [-0.5837816714162498, -0.0808302320774449, 1.5506024854314446],
        0.18449382527133124,
        zone=0.13751690059963523),
    sik.Sphere(
        [0.057194996042391366, 0.9771563955681011, 1.03689598743437],
        0.22812656874192855,
        zone=0.0452979198393368),
    sik.Sphere(
        [0.2696077814015502, -0.5238987642565759, 0.783762896271046],
        0.05485385027127404,
        zone=0.19113989308747548),
    sik.Capsule(
        [0.47719568436328397, 0.34653209165249466, 0.5934053127478731],
        [0.47581258679259475, 0.36136972049631966, 0.5559253078752906],
        0.1128709689936755,
        zone=0.18824786386332903),
    sik.Cylinder(
        [0.22799162772506545, 0.5266728344852974, 0.6435457620130889],
        [-0.9475945166895275, -0.2535337300881635, -0.1943843606042499],
        0.21068131565067327,
        0.12367128059847558,
        zone=0.02464069871003601),
    sik.HalfSpace(
        [0.04393798918466769, 0.8930641007959381, -0.44777892422036863],
        -0.9863139288287552,
        zone=0.06642014392183461),
]


@pytest.mark.parametrize("core", ["python", "compiled"])
@pytest.mark.parametrize("qp_solver", [("proxsuite", "daqp"), ("daqp", "proxsuite")])
def test_sweep_scene_89_hard_update_is_solved(qp_solver: tuple[str, str], core: str) -> None:
    """Regression: the sweep found it with ``qp_solver=("daqp", "proxsuite")``; solved by the
    solver as it is now, in both orders."""
    from smoothik.scenes.humanoids import human22_observers

    robot = sik.load_robot("human22")
    kin = robot.compute_kinematics(np.array(Q0_89))
    feet = [sik.FrameTask(f, kin.frame_placement(robot.frame_id(f)).copy(), name=f)
            for f in ("left_sole", "right_sole")]
    centre = 0.5 * (feet[0].target.translation + feet[1].target.translation)
    levels = [sik.Level(feet), sik.Level([sik.CoMTask(centre, axes="xy")]),
              sik.Level([sik.PositionTask("left_hand", HAND_TARGET, gain=0.4193963716578233,
                                          max_step=0.02)]),
              sik.Level([sik.PostureTask(robot.q0, gain=0.05)])]
    ik = sik.IK(robot, mode="hard", max_joint_step=0.09517414777432223,
                avoidance=sik.Avoidance(observer_motion="exact", promoted_rows="normal"),
                solver=sik.SolverOptions(qp_solver=qp_solver, core=core))
    result = ik.step(np.array(Q_FAIL), levels, OBSTACLES_FAIL, human22_observers())
    assert result.ok


# `smoothik check --scenes 1000 --seed 0` (scene 236: Talos, mode none, update 36): coal 3.0.3
# returned a signed distance of -DBL_MAX (witness points ~1e307) for a capsule observer deep in
# a cylinder: its EPA fails at our 1e-9 tolerance.  In hard/progressive mode a step from such a
# configuration then raised InvalidInput ("invalid delta ... 1e305") from the correction.
# DistanceQuery now retries with looser EPA tolerances.  Reproduced on chain15: the capsule
# observer on link_1 (identity placement at q = 0) and this cylinder.
DEEP_CYLINDER = sik.Cylinder(
    [0.08430421796078014, 0.08035415884923892, 0.2264254170587402],
    [-0.9611058813250641, -0.14851338311656748, 0.23285029507742389],
    0.06807012434274815, 0.1964373964232784)
TORSO_CAPSULE = sik.Capsule([0.0, 0.0, 0.05], [0.0, 0.0, 0.3], 0.15)


def _support(shape: Any, u: np.ndarray) -> np.ndarray:
    """Support function ``max_{x ∈ shape} u·x`` of a capsule or cylinder, rows of ``u`` unit."""
    if isinstance(shape, sik.Capsule):
        return np.maximum(u @ shape.a, u @ shape.b) + shape.radius
    along = u @ shape.axis
    return (u @ shape.center + shape.radius * np.sqrt(np.maximum(1.0 - along * along, 0.0))
            + 0.5 * shape.length * np.abs(along))


def _penetration_reference(a: Any, b: Any, rng: np.random.Generator) -> float:
    """Signed distance −min_u (h_a(u) + h_b(−u)) of two overlapping convex shapes, by sampling
    unit directions and refining around the best (independent of coal; accurate to ~1e-4 m)."""
    u = rng.normal(size=(20000, 3))
    best = u[0]
    for scale in (0.0, 1e-1, 1e-2, 1e-3, 1e-4):
        if scale:
            u = np.vstack((best, best + scale * rng.normal(size=(4000, 3))))
        u /= np.linalg.norm(u, axis=1)[:, None]
        value = _support(a, u) + _support(b, -u)
        best = u[value.argmin()]
    return -float(value.min())


def _assert_consistent(prox: Any) -> None:
    assert np.isfinite(prox.point_obstacle).all() and np.isfinite(prox.point_other).all()
    assert np.linalg.norm(prox.normal) == pytest.approx(1.0, abs=1e-9)
    # coal's convention in both regimes: p_other = p_obstacle + d n.
    np.testing.assert_allclose(prox.point_other, prox.point_obstacle + prox.distance * prox.normal,
                               atol=1e-6)


def test_deep_capsule_in_cylinder_distance_is_finite() -> None:
    from smoothik.geometry import shape_distance

    prox = shape_distance(DEEP_CYLINDER, TORSO_CAPSULE, np.eye(3), np.zeros(3))
    reference = _penetration_reference(DEEP_CYLINDER, TORSO_CAPSULE, np.random.default_rng(0))
    assert prox.distance == pytest.approx(reference, abs=2e-4)
    _assert_consistent(prox)


def test_random_overlapping_capsule_cylinder_pairs_give_true_depths() -> None:
    """Random overlapping pairs, either order (at EPA tolerance 1e-9 coal was up to 0.23 m too
    deep on such pairs, or returned -DBL_MAX): every depth matches the support-function
    reference, and the witness points are consistent."""
    from smoothik.geometry import DistanceQuery

    rng = np.random.default_rng(1)
    query = DistanceQuery()
    checked = 0
    while checked < 150:
        cylinder = sik.Cylinder(rng.uniform(-0.1, 0.1, 3), rng.normal(size=3),
                                rng.uniform(0.02, 0.2), rng.uniform(0.05, 0.5))
        capsule = sik.Capsule(rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.3, 0.3, 3),
                              rng.uniform(0.01, 0.2))
        obstacle, shape = (cylinder, capsule) if checked % 2 else (capsule, cylinder)
        prox = query.shape_distance(obstacle, shape, np.eye(3), np.zeros(3))
        if prox.distance >= 0.0:
            continue
        checked += 1
        assert prox.distance == pytest.approx(_penetration_reference(obstacle, shape, rng),
                                              abs=2e-4)
        _assert_consistent(prox)


@pytest.mark.parametrize("epa_tolerance", [1e-6, 1e-3])
def test_a_distance_coal_cannot_give_raises_geometry_error(monkeypatch: pytest.MonkeyPatch,
                                                           epa_tolerance: float) -> None:
    """With the default tolerance the query is retried at 1e-4 first; with a tolerance already
    looser than every retry it is not retried (found in review: that raised
    UnboundLocalError)."""
    from smoothik import geometry

    def broken(*args: Any) -> float:
        return -float(np.finfo(np.float64).max)

    query = geometry.DistanceQuery(epa_tolerance=epa_tolerance)
    monkeypatch.setattr(geometry.coal, "distance", broken)
    with pytest.raises(sik.errors.GeometryError, match="EPA tolerances tried") as info:
        query.shape_distance(DEEP_CYLINDER, TORSO_CAPSULE, np.eye(3), np.zeros(3))
    tried = str(info.value).split("tried: ")[1]
    assert tried == ("1e-06, 0.0001)" if epa_tolerance == 1e-6 else "0.001)")


@pytest.mark.parametrize("mode", ["hard", "progressive"])
def test_step_with_a_capsule_observer_deep_in_a_cylinder(chain15: sik.Robot, mode: str) -> None:
    observers = [sik.Observer("link_1", TORSO_CAPSULE)]
    levels = [sik.Level([sik.PositionTask("tip", [0.5, 0.5, 0.0])])]
    result = sik.IK(chain15, mode=mode, max_joint_step=0.05).step(
        np.zeros(chain15.nq), levels, [DEEP_CYLINDER], observers)
    assert result.ok and np.isfinite(result.q).all()


def _three_joint_urdf(path: Any, limits: list[str]) -> str:
    links = "".join(f"<link name='l{i}'/>" for i in range(4))
    joints = "".join(
        f"<joint name='j{i}' type='revolute'><parent link='l{i}'/><child link='l{i + 1}'/>"
        f"<origin xyz='0.3 0 0'/><axis xyz='0 0 1'/><limit {limit} effort='1' velocity='1'/>"
        f"</joint>" for i, limit in enumerate(limits))
    path.write_text(f"<robot name='three'>{links}{joints}</robot>")
    return str(path)


def test_a_joint_with_equal_limits_is_locked(tmp_path: Any) -> None:
    """A URDF joint with lower == upper (not 0) is held at that value."""
    robot = sik.load_robot(_three_joint_urdf(tmp_path / "locked.urdf", [
        "lower='-2' upper='2'", "lower='0.4' upper='0.4'", "lower='-2' upper='2'"]))
    q = np.array([0.0, 0.4, 0.0])
    levels = [sik.Level([sik.PositionTask("l3", [0.0, 0.6, 0.0])])]
    ik = sik.IK(robot, mode="none", max_joint_step=0.2)
    for _ in range(30):
        q = ik.step(q, levels).q
        assert q[1] == pytest.approx(0.4, abs=1e-9)
    assert abs(q[0]) > 0.1  # the free joints did move toward the target


def test_a_limit_tag_without_lower_and_upper_means_no_limits(tmp_path: Any) -> None:
    """urdfdom reads a <limit> without lower/upper as 0 and 0 (found in review on
    example-robot-data's quadruped knees and centauro's wheels): such a joint moves freely."""
    robot = sik.load_robot(_three_joint_urdf(tmp_path / "free.urdf", [
        "lower='-2' upper='2'", "", "lower='-2' upper='2'"]))
    assert robot.lower_limits[1] == robot.upper_limits[1] == 0.0
    lower, upper = sik.IK(robot, max_joint_step=0.2).limits.bounds(np.zeros(3))
    np.testing.assert_array_equal(lower, [-0.2, -0.2, -0.2])
    np.testing.assert_array_equal(upper, [0.2, 0.2, 0.2])
