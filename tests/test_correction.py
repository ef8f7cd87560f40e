"""Progressive directional viscosity and the corrected displacement (docs/design.md §3).

The paper's Figure 2 situations, every branch of the correction (free, zone, partial entry,
hard, overlapping zones, safety projections, hard-only mode), the viscosity laws, and
properties checked with hypothesis (tangential part kept, never approaching more than asked,
idempotence).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from smoothik import viscosity
from smoothik.core import available as core_available
from smoothik.correction import MAX_SAFETY_PUSHES, Correction, correct, correct_displacement
from smoothik.errors import InvalidInput, UnknownName
from smoothik.geometry import (
    Capsule,
    Cylinder,
    HalfSpace,
    Sphere,
    moving,
    point_distances,
)

EXACT = 1e-15

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def end_state(obstacle, point, delta):
    """(d0, d', n') of a point against one obstacle, by the closed form."""
    prox = point_distances(obstacle, np.stack((point, point + delta)))
    return prox.distance[0], prox.distance[1], prox.normal[1]


def split(delta, n):
    dn = float(n @ delta)
    return dn, delta - dn * n


# --------------------------------------------------------------------------------------------
# Figure 2: four points around a sphere
# --------------------------------------------------------------------------------------------

BALL = Sphere([0.0, 0.0, 0.0], 0.5, zone=0.2)


def test_figure2_e1_outside_the_zone_is_unchanged() -> None:
    p, delta = np.array([0.0, 0.9, 0.0]), np.array([0.1, -0.05, 0.0])  # stays beyond 0.7
    assert end_state(BALL, p, delta)[1] > BALL.zone
    np.testing.assert_array_equal(correct_displacement(p, delta, BALL), delta)


@pytest.mark.parametrize(
    ("point", "delta"),
    [
        ([0.62, 0.0, 0.0], [-0.03, 0.04, 0.0]),  # e2: oblique approach inside the zone
        ([0.0, 0.0, 0.66], [0.0, 0.0, -0.06]),  # e3: straight approach inside the zone
    ],
)
def test_figure2_e2_e3_only_the_normal_part_is_damped(point, delta) -> None:
    p, delta = np.array(point), np.array(delta)
    d0, d1, n = end_state(BALL, p, delta)
    assert d0 < BALL.zone and 0.0 <= d1 < BALL.zone
    eta = viscosity.linear(d1, BALL.zone)
    dn, dt = split(delta, n)
    assert dn < 0.0
    got = correct_displacement(p, delta, BALL)
    got_n, got_t = split(got, n)
    np.testing.assert_allclose(got_t, dt, atol=EXACT)  # tangential part unchanged
    assert got_n == pytest.approx((1.0 - eta) * dn, abs=EXACT)  # normal part × (1 − η)
    np.testing.assert_allclose(got, dt + (1.0 - eta) * dn * n, atol=EXACT)


def test_figure2_e4_moving_away_inside_the_zone_is_unchanged() -> None:
    p, delta = np.array([-0.55, 0.0, 0.0]), np.array([-0.03, 0.02, 0.0])
    d0, d1, n = end_state(BALL, p, delta)
    assert d0 < BALL.zone and d1 < BALL.zone and n @ delta > 0.0
    np.testing.assert_array_equal(correct_displacement(p, delta, BALL), delta)


def test_figure2_all_four_points_in_one_call_each() -> None:
    """The paper's statement: only e2 and e3 are altered."""
    cases = {
        "e1": ([0.0, 0.9, 0.0], [0.1, -0.05, 0.0]),
        "e2": ([0.62, 0.0, 0.0], [-0.03, 0.04, 0.0]),
        "e3": ([0.0, 0.0, 0.66], [0.0, 0.0, -0.06]),
        "e4": ([-0.55, 0.0, 0.0], [-0.03, 0.02, 0.0]),
    }
    altered = {
        name
        for name, (p, d) in cases.items()
        if not np.array_equal(correct_displacement(p, d, [BALL]), np.array(d, dtype=float))
    }
    assert altered == {"e2", "e3"}


# --------------------------------------------------------------------------------------------
# branches
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("obstacle", "point", "delta"),
    [
        (Sphere([0.0, 0.0, 0.0], 0.5), [0.7, 0.1, 0.0], [-0.4, 0.05, 0.1]),
        (Sphere([1.0, 2.0, 3.0], 0.3), [1.0, 2.0, 3.5], [0.02, 0.0, -0.35]),
        (HalfSpace([0.0, 0.0, 1.0], 0.0), [0.1, 0.2, 0.3], [0.2, -0.1, -0.5]),
        (HalfSpace([1.0, 1.0, 0.0], 0.2), [1.0, 0.0, 0.0], [-1.2, 0.3, 0.7]),
    ],
)
def test_hard_collision_lands_on_the_surface(obstacle, point, delta) -> None:
    p, delta = np.array(point), np.array(delta)
    d0, d1, n = end_state(obstacle, p, delta)
    assert d1 < 0.0
    result = correct(delta, [d0], [d1], [n], [obstacle.zone])
    assert result.state == "hard" and result.eta[0] == 1.0 and result.closest == 0
    np.testing.assert_allclose(result.delta, delta - d1 * n, atol=EXACT)
    landed = point_distances(obstacle, p + result.delta).distance[0]
    assert abs(landed) < 1e-12


def test_hard_collision_of_a_sphere_with_radius() -> None:
    ball = Sphere([0.0, 0.0, 0.0], 0.5)
    p, delta = np.array([1.0, 0.0, 0.0]), np.array([-0.6, 0.0, 0.0])
    got = correct_displacement(p, delta, ball, radius=0.1)
    assert np.linalg.norm(p + got) == pytest.approx(0.6, abs=1e-12)  # surface + radius


def test_hard_takes_precedence_over_moving_away() -> None:
    """An end point inside an obstacle is pushed out even when Δ points outward (documented)."""
    floor = HalfSpace([0.0, 0.0, 1.0], 0.0)
    p = np.array([0.0, 0.0, -0.3])
    got = correct_displacement(p, [0.1, 0.0, 0.1], floor)  # outward, still ends inside
    np.testing.assert_allclose(got, [0.1, 0.0, 0.3], atol=EXACT)
    # a point at rest engulfed by an obstacle (e.g. a moving one) is pushed onto the surface
    ball = moving(Sphere([0.0, 0.0, 0.0], 0.5), lambda t: [t, 0.0, 0.0])
    rest = correct_displacement([0.6, 0.0, 0.0], [0.0, 0.0, 0.0], ball.at(0.3))
    np.testing.assert_allclose(rest, [0.2, 0.0, 0.0], atol=EXACT)


def test_partial_entry_damps_only_the_part_inside_the_zone() -> None:
    """Floor z ≤ 0, D = 0.1; from z = 0.15 down by 0.1: 0.05 to the border kept, 0.05 damped.

    d' = 0.05, η = 1 − 0.05/0.1 = 0.5, Δn_out = −0.05, Δn_in = −0.05:
    Δc_z = −0.05 + (1 − 0.5)(−0.05) = −0.075; the tangential part is kept.
    """
    floor = HalfSpace([0.0, 0.0, 1.0], 0.0, zone=0.1)
    got = correct_displacement([0.0, 0.0, 0.15], [0.02, 0.0, -0.1], floor)
    np.testing.assert_allclose(got, [0.02, 0.0, -0.075], atol=EXACT)
    # the same end point reached from inside the zone is damped entirely: Δc_z = 0.5 × −0.03
    got_inside = correct_displacement([0.0, 0.0, 0.08], [0.02, 0.0, -0.03], floor)
    np.testing.assert_allclose(got_inside, [0.02, 0.0, -0.015], atol=EXACT)
    # starting exactly on the border is a partial entry with nothing outside: all damped
    on_border = correct_displacement([0.0, 0.0, 0.1], [0.0, 0.0, -0.05], floor)
    np.testing.assert_allclose(on_border, [0.0, 0.0, -0.025], atol=EXACT)


def test_partial_entry_with_the_core_function() -> None:
    # d0 = 0.3 ≥ D = 0.2, Δn = −0.25 reaching d' = 0.05: Δn_out = −0.1, Δn_in = −0.15, η = 0.75
    n = np.array([0.0, 1.0, 0.0])
    delta = np.array([0.1, -0.25, 0.0])
    result = correct(delta, [0.3], [0.05], [n], [0.2])
    assert result.state == "zone" and result.eta[0] == pytest.approx(0.75)
    np.testing.assert_allclose(result.delta, [0.1, -0.1 + 0.25 * -0.15, 0.0], atol=EXACT)


def test_overlapping_zones_are_averaged_by_viscosity() -> None:
    """Floor and wall zones at once: Δc = Σ η_k Δc_k / Σ η_k, each Δc_k by hand."""
    floor = HalfSpace([0.0, 0.0, 1.0], 0.0, zone=0.1)
    wall = HalfSpace([1.0, 0.0, 0.0], 0.0, zone=0.2)
    p, delta = np.array([0.15, 0.0, 0.08]), np.array([-0.1, 0.03, -0.05])
    # floor: d0 = 0.08 < 0.1 (inside), d' = 0.03, η = 0.7, Δc = Δ − η Δn n
    c_floor = delta - 0.7 * -0.05 * np.array([0.0, 0.0, 1.0])
    # wall: d0 = 0.15 < 0.2 (inside), d' = 0.05, η = 0.75
    c_wall = delta - 0.75 * -0.1 * np.array([1.0, 0.0, 0.0])
    expected = (0.7 * c_floor + 0.75 * c_wall) / (0.7 + 0.75)
    got = correct_displacement(p, delta, [floor, wall])
    np.testing.assert_allclose(got, expected, atol=EXACT)
    d0 = [0.08, 0.15]
    result = correct(delta, d0, [0.03, 0.05], [[0, 0, 1], [1, 0, 0]], [0.1, 0.2])
    np.testing.assert_allclose(result.eta, [0.7, 0.75])
    assert result.state == "zone" and result.closest == 0 and result.pushes == 0
    np.testing.assert_allclose(result.end_distance, [0.03, 0.05])


def test_obstacles_that_do_not_act_do_not_dilute_the_average() -> None:
    ball = Sphere([0.0, 0.0, 0.0], 0.5, zone=0.2)
    far = Sphere([5.0, 0.0, 0.0], 0.5, zone=0.2)
    away = HalfSpace([0.0, 0.0, -1.0], -0.75, zone=0.2)  # z ≥ 0.75: ends in its zone, moving away
    p, delta = np.array([0.0, 0.0, 0.66]), np.array([0.0, 0.0, -0.06])
    alone = correct_displacement(p, delta, ball)
    np.testing.assert_array_equal(correct_displacement(p, delta, [far, ball, away]), alone)
    d0, d1, n = zip(*(end_state(o, p, delta) for o in (far, ball, away)), strict=True)
    assert d1[2] < away.zone and n[2] @ delta > 0.0
    result = correct(delta, d0, d1, n, 0.2)
    np.testing.assert_allclose(result.eta[[0, 2]], 0.0)
    assert result.closest == 1


def test_safety_projection_after_averaging_keeps_the_end_point_out() -> None:
    """Hard on the floor + zone of a perpendicular wall: the average alone would end inside.

    Floor z ≤ 0 (hard, d' = −0.03), wall x ≤ 0 (zone, d' = 0.03, η = 0.7); the average puts the
    end point at z < 0, so one projection lifts it back to z = 0 (beyond the paper).
    """
    floor = HalfSpace([0.0, 0.0, 1.0], 0.0, zone=0.1)
    wall = HalfSpace([1.0, 0.0, 0.0], 0.0, zone=0.1)
    p, delta = np.array([0.05, 0.0, 0.02]), np.array([-0.02, 0.0, -0.05])
    d0, d1, n = zip(*(end_state(o, p, delta) for o in (floor, wall)), strict=True)
    result = correct(delta, d0, d1, n, [0.1, 0.1])
    c_floor = np.array([-0.02, 0.0, -0.02])
    c_wall = np.array([-0.02 + 0.7 * 0.02, 0.0, -0.05])
    average = (c_floor + 0.7 * c_wall) / 1.7
    assert p[2] + average[2] < 0.0  # the paper's average alone penetrates the floor
    assert result.state == "hard" and result.pushes == 1
    np.testing.assert_allclose(result.delta, [average[0], 0.0, -0.02], atol=EXACT)
    end = p + result.delta
    assert abs(end[2]) < 1e-12 and end[0] > 0.0


def test_corner_of_two_hard_obstacles_is_left_by_projections() -> None:
    floor = HalfSpace([0.0, 0.0, 1.0], 0.0)
    slope = HalfSpace([1.0, 0.0, 1.0], 0.0)
    p, delta = np.array([0.2, 0.0, 0.2]), np.array([-0.3, 0.1, -0.4])
    result_delta = correct_displacement(p, delta, [floor, slope])
    end = p + result_delta
    for obstacle in (floor, slope):
        assert point_distances(obstacle, end).distance[0] >= -1e-12
    d0, d1, n = zip(*(end_state(o, p, delta) for o in (floor, slope)), strict=True)
    result = correct(delta, d0, d1, n, 0.05)
    assert result.state == "hard" and 0 < result.pushes <= MAX_SAFETY_PUSHES
    np.testing.assert_array_equal(result.eta, [1.0, 1.0])


def test_the_safety_projection_takes_read_only_normals() -> None:
    # The exact projection runs on daqp, whose binding refuses read-only buffers: frozen
    # normals (a caller's) must give the same correction as a fresh array, not fall back to
    # the pushes.  Random corners of 2-3 half-spaces, most of which need the projection.
    rng = np.random.default_rng(0)
    projected = 0
    for _ in range(200):
        planes = [HalfSpace(rng.normal(size=3), rng.normal(scale=0.05), zone=0.1)
                  for _ in range(int(rng.integers(2, 4)))]
        p, delta = rng.normal(scale=0.1, size=3), rng.normal(scale=0.1, size=3)
        d0, d1, n = (np.array(v) for v in zip(*(end_state(o, p, delta) for o in planes),
                                              strict=True))
        fresh = correct(delta, d0, d1, n, 0.1)
        frozen = n.copy()
        frozen.setflags(write=False)
        got = correct(delta, d0, d1, frozen, 0.1)
        np.testing.assert_array_equal(got.delta, fresh.delta)
        assert got.pushes == fresh.pushes
        projected += fresh.pushes > 0
    assert projected > 50


def test_hard_only_ignores_zones_but_not_obstacles() -> None:
    p, delta = np.array([0.0, 0.0, 0.66]), np.array([0.0, 0.0, -0.06])
    np.testing.assert_array_equal(correct_displacement(p, delta, BALL, hard_only=True), delta)
    d0, d1, n = end_state(BALL, p, delta)
    result = correct(delta, [d0], [d1], [n], [BALL.zone], hard_only=True)
    assert result.state == "free" and result.closest == -1
    deep = np.array([0.0, 0.0, -0.4])
    got = correct_displacement(p, deep, BALL, hard_only=True)
    assert np.linalg.norm(p + got) == pytest.approx(0.5, abs=1e-12)
    d0, d1, n = end_state(BALL, p, deep)
    result = correct(deep, [d0, 1.0], [d1, 1.0], [n, [1.0, 0.0, 0.0]], 0.2, hard_only=True)
    assert result.state == "hard"
    np.testing.assert_array_equal(result.eta, [1.0, 0.0])


def test_free_result_fields() -> None:
    delta = np.array([0.1, 0.0, 0.0])
    result = correct(delta, [1.0, 2.0], [1.1, 2.0], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 0.1)
    assert isinstance(result, Correction)
    assert result.state == "free" and result.closest == -1 and result.pushes == 0
    np.testing.assert_array_equal(result.delta, delta)
    assert result.delta is not delta
    np.testing.assert_array_equal(result.eta, [0.0, 0.0])
    for arr in (result.delta, result.eta, result.end_distance):
        assert not arr.flags.writeable
    empty = correct(delta, [], [], np.zeros((0, 3)), [])
    assert empty.state == "free" and empty.eta.shape == (0,)


def test_correct_displacement_accepts_single_obstacle_sequence_and_empty() -> None:
    p, delta = np.array([0.0, 0.0, 0.66]), np.array([0.0, 0.0, -0.06])
    single = correct_displacement(p, delta, BALL)
    np.testing.assert_array_equal(correct_displacement(p, delta, (BALL,)), single)
    np.testing.assert_array_equal(correct_displacement(p, delta, [BALL]), single)
    empty = correct_displacement(p, delta, [])
    np.testing.assert_array_equal(empty, delta)
    empty[0] = 1.0  # a fresh array
    assert delta[0] == 0.0
    assert correct_displacement(p.tolist(), delta.tolist(), BALL, "smoothstep").shape == (3,)


def test_capsule_and_cylinder_obstacles_in_zones() -> None:
    cap = Capsule([0.0, 0.0, -1.0], [0.0, 0.0, 1.0], 0.2, zone=0.1)
    got = correct_displacement([0.35, 0.0, 0.0], [-0.1, 0.05, 0.02], cap)
    # end (0.25, 0.05, 0.02): ρ = √0.065 … only the radial part is damped
    d0, d1, n = end_state(cap, np.array([0.35, 0.0, 0.0]), np.array([-0.1, 0.05, 0.02]))
    eta = 1.0 - d1 / 0.1
    dn, dt = split(np.array([-0.1, 0.05, 0.02]), n)
    dn_in = min(0.0, dn + (d0 - 0.1))  # partial entry
    np.testing.assert_allclose(got, dt + (dn - eta * dn_in) * n, atol=EXACT)
    cyl = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.2, 1.0, zone=0.1)
    got = correct_displacement([0.0, 0.1, 0.55], [0.03, 0.0, -0.03], cyl)
    np.testing.assert_allclose(got, [0.03, 0.0, -0.03 * (1.0 - 0.8)], atol=EXACT)


# --------------------------------------------------------------------------------------------
# viscosity laws
# --------------------------------------------------------------------------------------------


def test_linear_and_smoothstep_values() -> None:
    D = 0.2
    d = np.array([-0.1, 0.0, 0.05, 0.1, 0.15, 0.2, 0.3])
    np.testing.assert_allclose(viscosity.linear(d, D), [1, 1, 0.75, 0.5, 0.25, 0, 0])
    s = np.array([1, 1, 0.75, 0.5, 0.25, 0, 0])
    np.testing.assert_allclose(viscosity.smoothstep(d, D), 3 * s**2 - 2 * s**3)
    np.testing.assert_allclose(viscosity.smoothstep(d, D)[2:5], [0.84375, 0.5, 0.15625])
    assert float(viscosity.linear(0.05, 0.2)) == pytest.approx(0.75)
    assert np.ndim(viscosity.smoothstep(0.05, 0.2)) == 0
    np.testing.assert_allclose(viscosity.linear(0.1, np.array([0.2, 0.4])), [0.5, 0.75])


@pytest.mark.parametrize("law", [viscosity.linear, viscosity.smoothstep])
def test_laws_are_progressive(law) -> None:
    d = np.linspace(-0.1, 0.3, 401)
    eta = law(d, 0.2)
    assert (eta >= 0.0).all() and (eta <= 1.0).all()
    assert (np.diff(eta) <= 0.0).all()  # η grows toward the surface
    assert eta[d <= 0.0].min() == 1.0 and eta[d >= 0.2].max() == 0.0


def test_smoothstep_changes_the_damping() -> None:
    p, delta = np.array([0.0, 0.0, 0.66]), np.array([0.0, 0.0, -0.06])  # d' = 0.1, D = 0.2
    lin = correct_displacement(p, delta, BALL, viscosity.linear)
    smooth = correct_displacement(p, delta, BALL, "smoothstep")
    np.testing.assert_allclose(lin, smooth, atol=EXACT)  # both give η = 1/2 mid-zone
    p2, d2 = np.array([0.0, 0.0, 0.69]), np.array([0.0, 0.0, -0.04])  # d' = 0.15: s = 0.25
    assert correct_displacement(p2, d2, BALL, "linear")[2] == pytest.approx(-0.04 * 0.75)
    assert correct_displacement(p2, d2, BALL, "smoothstep")[2] == pytest.approx(-0.04 * 0.84375)


def test_custom_callable_law_is_accepted_and_checked() -> None:
    def constant(d, D):
        return np.full_like(np.asarray(d, dtype=float), 0.3)

    assert viscosity.get_law(constant) is constant
    p, delta = np.array([0.0, 0.0, 0.66]), np.array([0.0, 0.0, -0.06])
    got = correct_displacement(p, delta, BALL, constant)
    np.testing.assert_allclose(got, [0.0, 0.0, -0.06 * 0.7], atol=EXACT)
    d0, d1, n = end_state(BALL, p, delta)
    result = correct(delta, [d0], [d1], [n], [0.2], lambda d, D: 0.0)
    assert result.state == "free"  # η = 0 everywhere: nothing applied
    with pytest.raises(InvalidInput, match="law"):
        correct(delta, [d0], [d1], [n], [0.2], lambda d, D: np.full(1, 1.5))
    with pytest.raises(InvalidInput, match="law"):
        correct(delta, [d0], [d1], [n], [0.2], lambda d, D: np.full(1, np.nan))


def test_get_law_names() -> None:
    assert viscosity.get_law("linear") is viscosity.linear
    assert viscosity.get_law("smoothstep") is viscosity.smoothstep
    assert set(viscosity.LAWS) == {"linear", "smoothstep"}
    with pytest.raises(UnknownName) as info:
        viscosity.get_law("cubic")
    assert "cubic" in str(info.value) and "'linear'" in str(info.value)
    with pytest.raises(InvalidInput, match="viscosity law"):
        viscosity.get_law(3)  # type: ignore[arg-type]
    with pytest.raises(UnknownName):
        correct_displacement([0, 0, 1], [0, 0, 0], BALL, "nope")


# --------------------------------------------------------------------------------------------
# properties (hypothesis)
# --------------------------------------------------------------------------------------------

coords = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(coords, coords, coords).map(np.array)
small = st.floats(-0.3, 0.3, allow_nan=False, allow_infinity=False)
step3 = st.tuples(small, small, small).map(np.array)
zones = st.floats(0.02, 0.4)


@st.composite
def obstacles(draw):
    kind = draw(st.sampled_from(["sphere", "capsule", "cylinder", "halfspace"]))
    zone = draw(zones)
    c = draw(vec3)
    if kind == "sphere":
        return Sphere(c, draw(st.floats(0.05, 0.6)), zone)
    if kind == "capsule":
        return Capsule(c, c + draw(vec3), draw(st.floats(0.0, 0.4)), zone)
    if kind == "cylinder":
        axis = draw(vec3)
        assume(np.linalg.norm(axis) > 0.1)
        return Cylinder(c, axis, draw(st.floats(0.05, 0.5)), draw(st.floats(0.1, 1.5)), zone)
    normal = draw(vec3)
    assume(np.linalg.norm(normal) > 0.1)
    return HalfSpace(normal, draw(st.floats(-0.5, 0.5)), zone)


@settings(max_examples=300, deadline=None)
@given(
    obstacles(),
    vec3,
    st.floats(0.0, 0.999),
    st.floats(1e-4, 0.3),
    step3,
    st.sampled_from(["linear", "smoothstep"]),
)
def test_tangential_part_is_unchanged_in_a_zone(obstacle, q, depth, approach, tang, law) -> None:
    """Built to end inside the zone while approaching: Δt is kept exactly (to rounding)."""
    near = point_distances(obstacle, q)
    n = near.normal[0]
    end = near.closest[0] + depth * obstacle.zone * n  # 0 ≤ d' < D, same nearest point
    delta = tang - float(tang @ n) * n - approach * n
    d0, d1, n1 = end_state(obstacle, end - delta, delta)
    assume(0.0 <= d1 < obstacle.zone and float(n1 @ delta) < 0.0)
    result = correct(delta, [d0], [d1], [n1], [obstacle.zone], viscosity.get_law(law))
    assert result.state == "zone"
    _, dt = split(delta, n1)
    _, got_t = split(result.delta, n1)
    np.testing.assert_allclose(got_t, dt, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(obstacles(), vec3, step3, st.booleans())
def test_never_approaches_more_than_asked(obstacle, p, delta, hard_only) -> None:
    """n·Δc ≥ n·Δ and the approach is at most the one asked (monotonicity)."""
    d0, d1, n = end_state(obstacle, p, delta)
    result = correct(delta, [d0], [d1], [n], [obstacle.zone], hard_only=hard_only)
    dn, got_n = float(n @ delta), float(n @ result.delta)
    assert got_n >= dn - 1e-12
    if dn < 0.0 and result.state == "zone":
        assert dn - 1e-12 <= got_n <= 1e-12  # damped, never reversed
    if result.state == "free":
        np.testing.assert_array_equal(result.delta, delta)


@settings(max_examples=300, deadline=None)
@given(st.lists(obstacles(), min_size=1, max_size=4), vec3, step3)
def test_zero_displacement_after_correction_is_zero(obstacle_list, p, delta) -> None:
    """Idempotence: from a corrected end point outside every zone, Δ = 0 stays 0 exactly."""
    corrected = correct_displacement(p, delta, obstacle_list)
    end = p + corrected
    dist = np.array([point_distances(o, end).distance[0] for o in obstacle_list])
    if (dist >= np.array([o.zone for o in obstacle_list])).all():
        np.testing.assert_array_equal(correct_displacement(end, np.zeros(3), obstacle_list), 0.0)
    if (dist > 1e-9).all():  # outside every obstacle: nothing to push
        np.testing.assert_array_equal(correct_displacement(end, np.zeros(3), obstacle_list), 0.0)


@settings(max_examples=300, deadline=None)
@given(st.lists(obstacles(), min_size=1, max_size=4), vec3, step3)
def test_corrected_end_is_out_of_every_half_space(obstacle_list, p, delta) -> None:
    """The safety projections: for half-spaces the linear model is exact."""
    planes = [o for o in obstacle_list if isinstance(o, HalfSpace)]
    assume(planes)
    d0, d1, n = zip(*(end_state(o, p, delta) for o in planes), strict=True)
    result = correct(delta, d0, d1, n, [o.zone for o in planes])
    assume(result.pushes < MAX_SAFETY_PUSHES)  # converged (always, for ≤ 4 planes in practice)
    for plane in planes:
        assert point_distances(plane, p + result.delta).distance[0] >= -1e-9


@settings(max_examples=200, deadline=None)
@given(obstacles(), vec3, step3)
def test_weighted_average_formula_matches_a_per_obstacle_loop(obstacle, p, delta) -> None:
    """The vectorised kernel vs a direct transcription of docs/design.md §3 for K zones."""
    others = [obstacle.translated([0.05, 0.0, 0.0]), obstacle.translated([0.0, -0.04, 0.02])]
    obs = [obstacle, *others]
    states = [end_state(o, p, delta) for o in obs]
    d0 = np.array([s[0] for s in states])
    d1 = np.array([s[1] for s in states])
    n = np.array([s[2] for s in states])
    D = np.array([o.zone for o in obs])
    # Exact ties with a branch threshold (end on the surface or on the zone border, no normal
    # motion) are decided by rounding differently here and in the kernel: keep away from them.
    dn_all = n @ delta
    assume(np.all(np.abs(d1) > 1e-9) and np.all(np.abs(d1 - D) > 1e-9))
    assume(np.all(np.abs(dn_all) > 1e-6) and np.all(np.abs(d0 - D) > 1e-9))
    result = correct(delta, d0, d1, n, D)
    num, den, any_hard = np.zeros(3), 0.0, False
    for k in range(len(obs)):
        dn = float(n[k] @ delta)
        dt = delta - dn * n[k]
        if d1[k] < 0.0:
            eta, dc, any_hard = 1.0, delta - d1[k] * n[k], True
        elif dn >= 0.0 or d1[k] >= D[k]:
            continue
        else:
            eta = float(viscosity.linear(d1[k], D[k]))
            if d0[k] < D[k]:
                dc = dt + (1.0 - eta) * dn * n[k]
            else:
                dn_out = max(dn, -(d0[k] - D[k]))
                dc = dt + (dn_out + (1.0 - eta) * (dn - dn_out)) * n[k]
        num, den = num + eta * dc, den + eta
    if den == 0.0:
        assert result.state == "free"
        return
    assert result.state == ("hard" if any_hard else "zone")
    if result.pushes == 0:
        np.testing.assert_allclose(result.delta, num / den, atol=1e-12)


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------

N1 = [[1.0, 0.0, 0.0]]
INVALID = [
    (lambda: correct([0, 0], [1.0], [1.0], N1, [0.1]), "delta"),
    (lambda: correct([0, 0, 0], [1.0, 2.0], [1.0], N1, [0.1]), "start_distance"),
    (lambda: correct([0, 0, 0], [1.0], [[1.0]], N1, [0.1]), "end_distance"),
    (lambda: correct([0, 0, 0], [1.0], [1.0], [1.0, 0.0, 0.0], [0.1]), "end_normal"),
    (lambda: correct([0, 0, 0], [1.0], [1.0], N1, [0.1, 0.2]), "zone"),
    (lambda: correct([0, 0, 0], [1.0], [1.0], N1, [0.0]), "zone"),
    (lambda: correct([0, 0, 0], [1.0], [1.0], N1, -0.1), "zone"),
    (lambda: correct([0, np.nan, 0], [1.0], [1.0], N1, [0.1]), "delta"),
    (lambda: correct([0, 0, 0], [np.inf], [1.0], N1, [0.1]), "start_distance"),
    (lambda: correct([0, 0, 0], [1.0], [np.nan], N1, [0.1]), "end_distance"),
    (lambda: correct([0, 0, 0], [1.0], [1.0], [[np.nan, 0, 0]], [0.1]), "end_normal"),
    (lambda: correct([0, 0, 0], [1.0], [1.0], N1, [np.inf]), "zone"),
    (lambda: correct_displacement([0, 0], [0, 0, 0], BALL), "point"),
    (lambda: correct_displacement([0, 0, 0], [0, 0, np.nan], BALL), "delta"),
    (lambda: correct_displacement([0, 0, 0], [0, 0, 0], BALL, radius=-0.1), "radius"),
    (lambda: correct_displacement([0, 0, 0], [0, 0, 0], BALL, radius=np.nan), "radius"),
    (lambda: correct_displacement([0, 0, 0], [0, 0, 0], 3), "obstacles"),
    (lambda: correct_displacement([0, 0, 0], [0, 0, 0], ["wall"]), "obstacle"),
    (
        lambda: correct_displacement([0, 0, 0], [0, 0, 0], moving(BALL, lambda t: [t, 0, 0])),
        "obstacles",
    ),
    (lambda: correct_displacement([0, 0, 0], [0, 0, 0], BALL, law=42), "viscosity law"),
]


@pytest.mark.parametrize(("make", "name"), INVALID)
def test_invalid_inputs_raise_invalid_input(make, name: str) -> None:
    with pytest.raises(InvalidInput) as info:
        make()
    assert info.value.name == name
    assert name in str(info.value)


def _point_cases(rng: np.random.Generator, n: int, max_obstacles: int):
    """``n`` random corrections of one point against 1..``max_obstacles`` obstacles:
    ``(delta, d0, d1, normals, zones)`` [m], free, zone and hard ones among them."""
    for _ in range(n):
        k = int(rng.integers(1, max_obstacles + 1))
        delta = rng.uniform(-0.05, 0.05, 3)
        d0 = rng.uniform(-0.01, 0.12, k)
        d1 = d0 + rng.uniform(-0.06, 0.03, k)
        normals = rng.normal(size=(k, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        yield delta, d0, d1, normals, rng.uniform(0.02, 0.08, k)


@pytest.mark.parametrize("hard_only", [False, True])
@pytest.mark.parametrize("overlap", ["bounded", "paper"])
@pytest.mark.parametrize("law", [viscosity.linear, lambda d, z: np.clip(1.0 - d / z, 0.0, 1.0)])
def test_the_hot_path_correction_is_the_checked_one(hard_only: bool, overlap: str,
                                                     law: object) -> None:
    """correct_checked (the IK's effectors and observers) answers as correct does, bit for bit,
    on inputs correct accepts: the free, zone and hard cases, one obstacle or several."""
    from smoothik.correction import correct_checked

    states = set()
    for delta, d0, d1, normals, zones in _point_cases(np.random.default_rng(7), 300, 3):
        a = correct(delta, d0, d1, normals, zones, law, hard_only=hard_only,  # type: ignore[arg-type]
                    overlap=overlap)  # type: ignore[arg-type]
        b = correct_checked(delta, d0, d1, normals, zones, law,  # type: ignore[arg-type]
                            hard_only=hard_only, overlap=overlap)  # type: ignore[arg-type]
        assert np.array_equal(a.delta, b.delta) and np.array_equal(a.eta, b.eta)
        assert (a.state, a.closest, a.pushes) == (b.state, b.closest, b.pushes)
        assert np.array_equal(a.end_distance, b.end_distance)
        states.add(a.state)
    assert states == ({"free", "hard"} if hard_only else {"free", "zone", "hard"})


@pytest.mark.skipif(not core_available(), reason="compiled core not built")
@pytest.mark.parametrize("hard_only", [False, True])
@pytest.mark.parametrize("overlap", ["bounded", "paper"])
@pytest.mark.parametrize("law", [viscosity.linear, viscosity.smoothstep])
def test_the_compiled_correction_is_the_reference_to_rounding(hard_only: bool, overlap: str,
                                                              law: object) -> None:
    """correct_on("compiled") (smoothik._core.correct_point for the built-in laws) answers as
    correct_checked does: the same states, closest obstacles and end distances, viscosities
    and corrected displacements to rounding (the compiled sums need not follow BLAS's order),
    the bounded rule's projections included (handed to the reference)."""
    from smoothik.correction import correct_checked, correct_on

    states, pushed = set(), 0
    for delta, d0, d1, normals, zones in _point_cases(np.random.default_rng(11), 600, 4):
        ref = correct_checked(delta, d0, d1, normals, zones, law,  # type: ignore[arg-type]
                              hard_only=hard_only, overlap=overlap)  # type: ignore[arg-type]
        got = correct_on("compiled", delta, d0, d1, normals, zones, law,  # type: ignore[arg-type]
                         hard_only=hard_only, overlap=overlap)  # type: ignore[arg-type]
        assert (got.state, got.closest, got.pushes) == (ref.state, ref.closest, ref.pushes)
        np.testing.assert_allclose(got.delta, ref.delta, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got.eta, ref.eta, rtol=0, atol=1e-15)
        assert np.array_equal(got.end_distance, ref.end_distance)
        assert not got.delta.flags.writeable and not got.eta.flags.writeable
        states.add(ref.state)
        pushed += ref.pushes > 0
    assert states == ({"free", "hard"} if hard_only else {"free", "zone", "hard"})
    if overlap == "bounded":
        assert pushed > 0  # some averages needed the projection


def test_the_compiled_correction_hands_a_custom_law_to_the_reference() -> None:
    from smoothik.correction import correct_checked, correct_on

    def law(d: np.ndarray, z: np.ndarray) -> np.ndarray:
        return np.clip(1.0 - d / z, 0.0, 1.0) ** 2

    args = (np.array([-0.02, 0.0, 0.0]), np.array([0.04]), np.array([0.02]),
            np.array([[1.0, 0.0, 0.0]]), np.array([0.05]))
    got, ref = correct_on("compiled", *args, law), correct_checked(*args, law)
    assert got.state == ref.state == "zone"
    assert np.array_equal(got.delta, ref.delta) and np.array_equal(got.eta, ref.eta)


def _obstacle_batch(rng: np.random.Generator, core: str):
    from smoothik.geometry import ObstacleBatch

    obstacles = [Sphere(rng.uniform(-0.1, 0.1, 3), 0.05, zone=0.04),
                 Capsule(rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.1, 0.1, 3), 0.03, zone=0.05),
                 Cylinder(rng.uniform(-0.1, 0.1, 3), rng.normal(size=3), 0.04, 0.05, zone=0.03),
                 HalfSpace(rng.normal(size=3), float(rng.uniform(-0.1, 0.1)), zone=0.06)]
    return ObstacleBatch(obstacles, core=core)


@pytest.mark.skipif(not core_available(), reason="compiled core not built")
@pytest.mark.parametrize("hard_only", [False, True])
@pytest.mark.parametrize("overlap", ["bounded", "paper"])
def test_every_effector_in_one_compiled_call(hard_only: bool, overlap: str) -> None:
    """smoothik._core.correct_points (pass 1's effectors in one call) measures each point as
    the kernel does and corrects it as correct_point does, bit for bit; -1 exactly where
    correct_point needs the reference's projection."""
    from smoothik import core
    from smoothik.correction import STATES, correct_on

    rng = np.random.default_rng(5)
    batch = _obstacle_batch(rng, "compiled")
    points = rng.uniform(-0.2, 0.2, (400, 3))
    asked = rng.uniform(-0.08, 0.08, (400, 3))
    code = 1 if not hard_only else 0
    states, deltas, d0, d1, n1 = core.extension().correct_points(
        batch.native_kernel, points, asked, batch.zones, code, hard_only, overlap == "paper")
    ref_d0, _ = batch.sphere_distances(points)
    ref_d1, ref_n1 = batch.sphere_distances(points + asked)
    assert np.array_equal(d0, ref_d0) and np.array_equal(d1, ref_d1)
    assert np.array_equal(n1, ref_n1)
    seen = set()
    for i, s in enumerate(states.tolist()):
        one = core.extension().correct_point(asked[i], d0[i], d1[i], n1[i], batch.zones, code,
                                             hard_only, overlap == "paper")
        if s < 0:
            assert one is None
            seen.add("projected")
            continue
        assert one is not None and one[0] == s and np.array_equal(one[1], deltas[i])
        ref = correct_on("compiled", asked[i], d0[i], d1[i], n1[i], batch.zones,
                         viscosity.smoothstep if code else viscosity.linear,
                         hard_only=hard_only, overlap=overlap)  # type: ignore[arg-type]
        assert ref.state == STATES[s]
        seen.add(ref.state)
    assert {"free", "hard"} <= seen and (hard_only or "zone" in seen)
    with pytest.raises(ValueError):
        core.extension().correct_points(batch.native_kernel, points, asked[:-1], batch.zones,
                                        code, hard_only, False)


@pytest.mark.skipif(not core_available(), reason="compiled core not built")
@pytest.mark.parametrize("law", [viscosity.linear, viscosity.smoothstep,
                                 lambda d, z: np.clip(1.0 - d / z, 0.0, 1.0) ** 2])
def test_pass1_effectors_are_corrected_alike_on_both_cores(law: object) -> None:
    """correct_effectors on obstacles of the compiled core (one call) and of the Python core
    (the reference, point by point): the same records and right-hand sides to 1e-15, a custom
    law (the reference on both) bit for bit."""
    import smoothik as sik
    from smoothik.problem import LevelRows
    from smoothik.stack import EffectorRef, Stack, correct_effectors

    rng = np.random.default_rng(9)
    compared = 0
    for trial in range(60):
        seed = int(rng.integers(1 << 30))
        batches = [_obstacle_batch(np.random.default_rng(seed), c) for c in ("compiled", "python")]
        n_eff = int(rng.integers(1, 4))
        tasks = [sik.PositionTask(f"f{i}", np.zeros(3), name=f"effector {i}") for i in range(n_eff)]
        b = rng.uniform(-0.08, 0.08, 3 * n_eff + 2)
        levels = (LevelRows(rng.normal(size=(3 * n_eff + 2, 5)), b),)
        effectors = tuple(EffectorRef(t, 0, 2 + 3 * i, rng.uniform(-0.2, 0.2, 3))
                          for i, t in enumerate(tasks))
        stack = Stack(levels, effectors, (np.zeros(3 * n_eff + 2),))
        hard_only = trial % 4 == 3
        got, ref = (correct_effectors(stack, batch, law, hard_only)  # type: ignore[arg-type]
                    for batch in batches)
        assert [(r.task, r.state) for r in got[1]] == [(r.task, r.state) for r in ref[1]]
        exact = law not in (viscosity.linear, viscosity.smoothstep) and not hard_only
        for g, r in zip(got[1], ref[1], strict=True):
            assert np.array_equal(g.asked, r.asked)
            if exact:
                assert np.array_equal(g.corrected, r.corrected)
            np.testing.assert_allclose(g.corrected, r.corrected, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got[0].levels[0].b, ref[0].levels[0].b, rtol=0, atol=1e-15)
        compared += len(ref[1])
    assert compared > 20
