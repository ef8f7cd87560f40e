"""Self-collision pairs (issue 15): pair selection, validation, distances against coal, and the
relative Jacobian of the witness points against finite differences."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import smoothik as sik
from smoothik.errors import InvalidInput, InvalidPair, ObserverNotFound, SmoothIKError
from smoothik.geometry import shape_distance
from smoothik.selfcollision import (
    SelfPass,
    _world_shape,
    closest_segment_points,
    srdf_disabled_pairs,
    srdf_path,
)
from smoothik.viscosity import linear

_cache: dict[str, tuple[sik.Robot, sik.SelfCollision]] = {}


def _setup(name: str) -> tuple[sik.Robot, sik.SelfCollision]:
    if name not in _cache:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                robot = sik.load_robot(name)
                observers = sik.observers_from_collision(robot)
            except SmoothIKError as exc:
                pytest.skip(f"{name}: no collision model here ({exc})")
        _cache[name] = (robot, sik.SelfCollision(observers))
    return _cache[name]


def test_closest_segment_points_against_dense_sampling() -> None:
    rng = np.random.default_rng(1)
    P = 300
    p1, q1, p2, q2 = (rng.normal(size=(P, 3)) for _ in range(4))
    # Degenerate cases: points, parallel and crossing segments.
    q1[:30] = p1[:30]
    q2[20:50] = p2[20:50]
    p2[60:90] = p1[60:90] + [0.0, 0.3, 0.0]
    q2[60:90] = q1[60:90] + [0.0, 0.3, 0.0]
    p2[90:100] = 0.5 * (p1[90:100] + q1[90:100]) - (q1[90:100] - p1[90:100])[:, [1, 0, 2]]
    ca, cb = closest_segment_points(p1, q1, p2, q2)
    d = np.linalg.norm(cb - ca, axis=1)
    s = np.linspace(0.0, 1.0, 401)
    for k in range(P):
        A = p1[k] + s[:, None] * (q1[k] - p1[k])
        B = p2[k] + s[:, None] * (q2[k] - p2[k])
        brute = np.min(np.linalg.norm(A[:, None] - B[None], axis=2))
        assert d[k] <= brute + 1e-12  # the points lie on the segments: never below the truth
        assert d[k] >= brute - 2e-2 * np.linalg.norm(q1[k] - p1[k]) - 1e-2  # grid resolution
        # The returned points lie on their segments.
        for c, p, q in ((ca[k], p1[k], q1[k]), (cb[k], p2[k], q2[k])):
            seg = q - p
            t = 0.0 if seg @ seg == 0 else (c - p) @ seg / (seg @ seg)
            assert -1e-12 <= t <= 1 + 1e-12
            assert np.allclose(c, p + t * seg, atol=1e-12)
    # Exactly: the minimum over a fine 1-D search along the first segment.
    for k in range(P):
        A = p1[k] + np.linspace(0, 1, 20001)[:, None] * (q1[k] - p1[k])
        ab = q2[k] - p2[k]
        den = ab @ ab
        t = np.zeros(len(A)) if den == 0 else np.clip((A - p2[k]) @ ab / den, 0, 1)
        fine = np.min(np.linalg.norm(A - (p2[k] + t[:, None] * ab), axis=1))
        assert d[k] == pytest.approx(fine, abs=1e-7)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_self_distances_match_coal_on_the_same_primitives(name: str) -> None:
    robot, sc = _setup(name)
    by_name = {o.name: o for o in sc.observers}
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = robot.random_configuration(rng, margin=0.05)
        kin = robot.compute_kinematics(q, with_com=False)
        state = sc.measure(kin)
        assert state.distances.shape == (len(sc.pairs_for(robot)),)
        for k, (a, b) in enumerate(state.pairs):
            oa, ob = by_name[a], by_name[b]
            Ma, Mb = kin.frame_placement(oa.frame), kin.frame_placement(ob.frame)
            world_a = _world_shape(oa.shape, Ma.rotation, Ma.translation)
            ref = shape_distance(world_a, ob.shape, Mb.rotation, Mb.translation)
            # coal 3.0.3 is off by up to ~5 µm on nearly parallel capsules (the closed form
            # agrees with a dense search there), and by its EPA tolerance in penetration.
            tol = 1e-5 if ref.distance > 0 else 1e-4
            assert state.distances[k] == pytest.approx(ref.distance, abs=tol), (a, b)
            if ref.distance > 1e-3 and not _nearly_parallel(world_a, ob.shape, Mb.rotation):
                assert np.allclose(state.witness_a[k], ref.point_obstacle, atol=1e-5), (a, b)
                assert np.allclose(state.witness_b[k], ref.point_other, atol=1e-5), (a, b)
                assert np.allclose(state.normals[k], ref.normal, atol=1e-4), (a, b)
        # Witness points: b − a = d n, and the local points map back to the world ones.
        gap = state.witness_b - state.witness_a
        assert np.allclose(gap, state.distances[:, None] * state.normals, atol=1e-6)
        assert np.allclose(np.linalg.norm(state.normals, axis=1), 1.0)
        for k, (a, b) in enumerate(state.pairs):
            Ma = kin.frame_placement(by_name[a].frame)
            Mb = kin.frame_placement(by_name[b].frame)
            assert np.allclose(Ma.rotation @ state.local_a[k] + Ma.translation,
                               state.witness_a[k], atol=1e-12)
            assert np.allclose(Mb.rotation @ state.local_b[k] + Mb.translation,
                               state.witness_b[k], atol=1e-12)


def _nearly_parallel(a: object, b_local: object, Rb: np.ndarray) -> bool:
    """Two capsules whose axes are nearly parallel: their witness points are not unique."""
    if not (isinstance(a, sik.Capsule) and isinstance(b_local, sik.Capsule)):
        return False
    u, v = a.b - a.a, Rb @ (b_local.b - b_local.a)
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    return bool(nu > 0 and nv > 0 and abs(u @ v) / (nu * nv) > 0.999)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_relative_jacobian_against_finite_differences(name: str) -> None:
    robot, sc = _setup(name)
    rng = np.random.default_rng(11)
    q = robot.random_configuration(rng, margin=0.1)
    kin = robot.compute_kinematics(q, with_com=False)
    state = sc.measure(kin)
    J = sc.relative_jacobians(kin, state)
    assert J.shape == (len(state.pairs), 3, robot.nv)
    by_name = {o.name: o for o in sc.observers}
    frames_a = [by_name[a].frame for a, _ in state.pairs]
    frames_b = [by_name[b].frame for _, b in state.pairs]

    def witnesses(qq: np.ndarray) -> np.ndarray:
        k2 = robot.compute_kinematics(qq, with_com=False)
        return np.array([k2.point_position(fa, la) - k2.point_position(fb, lb)
                         for fa, fb, la, lb in zip(frames_a, frames_b, state.local_a,
                                                   state.local_b, strict=True)])

    eps = 1e-6
    for _ in range(3):
        v = rng.normal(size=robot.nv)
        fd = (witnesses(robot.integrate(q, eps * v)) - witnesses(robot.integrate(q, -eps * v)))
        fd /= 2 * eps
        assert np.allclose(J @ v, fd, atol=1e-6 * (1 + np.abs(fd).max()))
        # The distance changes by −nᵀ (J_a − J_b) v (separated pairs: unique witnesses).
        d_plus = sc.distances(robot, robot.integrate(q, eps * v)).distances
        d_minus = sc.distances(robot, robot.integrate(q, -eps * v)).distances
        rate = (d_plus - d_minus) / (2 * eps)
        sep = state.distances > 0.01
        assert sep.sum() > 10
        pred = -np.einsum("pi,pi->p", state.normals, J @ v)
        assert np.allclose(rate[sep], pred[sep], atol=1e-4 * (1 + np.abs(pred).max()))


def test_auto_pairs_follow_the_rules_on_talos() -> None:
    robot, sc = _setup("talos")
    pairs = sc.pairs_for(robot)
    srdf = srdf_path(robot)
    assert srdf is not None
    disabled = srdf_disabled_pairs(srdf)
    assert len(disabled) > 100
    model = robot.model
    joint = {o.name: model.frames[robot.frame_id(o.frame)].parentJoint for o in sc.observers}
    at_q0 = sc.distances(robot, robot.q0)
    assert np.all(at_q0.distances > 0)
    for a, b in pairs:
        assert frozenset((a, b)) not in disabled
        ja, jb = joint[a], joint[b]
        assert ja != jb and model.parents[ja] != jb and model.parents[jb] != ja
    assert ("arm_left_1_link", "arm_left_2_link") not in pairs  # adjacent
    assert ("arm_left_7_link", "arm_right_7_link") in pairs or \
        ("arm_right_7_link", "arm_left_7_link") in pairs
    # Every pair left out is left out for one of the three reasons.
    names = [o.name for o in sc.observers]
    everything = _all_pairs_at_q0(sc.observers, robot)
    chosen = {frozenset(p) for p in pairs}
    for (a, b), d in everything:
        if frozenset((a, b)) in chosen:
            continue
        ja, jb = joint[a], joint[b]
        adjacent = ja == jb or model.parents[ja] == jb or model.parents[jb] == ja
        assert adjacent or frozenset((a, b)) in disabled or d <= 0, (a, b)
    assert len(names) == 52


def _all_pairs_at_q0(observers, robot):  # type: ignore[no-untyped-def]
    """Every pair of observers with its distance at q0."""
    names = [o.name for o in observers]
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    sc = sik.SelfCollision(observers, pairs=pairs)
    return list(zip(pairs, sc.distances(robot, robot.q0).distances, strict=True))


def test_auto_pairs_drop_pairs_overlapping_at_q0() -> None:
    robot = sik.load_robot("chain15")
    far = [sik.Observer(f"link_{k}", sik.Sphere([0.05, 0, 0], 0.04), name=f"s{k}")
           for k in (1, 5, 9)]
    # Two big spheres on non-adjacent links that overlap in the straight chain q0.
    big = [sik.Observer("link_12", sik.Sphere([0.0, 0, 0], 0.12), name="big12"),
           sik.Observer("link_14", sik.Sphere([0.0, 0, 0], 0.12), name="big14")]
    pairs = sik.SelfCollision(far + big).pairs_for(robot)
    assert ("big12", "big14") not in pairs
    assert set(pairs) == {("s1", "s5"), ("s1", "s9"), ("s5", "s9"), ("s1", "big12"),
                          ("s1", "big14"), ("s5", "big12"), ("s5", "big14"),
                          ("s9", "big12"), ("s9", "big14")}
    # Given explicitly, the pair is checked, overlapping: d = 0.2 − 0.24 at q0.
    sc = sik.SelfCollision(big, pairs=[("big12", "big14")])
    assert sc.distances(robot, robot.q0).distances == pytest.approx([0.2 - 0.24])


def test_bad_input_raises_typed_errors_naming_the_problem() -> None:
    obs = [sik.Observer("link_1", sik.Sphere([0, 0, 0], 0.05), name="upper"),
           sik.Observer("link_5", sik.Sphere([0, 0, 0], 0.05), name="lower")]
    with pytest.raises(InvalidInput, match="observers"):
        sik.SelfCollision([])
    with pytest.raises(InvalidInput, match="zone"):
        sik.SelfCollision(obs, zone=0.0)
    with pytest.raises(InvalidInput, match="zone"):
        sik.SelfCollision(obs, zone=-0.1)
    with pytest.raises(ObserverNotFound, match="'uper'.*did you mean 'upper'"):
        sik.SelfCollision(obs, pairs=[("uper", "lower")])
    with pytest.raises(InvalidPair, match="itself"):
        sik.SelfCollision(obs, pairs=[("upper", "upper")])
    with pytest.raises(InvalidInput, match="pairs"):
        sik.SelfCollision(obs, pairs="all")
    with pytest.raises(InvalidInput, match="distinct names"):
        sik.SelfCollision([obs[0], obs[0]])
    robot = sik.load_robot("chain15")
    sc = sik.SelfCollision([sik.Observer("no_such_link", sik.Sphere([0, 0, 0], 0.1)), obs[0]])
    with pytest.raises(sik.errors.FrameNotFound, match="no_such_link"):
        sc.pairs_for(robot)


def test_self_collision_pickles_and_keeps_its_pairs() -> None:
    import pickle

    robot = sik.load_robot("chain15")
    obs = [sik.Observer(f"link_{k}", sik.Sphere([0.05, 0, 0], 0.04), name=f"s{k}")
           for k in (1, 5, 9)]
    sc = sik.SelfCollision(obs, zone=0.03, pairs=[("s1", "s9")], below_levels=2)
    sc.pairs_for(robot)  # fills the per-robot cache, which is not pickled
    back = pickle.loads(pickle.dumps(sc))
    assert (back.zone, back.pairs, back.below_levels) == (0.03, (("s1", "s9"),), 2)
    assert [o.name for o in back.observers] == ["s1", "s5", "s9"]
    q = robot.random_configuration(np.random.default_rng(2))
    assert np.array_equal(back.distances(robot, q).distances, sc.distances(robot, q).distances)


def _mixed_chain_observers() -> list[sik.Observer]:
    """Capsules, spheres, capsules shorter than a nanometre (the closed form's point
    branches) and a cylinder (coal) on one chain: every path of the measure."""
    obs = [sik.Observer(f"link_{k}", sik.Capsule([0, 0, 0], [0.1, 0, 0], 0.02), name=f"c{k}")
           for k in range(1, 16, 2)]
    obs += [sik.Observer(f"link_{k}", sik.Sphere([0.05, 0.01, 0], 0.03), name=f"s{k}")
            for k in (2, 8, 14)]
    obs += [sik.Observer(f"link_{k}", sik.Capsule([0.02, 0, 0.01], [0.02, 1e-12, 0.01], 0.025),
                         name=f"tiny{k}") for k in (4, 10)]
    obs.append(sik.Observer("link_12", sik.Cylinder([0.05, 0, 0], [1, 0, 0], 0.02, 0.08),
                            name="cyl12"))
    obs.append(sik.Observer("base", sik.Sphere([0.6, 0.5, 0.0], 0.15), name="post"))
    return obs


def _reference_pair(oa: sik.Observer, ob: sik.Observer, Ma: object, Mb: object
                    ) -> tuple[float, np.ndarray | None, np.ndarray | None,
                               np.ndarray | None] | None:
    """One sphere/capsule pair by closest_segment_points on its own (None for a cylinder)."""
    ends = []
    for o, M in ((oa, Ma), (ob, Mb)):
        s = o.shape
        if isinstance(s, sik.Sphere):
            a = b = np.asarray(s.center, dtype=float)
        elif isinstance(s, sik.Capsule):
            a, b = np.asarray(s.a, dtype=float), np.asarray(s.b, dtype=float)
        else:
            return None
        R, t = M.rotation, M.translation  # type: ignore[attr-defined]
        ends.append((R @ a + t, R @ b + t, s.radius))
    (pa, qa, ra), (pb, qb, rb) = ends
    ca, cb = closest_segment_points(pa[None], qa[None], pb[None], qb[None])
    gap = (cb - ca)[0]
    d = float(np.linalg.norm(gap))
    if d < 1e-6:  # axes (nearly) meeting: the normal is not defined by the closest points
        return d - ra - rb, None, None, None
    n = gap / d
    return d - ra - rb, n, ca[0] + ra * n, cb[0] - rb * n


def test_vectorised_measure_equals_the_pair_by_pair_closed_form() -> None:
    # The per-robot kernels (one gather, whole-array arithmetic, points without branches)
    # give what the closed form gives pair by pair, to rounding; cylinders match coal's.
    robot = sik.load_robot("chain15")
    obs = _mixed_chain_observers()
    names = [o.name for o in obs]
    sc = sik.SelfCollision(obs, pairs=[(a, b) for i, a in enumerate(names)
                                       for b in names[i + 1:] if a[-2:] != b[-2:]])
    by_name = {o.name: o for o in obs}
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(5):
        q = robot.random_configuration(rng)
        kin = robot.compute_kinematics(q, with_com=False)
        state = sc.measure(kin)
        assert np.array_equal(state.distances, sc.distances(robot, q).distances)
        sp = SelfPass(sc, kin)
        assert np.array_equal(sp.distances_at(q), state.distances)
        for k, (a, b) in enumerate(state.pairs):
            oa, ob = by_name[a], by_name[b]
            Ma, Mb = kin.frame_placement(oa.frame), kin.frame_placement(ob.frame)
            ref = _reference_pair(oa, ob, Ma, Mb)
            if ref is None:
                world_a = _world_shape(oa.shape, Ma.rotation, Ma.translation)
                ref_d = shape_distance(world_a, ob.shape, Mb.rotation, Mb.translation).distance
                # coal's GJK (tolerance 1e-9 m), through another query object: to 1e-8 m.
                assert state.distances[k] == pytest.approx(ref_d, abs=1e-8), (a, b)
                continue
            d, n, wa, wb = ref
            assert state.distances[k] == pytest.approx(d, abs=1e-12), (a, b)
            if n is None:
                continue
            assert np.allclose(state.normals[k], n, atol=1e-9), (a, b)
            assert np.allclose(state.witness_a[k], wa, atol=1e-12), (a, b)
            assert np.allclose(state.witness_b[k], wb, atol=1e-12), (a, b)
            assert np.allclose(Ma.rotation @ state.local_a[k] + Ma.translation, wa, atol=1e-12)
            assert np.allclose(Mb.rotation @ state.local_b[k] + Mb.translation, wb, atol=1e-12)
            checked += 1
        # The update's rows and promotions from the same witnesses and Jacobians.
        J = sc.relative_jacobians(kin, state)
        sp.reach = 1e3  # every pair close
        rows = sp.guard_rows()
        assert rows is not None
        assert np.allclose(rows.matrix, -np.einsum("pi,pin->pn", state.normals, J),
                           atol=1e-12)
        dq = 0.05 * rng.uniform(-1.0, 1.0, robot.nv)
        assert np.allclose(sp.relative_motion(dq), J @ dq, atol=1e-12)
        for p in sp.promotions(dq, linear, False):
            k = state.pairs.index(p.pair)
            assert np.allclose(p.jacobian, J[k], atol=1e-12)
            assert np.allclose(p.delta, J[k] @ dq, atol=1e-12)
            assert p.end_distance == pytest.approx(
                state.distances[k] - state.normals[k] @ (J[k] @ dq), abs=1e-12)
    assert checked > 200
