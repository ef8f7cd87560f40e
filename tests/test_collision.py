"""Observers from the collision model (issue 15): fitted shapes contain every vertex,
primitives are kept as they are, bad input raises typed errors."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest

import smoothik as sik
from smoothik.collision import (
    fit_capsule,
    fit_sphere,
    link_geometries,
    observers_from_collision,
    shape_volume,
)
from smoothik.errors import (
    InvalidInput,
    LinkWithoutGeometry,
    NoCollisionGeometry,
    SmoothIKError,
    UnknownName,
)

ROBOTS = ("talos", "ur5", "panda", "g1")
TOL = 1e-9  # [m] containment tolerance (floating point only)

_cache: dict[str, sik.Robot] = {}


def _robot(name: str) -> sik.Robot:
    if name not in _cache:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                robot = sik.load_robot(name)
                robot.collision_model()
            except SmoothIKError as exc:
                pytest.skip(f"{name}: no collision model here ({exc})")
        _cache[name] = robot
    return _cache[name]


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    den = float(ab @ ab)
    t = np.zeros(len(points)) if den == 0.0 else np.clip((points - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _excess(shape: object, points: np.ndarray) -> np.ndarray:
    """How far [m] each point lies outside the shape (<= 0 inside)."""
    if isinstance(shape, sik.Sphere):
        return np.linalg.norm(points - shape.center, axis=1) - shape.radius
    if isinstance(shape, sik.Capsule):
        return _segment_distance(points, shape.a, shape.b) - shape.radius
    assert isinstance(shape, sik.Cylinder)
    rel = points - shape.center
    t = rel @ shape.axis
    rho = np.linalg.norm(rel - t[:, None] * shape.axis, axis=1)
    return np.maximum(np.abs(t) - 0.5 * shape.length, rho - shape.radius)


def _world_vertices(robot: sik.Robot, q: np.ndarray) -> dict[str, list[np.ndarray]]:
    """Every mesh's vertices in the world at q, placed by Pinocchio's own geometry placements
    (an independent path from the link-frame transform of smoothik.collision)."""
    geom = robot.collision_model()
    gdata = geom.createData()
    data = robot.model.createData()
    pin.updateGeometryPlacements(robot.model, data, geom, gdata, q)
    out: dict[str, list[np.ndarray]] = {}
    for k, go in enumerate(geom.geometryObjects):
        if not hasattr(go.geometry, "vertices"):
            continue
        M = gdata.oMg[k]
        v = np.asarray(go.geometry.vertices()) @ M.rotation.T + M.translation
        out.setdefault(robot.model.frames[go.parentFrame].name, []).append(v)
    return out


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("shape", ["capsule", "sphere"])
def test_fitted_shapes_contain_every_vertex(name: str, shape: str) -> None:
    robot = _robot(name)
    observers = observers_from_collision(robot, shape)
    geoms = link_geometries(robot)
    assert [o.name for o in observers] == list(geoms)
    assert all(o.frame == o.name for o in observers)
    q = robot.random_configuration(np.random.default_rng(3), margin=0.1)
    world = _world_vertices(robot, q)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    checked = 0
    for obs in observers:
        # Every bounding point (mesh vertices, box corners, covers of round shapes) inside a
        # fitted shape (a primitive kept as it is: see test_primitives_are_used_as_they_are).
        prim = geoms[obs.name].primitive
        if prim is None:
            assert np.max(_excess(obs.shape, geoms[obs.name].points)) <= TOL, obs.name
        elif isinstance(prim, sik.Cylinder):  # bounded, not kept: holds both rims
            assert np.max(_excess(obs.shape, _cylinder_rims(prim))) <= TOL, obs.name
        # And the mesh vertices placed in the world by Pinocchio, brought to the link frame.
        M = data.oMf[robot.frame_id(obs.frame)]
        for v in world.get(obs.name, []):
            local = (v - M.translation) @ M.rotation
            assert np.max(_excess(obs.shape, local)) <= 1e-7, obs.name
            checked += len(v)
    assert checked > 100  # the robots above all ship collision meshes


def test_margin_grows_the_radius_exactly() -> None:
    robot = _robot("ur5")
    plain = observers_from_collision(robot, "capsule")
    grown = observers_from_collision(robot, "capsule", margin=0.02)
    for p, g in zip(plain, grown, strict=True):
        assert g.shape.radius == pytest.approx(p.shape.radius + 0.02, abs=1e-12)


def test_mesh_scale_is_applied() -> None:
    """Talos' right leg meshes are the left ones with scale (1, -1, 1) in the URDF."""
    robot = _robot("talos")
    geoms = link_geometries(robot)
    left = geoms["leg_left_1_link"].mesh_vertices
    right = geoms["leg_right_1_link"].mesh_vertices
    mirrored = left * np.array([1.0, -1.0, 1.0])
    assert np.allclose(np.sort(mirrored, axis=0), np.sort(right, axis=0), atol=1e-9)


def _cylinder_rims(c: sik.Cylinder, n: int = 720) -> np.ndarray:
    """Points of a cylinder's two rim circles (a convex shape holding them holds it)."""
    e1 = np.cross(c.axis, [1.0, 0, 0] if abs(c.axis[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c.axis, e1)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = c.radius * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)
    h = 0.5 * c.length * c.axis
    return np.vstack([c.center + h + ring, c.center - h + ring])


def test_primitives_are_used_as_they_are_or_bounded_tightly() -> None:
    robot = _robot("g1")
    geom = robot.collision_model()
    geoms = link_geometries(robot)
    capsules = {o.name: o.shape for o in observers_from_collision(robot, "capsule")}
    spheres = {o.name: o.shape for o in observers_from_collision(robot, "sphere")}
    go = next(g for g in geom.geometryObjects
              if robot.model.frames[g.parentFrame].name == "left_shoulder_pitch_link")
    frame = robot.model.frames[go.parentFrame]
    local = frame.placement.inverse() * go.placement
    cyl = geoms["left_shoulder_pitch_link"].primitive
    assert isinstance(cyl, sik.Cylinder)  # read as it is, in the link frame
    assert cyl.radius == go.geometry.radius
    assert cyl.length == pytest.approx(2 * go.geometry.halfLength, abs=1e-15)
    assert np.allclose(cyl.center, local.translation)
    assert np.allclose(cyl.axis, local.rotation[:, 2])
    # "capsule": the smaller of the capsule along its axis and the fitted one; holds it.
    cap = capsules["left_shoulder_pitch_link"]
    assert isinstance(cap, sik.Capsule)
    assert np.max(_excess(cap, _cylinder_rims(cyl))) <= TOL
    along = shape_volume(sik.Capsule(cyl.center - 0.5 * cyl.length * cyl.axis,
                                     cyl.center + 0.5 * cyl.length * cyl.axis, cyl.radius))
    assert shape_volume(cap) <= along + 1e-15
    # "sphere": its minimal ball, about the centre through the rims.
    sph = spheres["left_shoulder_pitch_link"]
    assert isinstance(sph, sik.Sphere)
    assert np.allclose(sph.center, cyl.center)
    assert sph.radius == pytest.approx(math.hypot(cyl.radius, cyl.length / 2), abs=1e-12)
    # G1's ankle spheres (four on one link) are bounded together; Talos' single spheres and
    # capsules would be kept: see test_urdf_by_path_with_primitives.
    foot = geoms["left_ankle_roll_link"]
    assert foot.kinds == ("Sphere",) * 4 and foot.primitive is None


PRIMITIVES_URDF = """<robot name="prims">
  <link name="base"><collision><origin xyz="0 0 0.1"/><geometry><sphere radius="0.07"/>
  </geometry></collision></link>
  <link name="arm"><collision><origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
  <geometry><cylinder radius="0.04" length="0.3"/></geometry></collision></link>
  <link name="hand"><collision><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.1 0.4"/>
  </geometry></collision></link>
  <link name="bare"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="arm"/><child link="hand"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j3" type="fixed"><parent link="hand"/><child link="bare"/></joint>
</robot>
"""


def test_urdf_by_path_with_primitives(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "prims.urdf"
    path.write_text(PRIMITIVES_URDF)
    robot = sik.load_robot(str(path))
    obs = {o.name: o.shape for o in observers_from_collision(robot, "capsule")}
    assert set(obs) == {"base", "arm", "hand"}
    assert obs["base"] == sik.Sphere([0, 0, 0.1], 0.07)
    # A long cylinder: the capsule along its axis (radius 0.04, segment of 0.3 along x).
    arm = obs["arm"]
    assert isinstance(arm, sik.Capsule) and arm.radius == pytest.approx(0.04)
    assert sorted([arm.a[0], arm.b[0]]) == [pytest.approx(0.05), pytest.approx(0.35)]
    assert np.allclose([arm.a[1:], arm.b[1:]], 0.0, atol=1e-12)
    # A box: its tightest capsule along its long axis (every corner on the surface).
    hand = obs["hand"]
    assert isinstance(hand, sik.Capsule)
    assert hand.radius == pytest.approx(math.hypot(0.05, 0.05), abs=1e-6)
    ends = sorted([hand.a[2], hand.b[2]])
    assert ends == [pytest.approx(-0.15, abs=1e-6), pytest.approx(0.25, abs=1e-6)]
    assert np.allclose(hand.a[:2], 0, atol=1e-6) and np.allclose(hand.b[:2], 0, atol=1e-6)
    box = {o.name: o.shape for o in observers_from_collision(robot, "sphere")}["hand"]
    assert isinstance(box, sik.Sphere)  # its minimal ball: through all corners
    assert box.radius == pytest.approx(math.sqrt(0.05**2 * 2 + 0.2**2), abs=1e-6)
    assert np.allclose(box.center, [0, 0, 0.05], atol=1e-6)


def test_fits_are_tight_on_sampled_shapes() -> None:
    rng = np.random.default_rng(0)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ball = np.array([0.1, -0.2, 0.3]) + 0.25 * d
    s = fit_sphere(ball)
    assert s.radius == pytest.approx(0.25, rel=1e-3)
    assert np.allclose(s.center, [0.1, -0.2, 0.3], atol=1e-3)
    # Points of a capsule's surface (radius 0.05, segment of 0.3 along a tilted axis).
    u = np.array([1.0, 2.0, 2.0]) / 3.0
    a = np.array([0.0, 0.1, 0.0])
    t = rng.uniform(0, 0.3, 2000)
    perp = d - (d @ u)[:, None] * u
    perp /= np.linalg.norm(perp, axis=1, keepdims=True)
    side = a + t[:, None] * u + 0.05 * perp
    caps = np.vstack([a + 0.05 * d, a + 0.3 * u + 0.05 * d])
    c = fit_capsule(np.vstack([side, caps]))
    true = shape_volume(sik.Capsule(a, a + 0.3 * u, 0.05))
    assert true <= shape_volume(c) <= 1.02 * true


def test_no_collision_geometry_is_a_typed_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "bare.urdf"
    path.write_text('<robot name="bare"><link name="a"/><link name="b"/>'
                    '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
                    '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>'
                    "</joint></robot>")
    robot = sik.load_robot(str(path))
    with pytest.raises(NoCollisionGeometry, match="no <collision> element"):
        observers_from_collision(robot)
    model = sik.Robot(robot.model)  # a robot built from a model, no URDF
    with pytest.raises(NoCollisionGeometry, match="not loaded from a URDF"):
        observers_from_collision(model)


def test_bad_input_names_the_problem() -> None:
    robot = sik.load_robot("chain15")
    with pytest.raises(LinkWithoutGeometry, match="link_3") as info:
        observers_from_collision(robot, links=["lnk_3"])
    assert "link_3" in info.value.close
    with pytest.raises(UnknownName, match="capsule"):
        observers_from_collision(robot, "box")
    with pytest.raises(InvalidInput, match="margin"):
        observers_from_collision(robot, margin=-0.01)
    with pytest.raises(InvalidInput, match="links"):
        observers_from_collision(robot, links="link_3")
