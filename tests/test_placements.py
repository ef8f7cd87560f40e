"""The frames' placements the compiled kernels read at addresses (smoothik.robot.PlacementView).

A robot's data and look-ahead data each get a view of their ``oMf`` when Pinocchio's layout is
the one checked; the kernels then read the placements without a Python call a frame.  The view
must give exactly what ``oMf[i].homogeneous`` gives, the kernels must give the same bits from
the view as from ``data.oMf``, and only the registered view type is read as addresses.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import smoothik as sik
from smoothik import core
from smoothik.geometry import Capsule, HalfSpace, ObstacleBatch, Sphere
from smoothik.robot import PlacementView, homogeneous_of
from smoothik.scenes import get_scene
from smoothik.stack import level_items

needs_core = pytest.mark.skipif(not core.available(), reason="compiled core not built")


def _all_frames(robot: sik.Robot) -> np.ndarray:
    return np.arange(robot.model.nframes, dtype=np.int64)


@needs_core
@pytest.mark.parametrize("name", ["talos", "human22", "chain15"])
def test_views_read_what_pinocchio_gives(name: str) -> None:
    robot = sik.load_robot(name)
    assert type(robot.data_placements) is PlacementView
    assert type(robot.lookahead_placements) is PlacementView
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = robot.random_configuration(rng)
        kin = robot.compute_kinematics(q, core="compiled")
        expected = np.array([kin.data.oMf[i].homogeneous for i in range(robot.model.nframes)])
        assert kin.placements is robot.data_placements
        assert np.array_equal(homogeneous_of(kin.placements, _all_frames(robot)), expected)
        # The look-ahead data, at another configuration, leaves the update's data as it was.
        ahead = robot.placements_at(robot.random_configuration(rng), "compiled")
        assert ahead is robot.lookahead_placements
        assert np.array_equal(homogeneous_of(kin.data.oMf, _all_frames(robot)), expected)
        ahead_expected = np.array([robot.lookahead_data.oMf[i].homogeneous
                                   for i in range(robot.model.nframes)])
        assert np.array_equal(homogeneous_of(ahead, _all_frames(robot)), ahead_expected)
        assert not np.array_equal(ahead_expected, expected)
        # The Python reference reads Pinocchio's own placements.
        ahead = robot.placements_at(q, "python")
        assert type(ahead) is not PlacementView and len(ahead) == robot.model.nframes
        kin = robot.compute_kinematics(q, core="python")
        assert type(kin.placements) is not PlacementView
        assert len(kin.placements) == robot.model.nframes


@needs_core
def test_kernels_give_the_same_bits_from_the_view_and_from_the_data() -> None:
    setup = get_scene("talos-reach").build()
    robot = setup.robot
    ext = core.extension()
    levels = setup.levels(0, setup.q0)
    kernel = ObstacleBatch([Sphere([0.3, -0.2, 0.9], 0.1), HalfSpace([0.0, 0.0, 1.0], 0.6),
                            Capsule([0.4, 0.0, 0.8], [0.4, 0.3, 1.1], 0.05)],
                           core="compiled").native_kernel
    frames = np.array([robot.frame_id(f) for f in ("arm_right_7_link", "arm_left_7_link",
                                                   "torso_2_link", "arm_right_7_link")],
                      dtype=np.int64)
    centres = np.array([[0.0, 0.0, -0.1], [0.02, 0.0, 0.0], [0.0, 0.1, 0.2], [0.0, 0.0, 0.0]])
    radii = np.array([0.05, 0.04, 0.1, 0.0])
    rng = np.random.default_rng(8)
    for _ in range(5):
        kin = robot.compute_kinematics(robot.random_configuration(rng), core="compiled")
        data = kin.data
        items = [level_items(level, kin, k) for k, level in enumerate(levels)]
        args = (kin._com, kin._com_jacobian, kin.q)
        (from_view, points_view) = ext.stack_rows(items, data.J, kin.placements, *args)
        (from_data, points_data) = ext.stack_rows(items, data.J, data.oMf, *args)
        assert np.array_equal(points_view, points_data)
        for view_level, data_level in zip(from_view, from_data, strict=True):
            assert all(np.array_equal(a, b) for a, b in zip(view_level, data_level, strict=True))
        measured_view = kernel.observe_spheres(kin.placements, frames, centres, radii)
        measured_data = kernel.observe_spheres(data.oMf, frames, centres, radii)
        assert all(np.array_equal(a, b) for a, b in zip(measured_view, measured_data,
                                                        strict=True))


@needs_core
def test_only_the_registered_view_is_read_at_addresses() -> None:
    robot = sik.load_robot("chain15")
    view = robot.data_placements
    ext = core.extension()
    frames = np.array([1, 2], dtype=np.int64)
    # The same fields in a plain tuple are a sequence of placements to the kernels: its items
    # have no .homogeneous, so the read fails instead of following the addresses.
    with pytest.raises(AttributeError):
        ext.gather_placements(tuple(view), frames)
    with pytest.raises(IndexError):
        ext.gather_placements(view, np.array([view.n_frames], dtype=np.int64))
    with pytest.raises(TypeError):
        ext.register_placement_view(object())


@needs_core
def test_a_pickled_robot_gets_views_of_its_own_data() -> None:
    robot = sik.load_robot("chain15")
    copy = pickle.loads(pickle.dumps(robot))
    assert type(copy.data_placements) is PlacementView
    assert copy.data_placements.data is copy.data
    assert copy.data_placements.base != robot.data_placements.base
    # Making the copy's views computed kinematics on its data: a Kinematics pickled with the
    # robot is stale in the copy, not silently reading other placements.
    kin = robot.compute_kinematics(robot.q0, core="compiled")
    _, kin_copy = pickle.loads(pickle.dumps((robot, kin)))
    assert kin.valid and not kin_copy.valid
    kin = copy.compute_kinematics(copy.q0, core="compiled")
    expected = np.array([kin.data.oMf[i].homogeneous for i in range(copy.model.nframes)])
    assert np.array_equal(homogeneous_of(kin.placements, _all_frames(copy)), expected)


@needs_core
def test_kinematics_on_another_data_read_its_own_placements() -> None:
    """Kinematics computed on a data other than the robot's (no view of it) hand the kernels
    that data's oMf."""
    robot = sik.load_robot("chain15")
    data = robot.model.createData()
    kin = sik.Kinematics(robot, robot.q0, data, with_com=False, core="compiled")
    assert type(kin.placements) is not PlacementView
    assert len(kin.placements) == robot.model.nframes
