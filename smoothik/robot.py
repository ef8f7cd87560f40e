"""Robots: loading a URDF model and computing its kinematics once per update.

:func:`load_robot` accepts a URDF path, an example-robot-data name (``"talos"``, ``"g1"``, ...)
or the name of a model shipped in ``models/`` (``"chain15"``, ``"human22"``, or ``"chainN"`` for
a generated N-joint chain).  A :class:`Robot` owns the Pinocchio ``model`` and ``data``;
:meth:`Robot.compute_kinematics` is the single place where kinematics is computed for a
configuration, and returns a :class:`Kinematics` view that tasks and observers read from.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from smoothik import core as _core_switch
from smoothik.errors import (
    FrameNotFound,
    InvalidInput,
    JointNotFound,
    RobotLoadError,
    StaleKinematics,
)


def _models_dir() -> Path:
    """``$SMOOTHIK_MODELS``, else ``models/`` of the clone (editable install), else the copy a
    wheel installs under ``<prefix>/share/smoothik/models``."""
    if "SMOOTHIK_MODELS" in os.environ:
        return Path(os.environ["SMOOTHIK_MODELS"])
    clone = Path(__file__).resolve().parents[1] / "models"
    if clone.is_dir():
        return clone
    return Path(sys.prefix) / "share" / "smoothik" / "models"


#: Folder of the models shipped with smoothik (``models/`` at the repository root).
MODELS_DIR = _models_dir()

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


#: The centre of mass of kinematics computed without it: NaN, read-only (np.full took ~4 µs of
#: every refinement's kinematics).
_NO_COM = np.full(3, np.nan)
_NO_COM.setflags(write=False)


class Kinematics:
    """Kinematic quantities of one robot at one configuration ``q``.

    Built by :meth:`Robot.compute_kinematics`, which runs Pinocchio once (joint placements and
    Jacobians, frame placements, centre of mass and its Jacobian when asked).  Every accessor
    only reads those results, in the LOCAL_WORLD_ALIGNED convention: linear parts are
    velocities of the frame origin (or point) in world axes [m per unit of Δq], angular parts
    are world-frame angular velocities [rad per unit of Δq].

    The results live in the robot's Pinocchio data, which the next
    :meth:`Robot.compute_kinematics` overwrites: from then on every accessor raises
    :class:`~smoothik.errors.StaleKinematics` instead of silently answering for the other
    configuration, and what accessors returned (placements, the centre of mass) are copies
    that stay as they were.
    """

    __slots__ = ("robot", "q", "core", "_data", "_com", "_com_jacobian", "_generation")

    def __init__(self, robot: Robot, q: np.ndarray, data: pin.Data, with_com: bool,
                 generation: int | None = None, core: str = "python") -> None:
        model = robot.model
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        self.robot = robot
        self.q = q
        #: Which implementation smoothik's tasks build their rows with from these results:
        #: ``"compiled"`` (a whole stack in one call, :func:`smoothik.stack.build_stack`; a
        #: frame task alone by :func:`smoothik._core.frame_rows`) or ``"python"`` (the
        #: reference, NumPy and Pinocchio's Python API).
        self.core = core
        self._data = data
        self._generation = generation
        if with_com:
            # Reuses the joint Jacobians computed above instead of a second forward pass.
            # Kept apart from data.com and data.Jcom, which the next computation overwrites:
            # jacobianCenterOfMass returns a new array already (by value), data.com[0] a view.
            self._com_jacobian = pin.jacobianCenterOfMass(model, data, False)
            self._com = data.com[0].copy()
        else:
            self._com_jacobian = robot._no_com_jacobian
            self._com = _NO_COM

    @property
    def valid(self) -> bool:
        """False once the robot's kinematics were computed again (at another ``q``); always
        True for kinematics on a data of their own (``generation`` None)."""
        return self._generation is None or self._generation == self.robot._kinematics_generation

    def _check(self) -> None:
        if self._generation is not None and self._generation != self.robot._kinematics_generation:
            raise StaleKinematics(self.robot.name)

    @property
    def data(self) -> pin.Data:
        """The Pinocchio data holding these results (joint Jacobians ``data.J``, ``oMf``)."""
        self._check()
        return self._data

    @property
    def placements(self) -> object:
        """The frames' placements as the kernels read them: with ``core="compiled"``, the
        robot's :func:`placement_view` of its data when these kinematics are on it; else
        ``data.oMf`` (the same values; the Python reference reads Pinocchio's)."""
        self._check()
        view = (self.robot.data_placements
                if self.core == "compiled" and self._data is self.robot.data else None)
        return view if view is not None else self._data.oMf

    @property
    def com(self) -> np.ndarray:
        """(3,) centre of mass [m] (NaN unless computed ``with_com``)."""
        self._check()
        return self._com

    @property
    def com_jacobian(self) -> np.ndarray:
        """(3, nv) Jacobian of the centre of mass; without ``with_com``, zeros (one read-only
        array of the robot's, shared)."""
        self._check()
        return self._com_jacobian

    def _frame(self, frame: int | str) -> int:
        """A frame index from an index or a name (:class:`FrameNotFound` for an unknown name)."""
        self._check()
        if isinstance(frame, str):
            return self.robot.frame_id(frame)
        if isinstance(frame, int | np.integer) and not isinstance(frame, bool):
            if not 0 <= int(frame) < self.robot.model.nframes:
                raise InvalidInput("frame", frame,
                                   f"a frame name or an index in [0, {self.robot.model.nframes})")
            return int(frame)
        raise InvalidInput("frame", frame, "a frame name (str) or index (int)")

    def frame_placement(self, frame: int | str, *, copy: bool = True) -> pin.SE3:
        """World placement of a frame, given by name or index (translation in metres).

        A copy by default; ``copy=False`` returns the placement held in the data itself,
        cheaper, for immediate use only: the next computation of the kinematics overwrites
        it (the tasks read their frames so, once per update).
        """
        placement = self._data.oMf[self._frame(frame)]
        return pin.SE3(placement) if copy else placement

    def frame_jacobian(self, frame: int | str) -> np.ndarray:
        """(6, nv) frame Jacobian in LOCAL_WORLD_ALIGNED: rows [linear; angular]."""
        return pin.getFrameJacobian(self.robot.model, self._data, self._frame(frame), _LWA)

    def point_position(self, frame: int | str, local_point: np.ndarray) -> np.ndarray:
        """World position [m] of a point given in the frame's coordinates."""
        placement = self._data.oMf[self._frame(frame)]
        return placement.translation + placement.rotation @ local_point

    def point_jacobian(self, frame: int | str, local_point: np.ndarray) -> np.ndarray:
        """(3, nv) Jacobian of the world position of a point fixed in a frame."""
        frame_id = self._frame(frame)
        J = self.frame_jacobian(frame_id)
        offset = self._data.oMf[frame_id].rotation @ local_point
        # v_point = v_origin + ω × r = v_origin − [r]× ω
        return J[:3] - _skew(offset) @ J[3:]


@dataclass(frozen=True)
class ShippedModel:
    """A model in ``models/``: its file, base type and reference posture.

    ``reference_joints`` sets joint angles [rad] of the reference posture; when
    ``ground_frames`` is given the floating base is lifted so that the lowest of those frames
    lies on z = 0 (feet on the ground).
    """

    filename: str
    floating_base: bool
    reference_joints: tuple[tuple[str, float], ...] = ()
    ground_frames: tuple[str, ...] = ()


SHIPPED_MODELS: dict[str, ShippedModel] = {
    "chain15": ShippedModel("chain15.urdf", floating_base=False),
    "human22": ShippedModel(
        "human22.urdf",
        floating_base=True,
        # A relaxed stance: slightly bent hips, knees and ankles, like Talos' half_sitting.
        reference_joints=(
            ("left_hip_flexion", 0.1),
            ("right_hip_flexion", 0.1),
            ("left_knee_flexion", 0.2),
            ("right_knee_flexion", 0.2),
            ("left_ankle_flexion", 0.1),
            ("right_ankle_flexion", 0.1),
            ("left_elbow_flexion", 0.2),
            ("right_elbow_flexion", 0.2),
        ),
        ground_frames=("left_sole", "right_sole"),
    ),
}


class Robot:
    """A kinematic model with its Pinocchio data and a reference configuration.

    Attributes:
        name: model name (file stem or example-robot-data name).
        model: the Pinocchio model.
        data: the Pinocchio data used by :meth:`compute_kinematics`.
        q0: reference configuration (e.g. Talos' ``half_sitting``; else neutral), shape (nq,).
        floating_base: True when the first joint is a free flyer.
    """

    def __init__(
        self, model: pin.Model, q0: np.ndarray | None = None, name: str = "", source: str = ""
    ) -> None:
        self.model = model
        self.data = model.createData()
        # A second data for "look-ahead" kinematics (exact observer motion at q ⊕ Δq).
        self.lookahead_data = model.createData()
        self._make_placement_views()
        self.name = name or model.name
        self.source = source
        self.floating_base = (
            model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"
        )
        self.frame_names: tuple[str, ...] = tuple(f.name for f in model.frames)
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self._frame_ids = {name: i for i, name in enumerate(self.frame_names)}
        # Counts the computations on ``data``: a Kinematics of an earlier one is stale.
        self._kinematics_generation = 0
        # The centre of mass Jacobian of kinematics computed without it: read-only zeros,
        # shared (not allocated by every update and refinement).
        self._no_com_jacobian = np.zeros((3, model.nv))
        self._no_com_jacobian.setflags(write=False)
        # frame index -> (nv,) support mask (frame_support), filled as frames are asked for.
        self._frame_supports: dict[int, np.ndarray] = {}
        # What validate_q checks every update, read once (nq through Boost.Python each time).
        self._q_shape = (int(model.nq),)
        self.q0 = pin.neutral(model) if q0 is None else self.validate_q(q0, "q0").copy()
        self.q0.setflags(write=False)
        self.lower_limits = model.lowerPositionLimit.copy()
        self.upper_limits = model.upperPositionLimit.copy()
        crossed = np.flatnonzero(self.lower_limits > self.upper_limits)
        if crossed.size:
            i = int(crossed[0])
            joint = next((model.names[j] for j in range(1, model.njoints)
                          if model.joints[j].idx_q <= i < model.joints[j].idx_q
                          + model.joints[j].nq), "?")
            raise RobotLoadError(self.name, f"joint {joint!r} has lower limit "
                                 f"{float(self.lower_limits[i])!r} > upper limit "
                                 f"{float(self.upper_limits[i])!r}")

    def _make_placement_views(self) -> None:
        #: :func:`placement_view` of ``data`` and of ``lookahead_data`` (None without the
        #: compiled core, or when Pinocchio's layout is not the one checked).
        self.data_placements = placement_view(self.model, self.data)
        self.lookahead_placements = placement_view(self.model, self.lookahead_data)

    def __getstate__(self) -> dict[str, object]:
        # The views hold addresses in this process's data: rebuilt after unpickling.
        state = self.__dict__.copy()
        state.pop("data_placements", None)
        state.pop("lookahead_placements", None)
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._make_placement_views()
        self._no_com_jacobian.setflags(write=False)  # unpickled arrays are writable
        # Making a view computes kinematics on the data: a Kinematics unpickled with this
        # robot no longer holds what the data does.
        self._kinematics_generation += 1

    # -- sizes -------------------------------------------------------------------------------
    @property
    def nq(self) -> int:
        """Size of a configuration vector."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of the tangent space (Δq)."""
        return int(self.model.nv)

    def __repr__(self) -> str:
        base = "floating" if self.floating_base else "fixed"
        return f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, {base} base)"

    # -- names -------------------------------------------------------------------------------
    def frame_id(self, name: str) -> int:
        """Index of a frame; raises :class:`FrameNotFound` listing close names."""
        if not isinstance(name, str):
            raise InvalidInput("frame", name, "a frame name (a string)")
        try:
            return self._frame_ids[name]
        except KeyError:
            raise FrameNotFound(name, self.frame_names) from None

    def joint_id(self, name: str) -> int:
        """Index of a joint in ``model.joints``; raises :class:`JointNotFound`."""
        if not isinstance(name, str):
            raise InvalidInput("joint", name, "a joint name (a string)")
        if name not in self.joint_names:
            raise JointNotFound(name, self.joint_names)
        return int(self.model.getJointId(name))

    # -- configurations ------------------------------------------------------------------------
    def validate_q(self, q: object, name: str = "q") -> np.ndarray:
        """Return ``q`` as a float array of size nq; raises :class:`InvalidInput` otherwise."""
        try:
            arr = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInput(name, q, f"a vector of size nq={self.nq} of numbers") from None
        if arr.shape != self._q_shape:
            raise InvalidInput(name, q, f"a vector of size nq={self.nq}")
        # A finite sum says every value is finite in one NumPy call; only a sum that is not
        # (NaN, inf, or an overflow of huge values) needs the element-wise check.  (The
        # ufunc's reduce itself: ndarray.sum goes through a Python wrapper first.)
        if not math.isfinite(np.add.reduce(arr)) and not np.isfinite(arr).all():
            raise InvalidInput(name, q, "finite values")
        return arr

    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration."""
        return pin.neutral(self.model)

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``q ⊕ dq`` on the configuration manifold (a floating base stays a valid pose)."""
        return pin.integrate(self.model, q, dq)

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """A random configuration within the joint limits (floating base near ``q0``)."""
        q = self.q0.copy()
        for jid in range(1, self.model.njoints):
            joint = self.model.joints[jid]
            if joint.nq == 1:
                i = joint.idx_q
                lo, hi = self.lower_limits[i], self.upper_limits[i]
                if np.isfinite(lo) and np.isfinite(hi):
                    span = hi - lo
                    q[i] = rng.uniform(lo + margin * span, hi - margin * span)
                else:
                    q[i] = rng.uniform(-np.pi, np.pi)
        return q

    def collision_model(self) -> pin.GeometryModel:
        """The collision model of the URDF, meshes found through example-robot-data's package
        dirs (loaded once; :func:`smoothik.collision.load_collision_model`)."""
        from smoothik.collision import load_collision_model

        return load_collision_model(self)

    # -- kinematics ------------------------------------------------------------------------------
    def compute_kinematics(self, q: np.ndarray, *, with_com: bool = True,
                           validate: bool = True, core: str = "python") -> Kinematics:
        """Run Pinocchio once for ``q`` and return the :class:`Kinematics` view.

        The single place where kinematics is computed (placements, frame Jacobians, centre of
        mass and its Jacobian when ``with_com``).  A :class:`Kinematics` computed earlier
        becomes stale (see there).  ``validate=False`` skips the check of ``q`` for a
        configuration the caller made itself (an :meth:`integrate` of a checked one).
        ``core`` (a resolved core name, see :mod:`smoothik.core`) is the implementation the
        frame tasks build their rows with (:attr:`Kinematics.core`); the IK passes its own.
        """
        if validate:
            q = self.validate_q(q)
        if core != "python":  # an unknown name raises; "compiled" without the extension warns
            core = _core_switch.resolve(core)
        self._kinematics_generation += 1
        return Kinematics(self, q, self.data, with_com, self._kinematics_generation, core)

    def frame_support(self, frame_id: int) -> np.ndarray:
        """(nv,) 1.0 where a velocity coordinate moves the frame (the joints from the root to
        its parent joint), else 0.0; read-only, computed once per frame of the model."""
        support = self._frame_supports.get(frame_id)
        if support is None:
            model = self.model
            support = np.zeros(model.nv)
            for jid in model.supports[model.frames[frame_id].parentJoint]:
                joint = model.joints[jid]
                if joint.nv > 0:  # the universe (jid 0) has none
                    support[joint.idx_v:joint.idx_v + joint.nv] = 1.0
            support.setflags(write=False)
            self._frame_supports[frame_id] = support
        return support

    def frame_placements_at(self, q: np.ndarray) -> list[pin.SE3]:
        """Frame placements at ``q`` computed on the look-ahead data (``data`` is untouched).

        Used for the exact observer motion at ``q ⊕ Δθ`` (docs/design.md §4.3).
        """
        pin.framesForwardKinematics(self.model, self.lookahead_data, q)
        return self.lookahead_data.oMf

    def placements_at(self, q: np.ndarray, core: str) -> object:
        """:meth:`frame_placements_at` as the kernels of ``core`` read them: the look-ahead
        data's :func:`placement_view` for ``"compiled"`` (its ``oMf`` without one, and for the
        Python reference)."""
        oMf = self.frame_placements_at(q)
        view = self.lookahead_placements if core == "compiled" else None
        return view if view is not None else oMf


class PlacementView(NamedTuple):
    """A Pinocchio data's frame placements as the compiled kernels read them, at addresses
    (:func:`placement_view` makes and checks one): ``n_frames`` SE3 every ``stride`` bytes
    from the address ``base``, each a column-major rotation followed by the translation, in
    ``data`` (held, so that the storage outlives the view)."""

    data: object
    base: int
    n_frames: int
    stride: int


if _core_switch.extension() is not None:
    _core_switch.extension().register_placement_view(PlacementView)


def homogeneous_of(placements: object, frames: Sequence[int] | np.ndarray, *,
                   bulk: bool = False) -> np.ndarray:
    """(N, 4, 4) homogeneous placements of ``frames`` from a :class:`PlacementView` or from a
    Pinocchio vector of SE3 (``data.oMf``): the same values either way.  ``bulk``: convert
    the whole vector once and index the list (for many frames: indexing the Pinocchio
    vector costs about a microsecond an element), instead of indexing the vector."""
    if type(placements) is PlacementView:
        return _core_switch.extension().gather_placements(
            placements, np.asarray(frames, dtype=np.int64))
    if not len(frames):
        return np.empty((0, 4, 4))
    items: Any = placements.tolist() if bulk and hasattr(placements, "tolist") else placements
    return np.array([items[int(f)].homogeneous for f in frames])


def placement_view(model: pin.Model, data: pin.Data) -> PlacementView | None:
    """A :class:`PlacementView` of ``data.oMf``, which the compiled kernels read without a
    Python call a frame, or None (no compiled core, or a layout other than the one checked
    here).

    Pinocchio's Python ``data.oMf[i].rotation`` and ``.translation`` are NumPy views of the
    SE3 stored in the data.  The view is made only when every frame's rotation is a
    column-major 3×3 at one fixed stride from frame 0's, its translation right after it, and
    when the view reads what ``oMf[i].homogeneous`` gives after a kinematics computation; the
    data's storage is allocated once with the data, and the view keeps the data alive.
    """
    ext = _core_switch.extension()
    oMf = data.oMf
    n = len(oMf)
    if ext is None or n < 2:
        return None

    def address(a: np.ndarray) -> int:
        return int(a.__array_interface__["data"][0])

    base = address(oMf[0].rotation)
    stride = address(oMf[1].rotation) - base
    for i in range(n):
        rotation, translation = oMf[i].rotation, oMf[i].translation
        if (rotation.shape != (3, 3) or rotation.strides != (8, 24) or rotation.flags.owndata
                or address(rotation) != base + i * stride
                or address(translation) != base + i * stride + 72
                or translation.strides != (8,)):
            return None
    view = PlacementView(data, base, n, stride)
    # Read back after a computation at a configuration away from the neutral one.
    v = 0.1 * np.sin(np.arange(model.nv) + 1.0)
    pin.framesForwardKinematics(model, data, pin.integrate(model, pin.neutral(model), v))
    expected = np.array([oMf[i].homogeneous for i in range(n)])
    if not np.array_equal(ext.gather_placements(view, np.arange(n, dtype=np.int64)), expected):
        return None
    return view


# -- loading ------------------------------------------------------------------------------------


def _erd_share_dir() -> Path | None:
    try:
        import example_robot_data as erd
    except ImportError:  # pragma: no cover - dependency of the package
        return None
    return Path(erd.getModelPath(os.path.join("talos_data", "robots", "talos_reduced.urdf"))).parent


def _package_dirs(urdf: Path) -> list[str]:
    dirs = [str(urdf.parent), str(urdf.parent.parent)]
    share = _erd_share_dir()
    if share is not None:
        dirs.append(str(share))
    return dirs


def _build_from_urdf(path: Path, floating_base: bool) -> pin.Model:
    if not path.is_file():
        raise RobotLoadError(str(path), "not a file" if path.exists() else "no such file")
    try:
        if floating_base:
            return pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        return pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotLoadError(str(path), f"the URDF does not parse ({exc})") from exc


def _reference_q(model: pin.Model) -> np.ndarray | None:
    configs = model.referenceConfigurations  # no .keys() in Pinocchio 4: iterate entries
    if "half_sitting" in configs:
        return np.array(configs["half_sitting"])
    for entry in configs:
        return np.array(entry.data())
    return None


def _shipped_q0(model: pin.Model, spec: ShippedModel) -> np.ndarray:
    q = pin.neutral(model)
    for joint, angle in spec.reference_joints:
        if model.existJointName(joint):
            q[model.joints[model.getJointId(joint)].idx_q] = angle
    if spec.ground_frames and model.joints[1].shortname() == "JointModelFreeFlyer":
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        heights = [
            data.oMf[model.getFrameId(f)].translation[2]
            for f in spec.ground_frames
            if model.existFrame(f)
        ]
        if heights:
            q[2] -= min(heights)
    return q


def known_robot_names() -> list[str]:
    """Names accepted by :func:`load_robot` besides URDF paths."""
    names = list(SHIPPED_MODELS)
    try:
        import example_robot_data as erd

        names += list(erd.ROBOTS)
    except ImportError:  # pragma: no cover
        pass
    return names


def load_robot(name_or_path: str | os.PathLike[str], *, floating_base: bool | None = None) -> Robot:
    """Load a robot model.

    Args:
        name_or_path: a URDF file path; the name of a model shipped in ``models/``
            (``"chain15"``, ``"human22"``, or ``"chainN"`` for a generated chain of N revolute
            joints); or an example-robot-data name (``"talos"``, ``"g1"``, ``"romeo"``, ...).
        floating_base: add a free-flyer root joint. ``None`` keeps the model's own default
            (example-robot-data's choice, the shipped model's, fixed for a bare URDF path).

    Returns:
        The :class:`Robot`, with ``q0`` set to the model's reference posture (``half_sitting``
        when the SRDF has one), else the neutral configuration.

    Raises:
        RobotLoadError: unknown name, missing file, or a URDF that does not parse.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise RobotLoadError(repr(name_or_path), "expected a robot name or a URDF path")
    key = os.fspath(name_or_path)
    if not isinstance(key, str):  # a bytes path
        key = os.fsdecode(key)
    if key in SHIPPED_MODELS:
        spec = SHIPPED_MODELS[key]
        fb = spec.floating_base if floating_base is None else floating_base
        model = _build_from_urdf(MODELS_DIR / spec.filename, fb)
        return Robot(
            model, _shipped_q0(model, spec), name=key, source=str(MODELS_DIR / spec.filename)
        )
    if key.startswith("chain") and key[5:].isdigit():
        from smoothik.models import chain_urdf

        n = int(key[5:])
        if n < 1:
            raise RobotLoadError(key, "a chain needs at least one joint")
        xml = chain_urdf(n)
        model = (
            pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
            if floating_base
            else pin.buildModelFromXML(xml)
        )
        return Robot(model, None, name=key, source="generated")
    if key.endswith((".urdf", ".xml")) or os.sep in key:
        path = Path(key).expanduser()
        model = _build_from_urdf(path, bool(floating_base))
        return Robot(model, _reference_q(model), name=path.stem, source=str(path))
    return _load_example_robot_data(key, floating_base)


def _load_example_robot_data(name: str, floating_base: bool | None) -> Robot:
    try:
        import example_robot_data as erd
    except ImportError as exc:  # pragma: no cover
        raise RobotLoadError(name, "example-robot-data-loaders is not installed") from exc
    loader = erd.ROBOTS.get(name)
    if loader is None:
        raise RobotLoadError(
            name,
            "not a URDF path, a shipped model nor an example-robot-data name",
            known_robot_names(),
        )
    if not loader.urdf_filename:
        raise RobotLoadError(name, "only URDF-based example-robot-data models are supported")
    rel = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    root = loader.model_path or erd.getModelPath(rel)
    urdf = Path(root) / rel
    fb = loader.free_flyer if floating_base is None else floating_base
    model = _build_from_urdf(urdf, fb)
    if loader.srdf_filename:
        srdf = Path(root) / loader.path / loader.srdf_subpath / loader.srdf_filename
        # Without a reference posture, q0 falls back to neutral.
        with contextlib.suppress(RuntimeError, ValueError):
            pin.loadReferenceConfigurations(model, str(srdf), False)
    return Robot(model, _reference_q(model), name=name, source=str(urdf))


__all__ = ["Kinematics", "Robot", "load_robot", "known_robot_names", "MODELS_DIR"]
