"""The paper's chain case studies (section 4.1 and 4.2): a 15-joint chain and a sphere.

``chain-sphere``: the tip reaches a goal next to the base; a sphere sits where the folding
chain would pass.  ``chain-moving-sphere``: a sphere sweeps through the chain while the tip is
held at its start; the chain is pushed aside and comes back.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from smoothik.geometry import Sphere, moving
from smoothik.models import CHAIN_SEGMENT_LENGTH_M
from smoothik.observers import Observer
from smoothik.robot import load_robot
from smoothik.scenes.base import Scene, SceneRun, SceneSetup, register
from smoothik.tasks import Level, PositionTask, PostureTask

N_JOINTS = 15
#: Radius of the observer sphere at the middle of every segment [m].
OBSERVER_RADIUS_M = 0.04
#: Thickness D of the obstacles' smooth collision zone [m].
ZONE_M = 0.10
#: Zone thickness of the chain-sphere scene [m].  With the linear law, an observer whose
#: requested approach inside the zone is x keeps about D·exp(−x/D): the thicker the zone
#: relative to the approach, the larger the clearance progressive avoidance keeps.
CHAIN_SPHERE_ZONE_M = 0.20


def chain_observers(n: int = N_JOINTS, radius: float = OBSERVER_RADIUS_M) -> list[Observer]:
    """One sphere observer at the middle of each segment, and one at the tip."""
    half = CHAIN_SEGMENT_LENGTH_M / 2
    obs = [Observer(f"link_{k}", Sphere([half, 0.0, 0.0], radius), name=f"segment {k}")
           for k in range(1, n + 1)]
    obs.append(Observer("tip", Sphere([0.0, 0.0, 0.0], radius), name="tip"))
    return obs


#: Name of the tip's task: PositionTask's own default name, so the JSON and a user's Python
#: (``PositionTask("tip", ...)``) call it the same.
TIP_TASK = "tip position"


def _tip_metric(run: SceneRun) -> float:
    return run.final_errors[TIP_TASK]


#: Initial bend of every joint [rad]: a gentle arc, away from the straight chain's singularity
#: (a straight chain cannot shorten along its axis, so its first steps would be violent).
INITIAL_BEND_RAD = 0.08
#: Bound on every joint's motion per update [rad].
CHAIN_MAX_JOINT_STEP_RAD = 0.05


def chain_sphere_setup(goal: tuple[float, float, float] = (0.15, 0.30, 0.0),
                       centre: tuple[float, float, float] = (0.42, 0.636, 0.0),
                       radius: float = 0.15, zone: float = CHAIN_SPHERE_ZONE_M,
                       bend: float = INITIAL_BEND_RAD) -> SceneSetup:
    """The tip of the chain (a gentle arc from the base along +x) reaches ``goal``, next to the
    base; a sphere of ``radius`` at ``centre`` with a smooth zone ``zone`` is in the way of the
    folding chain.  Levels: tip position (1), posture (2)."""
    robot = load_robot("chain15")
    q0 = np.full(robot.nq, bend)
    obstacle = Sphere(centre, radius, zone=zone)
    levels = [
        Level([PositionTask("tip", goal, gain=0.5, max_step=0.02)], name="reach"),
        Level([PostureTask(np.zeros(robot.nq), gain=0.05, name="posture")], name="posture"),
    ]
    return SceneSetup(robot=robot, q0=q0, levels=lambda i, q: levels,
                      obstacles=lambda i: (obstacle,), observers=chain_observers(),
                      ik_options={"max_joint_step": CHAIN_MAX_JOINT_STEP_RAD},
                      goal_task=TIP_TASK, obstacle_names=("sphere",),
                      metrics={"tip_error_m": _tip_metric})


register(Scene("chain-sphere", "A 15-joint chain reaches with its tip a goal next to its base; "
               "a sphere sits in the way (paper §4.1).", "chain15", 300, chain_sphere_setup))


#: Updates of the moving-sphere scene: the sphere sweeps along the chain (``SWEEP``), leaves
#: (``LEAVE``), then the chain has the rest of the run to come back.  The sphere moves 3.3 mm
#: per update: twice as fast (200 updates) and the chain, bounded to 0.05 rad per joint and
#: update, can no longer get out of its way in time (measured: 1.7 mm deep in ``hard``).
MOVING_STEPS = 750
SWEEP_STEPS = 400
LEAVE_STEPS = 200


def sweep_path(start: np.ndarray, turn: np.ndarray,
               end: np.ndarray) -> Callable[[float], np.ndarray]:
    """Translation (from ``start``) of a sphere that goes ``start → turn`` in ``SWEEP_STEPS``
    updates, then ``turn → end`` in ``LEAVE_STEPS``, then stays; ``t`` counts updates."""
    def translation(t: float) -> np.ndarray:
        if t <= SWEEP_STEPS:
            return (turn - start) * (t / SWEEP_STEPS)
        u = min((t - SWEEP_STEPS) / LEAVE_STEPS, 1.0)
        return (turn - start) + (end - turn) * u
    return translation


#: Zig-zag of the moving-sphere chain's joints [rad]: the chain stays along +x (tip within
#: 1 cm of the straight one) but, unlike a straight chain, can move its points along its axis.
ZIGZAG_RAD = 0.03


def chain_moving_sphere_setup(radius: float = 0.12, zone: float = ZONE_M,
                              offset: float = 0.10, zigzag: float = ZIGZAG_RAD) -> SceneSetup:
    """A sphere moves along the (nearly straight) chain, ``offset`` metres to its side (so it
    overlaps the chain's observers), from beyond the tip toward the base, then leaves
    sideways; the tip is held at its start (level 1) with the posture below (level 2)."""
    robot = load_robot("chain15")
    q0 = zigzag * np.where(np.arange(robot.nq) % 2 == 0, 1.0, -1.0)
    q0[0] = 0.5 * zigzag  # keeps the zig-zag centred on the x axis
    kin = robot.compute_kinematics(q0)
    tip0 = kin.frame_placement(robot.frame_id("tip")).translation.copy()
    start = np.array([1.9, offset, 0.0])
    turn = np.array([0.6, offset, 0.0])
    end = np.array([0.6, 0.9, 0.0])
    path = moving(Sphere(start, radius, zone=zone), sweep_path(start, turn, end))
    levels = [
        Level([PositionTask("tip", tip0, gain=0.5, max_step=0.02)], name="hold tip"),
        Level([PostureTask(q0, gain=0.05, name="posture")], name="posture"),
    ]
    return SceneSetup(robot=robot, q0=q0, levels=lambda i, q: levels,
                      obstacles=lambda i: (path.at(i),), observers=chain_observers(),
                      ik_options={"max_joint_step": CHAIN_MAX_JOINT_STEP_RAD},
                      goal_task=TIP_TASK, obstacle_names=("moving sphere",),
                      metrics={"tip_error_m": _tip_metric,
                                                "max_tip_deviation_m": _max_tip_error})


def _max_tip_error(run: SceneRun) -> float:
    return max(e[TIP_TASK] for e in run.errors)


register(Scene("chain-moving-sphere", "A sphere sweeps through the chain while its tip is held "
               "at its start (paper §4.2).", "chain15", MOVING_STEPS, chain_moving_sphere_setup))
