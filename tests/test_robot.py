"""Robot loading and the kinematics cache."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from smoothik import load_robot
from smoothik.errors import FrameNotFound, InvalidInput, RobotLoadError
from smoothik.limits import JointLimits
from smoothik.models import chain_urdf
from smoothik.robot import MODELS_DIR


def test_talos_has_half_sitting_and_floating_base(talos):
    assert talos.floating_base and talos.nq == 39 and talos.nv == 38
    assert talos.q0[2] == pytest.approx(1.01927)
    assert "left_sole_link" in talos.frame_names


@pytest.mark.parametrize("name", ["g1", "romeo", "icub", "simple_humanoid", "ur5"])
def test_example_robot_data_names_load(name):
    robot = load_robot(name)
    assert robot.nv > 0 and robot.q0.shape == (robot.nq,)
    kin = robot.compute_kinematics(robot.q0)
    assert np.all(np.isfinite(kin.com))


def test_urdf_path_and_floating_base_flag(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(chain_urdf(4))
    fixed = load_robot(path)
    assert not fixed.floating_base and fixed.nv == 4
    floating = load_robot(str(path), floating_base=True)
    assert floating.floating_base and floating.nv == 10


def test_chain15_file_is_the_generator_output(chain15):
    assert (MODELS_DIR / "chain15.urdf").read_text() == chain_urdf(15)
    assert chain15.nv == 15 and not chain15.floating_base


def test_generated_chain_names():
    assert load_robot("chain40").nv == 40


@pytest.mark.parametrize("bad, match", [
    ("no_such_robot", "cannot load robot"),
    ("/does/not/exist.urdf", "no such file"),
    ("talo", "did you mean 'talos'"),
])
def test_load_errors(bad, match):
    with pytest.raises(RobotLoadError, match=match):
        load_robot(bad)


def test_unparsable_urdf(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(RobotLoadError, match="does not parse"):
        load_robot(path)


def test_frame_id_lists_close_names(talos):
    with pytest.raises(FrameNotFound) as info:
        talos.frame_id("left_sole_lnk")
    assert "left_sole_link" in info.value.close
    assert "left_sole_link" in str(info.value)


@pytest.mark.parametrize("q", [np.zeros(3), np.full(39, np.nan)])
def test_bad_configuration(talos, q):
    with pytest.raises(InvalidInput, match="q"):
        talos.compute_kinematics(q)


def test_kinematics_match_pinocchio(talos, rng):
    q = talos.random_configuration(rng)
    kin = talos.compute_kinematics(q)
    data = talos.model.createData()
    pin.framesForwardKinematics(talos.model, data, q)
    fid = talos.frame_id("gripper_right_base_link")
    assert np.allclose(kin.frame_placement(fid).translation, data.oMf[fid].translation)
    assert np.allclose(kin.com, pin.centerOfMass(talos.model, data, q))
    J = pin.computeFrameJacobian(talos.model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    assert np.allclose(kin.frame_jacobian(fid), J)


def test_lookahead_leaves_main_data_untouched(talos, rng):
    kin = talos.compute_kinematics(talos.q0)
    fid = talos.frame_id("gripper_right_base_link")
    before = kin.frame_placement(fid).translation.copy()
    talos.frame_placements_at(talos.random_configuration(rng))
    assert np.allclose(kin.frame_placement(fid).translation, before)


def test_joint_limit_bounds_keep_integration_inside(talos, rng):
    limits = JointLimits.from_robot(talos, max_step=0.2)
    for _ in range(50):
        q = talos.random_configuration(rng)
        lower, upper = limits.bounds(q)
        assert np.all(lower <= upper)
        for dq in (lower, upper):
            assert limits.violation(talos.integrate(q, dq)) < 1e-12
