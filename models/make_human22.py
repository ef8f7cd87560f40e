#!/usr/bin/env python3
"""Generate ``models/human22.urdf``: an adult man, 1.75 m and 75 kg, for the "pick a book" case
study (a person stands with heels and back against a wall and tries to pick a book on the floor).

Run ``python models/make_human22.py [output.urdf]``; without an argument it rewrites
``models/human22.urdf`` next to this script.  The URDF is this script's committed output and a
test checks that the two agree byte for byte, so edit the tables here, never the URDF.

Sources (every number below is either taken from one of these or listed as an assumption):

* [W41]  D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley 2009,
  Table 4.1 (Dempster 1955 cadaver data via Winter): segment mass as a fraction of body mass,
  centre-of-mass position as a fraction of segment length from the proximal end, radius of
  gyration about the centre of mass as a fraction of segment length.  The table gives ONE radius
  of gyration per segment, for rotation in the sagittal plane (about the medio-lateral axis).
* [WF41] Same book, Fig. 4.1 (after Drillis & Contini 1966): segment lengths and landmark heights
  as fractions of body height H.
* [ROM]  American Academy of Orthopaedic Surgeons, *Joint Motion: Method of Measuring and
  Recording* (1965) / Greene & Heckman, *The Clinical Measurement of Joint Motion*, AAOS 1994;
  cross-checked with Soucie et al., Haemophilia 17 (2011) 500-507 (healthy adult males) and
  Kapandji, *The Physiology of the Joints* (cervical spine).

Inertia: the table's radius of gyration fixes the medio-lateral (sagittal-plane) moment; the
other two principal moments keep the proportions of a homogeneous solid of the segment's shape
(cylinder for the limbs, box for the foot, sphere for the head).  Pelvis and thorax+abdomen have
no radius of gyration in [W41]: they are homogeneous solids (ellipsoid, elliptic cylinder).  A
scaled solid's tensor stays physically consistent (triangle inequalities hold).

Frames and conventions: x forward, y left, z up.  Every link frame, fixed frame and joint axis is
aligned with the world axes in the standing posture q = 0.  Joint signs, all chosen so that the
same positive value is the same anatomical motion on both sides (the model is mirror-symmetric):

* ``*_hip_flexion``      axis -y: positive flexes the thigh forward (knee moves forward).
* ``*_hip_adduction``    left -x, right +x: positive moves the knee toward the midline.
* ``*_knee_flexion``     axis +y: positive bends the knee (the shank swings backwards).
* ``*_ankle_flexion``    axis -y: positive is dorsiflexion (toes up).
* ``lumbar_flexion``     axis +y at L5/S1: positive bends the trunk forward.
* ``neck_flexion``       axis +y at C7/T1: positive bends the head forward.
* ``*_shoulder_flexion`` axis -y: positive raises the arm forward (180 deg = overhead).
* ``*_shoulder_abduction`` left +x, right -x: positive moves the arm away from the body.
* ``*_elbow_flexion``    axis -y: positive bends the elbow (the hand comes forward and up).

Hip and shoulder are flexion-then-ab/adduction Euler chains (massless intermediate links
``*_hip_flexion_link`` / ``*_shoulder_flexion_link``), as in the ISB hip convention.

Standing posture (all 16 joints at 0): upright, arms hanging, feet flat, heels, buttocks and
shoulder blades on one vertical plane (the wall) 0.05 m behind the ankles.  The legs lean 3.4 deg
forward (hips 0.05 m in front of the ankles, as in quiet standing), so q = 0 is 3.4 deg of
anatomical hip flexion and ankle dorsiflexion; the joint limits are the anatomical ranges shifted
by that offset.  The pelvis frame is the midpoint of the hip joint centres.  With the soles on
z = 0::

    STANDING_PELVIS_HEIGHT_M = 0.9275
    q_standing = [0, 0, 0.9275, 0, 0, 0, 1] + [0.0] * 16
    # then, world frame: soles x = -0.05, heels x = -0.10, toes x = +0.166, so the wall is the
    # plane x = -0.10 (minus a small clearance).

Relaxed, "half-sitting-like" posture: hip_flexion 0.1, knee_flexion 0.2, ankle_flexion 0.1 rad
on both legs, every other joint 0.  The pelvis stays level (0.1 - 0.2 + 0.1 = 0) and, for the
soles to stay where they were at q_standing, its free-flyer position becomes
(x, y, z) = (-0.0012, 0, 0.9233), i.e. ``q_relaxed[:7] = [-0.0012, 0, 0.9233, 0, 0, 0, 1]``.
(With x = 0, as smoothik's loader does it, the soles simply move 1.2 mm forward.)  The exact
values are printed by this script and written in the URDF header.

Known simplifications: no wrist, no hip/shoulder axial rotation, no spine lateral bending or
twist; one lumbar joint carries the whole trunk; the forearm and hand are one rigid body.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

Vec3 = tuple[float, float, float]

# ---------------------------------------------------------------------------------------------
# Subject
# ---------------------------------------------------------------------------------------------
BODY_HEIGHT_M = 1.75
BODY_MASS_KG = 75.0
H = BODY_HEIGHT_M


# ---------------------------------------------------------------------------------------------
# Table [W41]: Winter 2009, Table 4.1 (Dempster 1955).
# mass: fraction of body mass; com: CoM position from the PROXIMAL end as a fraction of the
# segment length; rg: radius of gyration about the CoM (sagittal plane) as a fraction of the
# segment length, None where the table gives none.  ``ends`` is the table's segment definition.
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SegmentRow:
    mass: float
    com: float
    rg: float | None
    ends: str


WINTER_TABLE_4_1: dict[str, SegmentRow] = {
    "foot": SegmentRow(0.0145, 0.500, 0.475, "lateral malleolus -> head of metatarsal II"),
    "shank": SegmentRow(0.0465, 0.433, 0.302, "femoral condyles -> medial malleolus"),
    "thigh": SegmentRow(0.100, 0.433, 0.323, "greater trochanter -> femoral condyles"),
    "pelvis": SegmentRow(0.142, 0.105, None, "L4-L5 -> greater trochanter"),
    "thorax_abdomen": SegmentRow(0.355, 0.630, None, "C7-T1 -> L4-L5"),
    "head_neck": SegmentRow(0.081, 1.000, 0.495, "C7-T1 and 1st rib -> ear canal"),
    "upper_arm": SegmentRow(0.028, 0.436, 0.322, "glenohumeral axis -> elbow axis"),
    "forearm_hand": SegmentRow(0.022, 0.682, 0.468, "elbow axis -> ulnar styloid"),
}

# ---------------------------------------------------------------------------------------------
# Table [WF41]: Winter 2009, Fig. 4.1 (Drillis & Contini 1966), fractions of body height H.
# ---------------------------------------------------------------------------------------------
LANDMARK_HEIGHT_FRACTION: dict[str, float] = {
    "knee": 0.285,  # femoral condyles = knee joint centre
    "hip": 0.530,  # greater trochanter, taken as the hip joint centre height
    "shoulder": 0.818,  # glenohumeral joint (upper arm = 0.818 H - elbow 0.630 H ~ 0.186 H)
    "chin": 0.870,
    "eye": 0.936,
    "vertex": 1.000,  # top of the head
}
LENGTH_FRACTION: dict[str, float] = {
    "upper_arm": 0.186,  # shoulder -> elbow
    "forearm": 0.146,  # elbow -> wrist
    "hand": 0.108,  # wrist -> tip of the middle finger
    "foot_length": 0.152,  # heel -> toe tip
    "foot_width": 0.055,
    "hip_width": 0.191,  # bitrochanteric breadth
}

# ---------------------------------------------------------------------------------------------
# Assumptions (not in the tables above), with their reason.
# ---------------------------------------------------------------------------------------------
# Ankle joint centre = malleolar midpoint; [WF41]'s 0.039 H (0.068 m) is the lateral malleolus,
# the medial one is ~2 cm higher.
ANKLE_HEIGHT_M = 0.080
HEEL_BEHIND_ANKLE_M = 0.050  # back of the heel behind the ankle joint centre
MT2_FROM_HEEL_FRACTION = 0.725  # metatarsal heads ("ball girth") at ~72.5 % of foot length
MT2_HEIGHT_M = 0.020  # centre of the metatarsal head above the sole
HIP_HALF_WIDTH_M = 0.090  # hip joint centres: 0.36 x inter-ASIS distance (~0.25 m), Bell 1990
SHOULDER_HALF_WIDTH_M = 0.190  # glenohumeral centres: biacromial breadth ~0.41 m minus ~1 cm
NECK_JOINT_HEIGHT_FRACTION = 0.850  # C7/T1: between shoulder (0.818 H) and chin (0.870 H)
PELVIC_RADIUS_M = 0.110  # hip axis -> L5/S1 (sacral endplate centre), typical radiograph value
PELVIC_TILT_DEG = 12.0  # L5/S1 lies behind the hip axis by this angle (typical adult)
L5_HEIGHT_M = 0.035  # L5/S1 -> L4/L5 (one vertebra + disc), for the [W41] segment boundary
EAR_BELOW_EYE_M = 0.020  # ear canal below eye level (Frankfort plane: porion ~ orbitale)
CARRYING_ANGLE_DEG = 10.0  # elbow valgus: the forearm hangs slightly outwards (men 5-15 deg)
PALM_PAST_WRIST_M = 0.070  # palm centre (hand frame) beyond the wrist; ~ hand CoM

# Sagittal layout in the standing posture.  The wall is the plane through the back of the
# heels; a person standing against it touches it with heels, buttocks and shoulder blades.
# Distances IN FRONT OF that plane [m]:
IN_FRONT_OF_WALL_M: dict[str, float] = {
    "buttocks": 0.000,  # posterior surface of the pelvis touches the wall
    "hip": 0.100,  # hip joint centre: gluteal soft tissue + bone behind it
    # lumbar lordosis leaves a small gap (lower_back frame); the rigid trunk's straight
    # L5/S1 -> C7/T1 line then passes ~6.5 cm in front of the lumbar surface
    "lumbar_skin": 0.015,
    "scapulae": 0.005,  # shoulder blades (upper back) touch the wall
    "neck_joint": 0.095,  # C7/T1 vertebral centre
    "shoulder": 0.100,  # glenohumeral centre, on the plumb line with the hip and the ear
    "ear": 0.100,  # ear canal (head-neck CoM in [W41])
    "head_centre": 0.110,  # centre of the cranium sphere: the occiput stays 1 cm off the wall
}

# Collision/visual primitive sizes [m] (URDF has no capsule that all parsers read: Pinocchio 4's
# URDF parser rejects <capsule>, so capsules are cylinders with end spheres).
RADIUS_M: dict[str, float] = {
    "thigh": 0.070,
    "knee": 0.055,
    "shank": 0.050,
    "ankle": 0.045,
    "trunk": 0.095,  # half depth of the trunk ("stadium" cross-section)
    "neck": 0.055,
    "head": 0.100,
    "jaw": 0.055,
    "upper_arm": 0.045,
    "forearm": 0.040,
    "hand": 0.035,
}
TRUNK_HALF_WIDTH_M = 0.135  # leaves 1 cm between the trunk and the hanging arms
FOOT_BOX_HEIGHT_M = 0.060
HAND_LENGTH_IN_COLLISION_M = 0.150  # wrist -> curled finger tips
THORAX_BOTTOM_HEIGHT_M = 1.220  # abdomen / thorax boundary of the trunk geometry (~ T12)
UPPER_BACK_HEIGHT_M = 1.370  # between the shoulder blades (~ T4-T5)
LOWER_BACK_HEIGHT_M = 1.100  # lumbar region (~ L3)

# ---------------------------------------------------------------------------------------------
# Ranges of motion [deg], ANATOMICAL angles (0 = anatomical position), and sources.
# The knee and the elbow get a 2 deg extension margin so that the straight-limb posture q = 0 is
# strictly inside the bounds (barrier / interior-point solvers need that); neither hyperextends.
# ---------------------------------------------------------------------------------------------
ROM_DEG: dict[str, tuple[float, float, str]] = {
    "hip_flexion": (-20.0, 120.0, "AAOS: flexion 120, extension 20-30"),
    "hip_adduction": (-45.0, 25.0, "AAOS: abduction 45 (negative), adduction 25-30"),
    "knee_flexion": (-2.0, 140.0, "AAOS 0-135, Soucie 2011 ~140; no hyperextension"),
    "ankle_flexion": (-50.0, 20.0, "AAOS: plantarflexion 50 (negative), dorsiflexion 20"),
    "lumbar_flexion": (-25.0, 80.0, "AAOS thoracolumbar: flexion 80, extension 25"),
    "neck_flexion": (-60.0, 60.0, "Kapandji / AAOS cervical flexion-extension"),
    "shoulder_flexion": (-50.0, 180.0, "AAOS: flexion 180, extension 50-60"),
    "shoulder_abduction": (-10.0, 180.0, "AAOS: abduction 180, ~10 adduction across the body"),
    "elbow_flexion": (-2.0, 145.0, "AAOS 0-150, Soucie 2011 ~145"),
}
# Peak voluntary joint torque of an adult man, rounded [N m]; the IK does not use them.
EFFORT_NM: dict[str, float] = {
    "hip_flexion": 200.0,
    "hip_adduction": 150.0,
    "knee_flexion": 200.0,
    "ankle_flexion": 150.0,
    "lumbar_flexion": 200.0,
    "neck_flexion": 50.0,
    "shoulder_flexion": 80.0,
    "shoulder_abduction": 80.0,
    "elbow_flexion": 70.0,
}
VELOCITY_RAD_S = 6.0  # ~340 deg/s, fast voluntary movement
# What a positive angle does (written next to each joint in the URDF).
POSITIVE_MEANS: dict[str, str] = {
    "hip_flexion": "positive = flexion, the thigh swings forward",
    "hip_adduction": "positive = adduction, the knee moves toward the midline",
    "knee_flexion": "positive = flexion, the shank swings backwards",
    "ankle_flexion": "positive = dorsiflexion, toes up",
    "lumbar_flexion": "positive = flexion, the trunk bends forward",
    "neck_flexion": "positive = flexion, the head bends forward",
    "shoulder_flexion": "positive = flexion, the arm rises forward",
    "shoulder_abduction": "positive = abduction, the arm moves away from the body",
    "elbow_flexion": "positive = flexion, the hand comes forward and up",
}

RELAXED_JOINTS_RAD: dict[str, float] = {
    "hip_flexion": 0.1,
    "knee_flexion": 0.2,
    "ankle_flexion": 0.1,
}

MATERIALS: dict[str, tuple[float, float, float, float]] = {
    "skin": (0.92, 0.76, 0.65, 1.0),
    "skin_shade": (0.80, 0.62, 0.50, 1.0),
}

SIDES: dict[str, float] = {"left": 1.0, "right": -1.0}  # sign of y


# ---------------------------------------------------------------------------------------------
# Standing-posture landmarks (world frame: x = 0 at the ankles, z = 0 on the ground)
# ---------------------------------------------------------------------------------------------
WALL_X = -HEEL_BEHIND_ANKLE_M
#: Height of the pelvis frame (midpoint of the hip joint centres) above the soles at q = 0.
STANDING_PELVIS_HEIGHT_M: float = round(LANDMARK_HEIGHT_FRACTION["hip"] * H, 6)


def _p(x: float, y: float, z: float) -> np.ndarray:
    return np.array([x, y, z], dtype=float)


def _wall(name: str) -> float:
    """x of a landmark given its distance in front of the wall plane."""
    return WALL_X + IN_FRONT_OF_WALL_M[name]


def standing_landmarks() -> dict[str, np.ndarray]:
    """Joint centres and other landmarks in the standing posture, world frame [m]."""
    lm: dict[str, np.ndarray] = {}
    hip_x = _wall("hip")
    ankle_z, knee_z, hip_z = (
        ANKLE_HEIGHT_M,
        LANDMARK_HEIGHT_FRACTION["knee"] * H,
        STANDING_PELVIS_HEIGHT_M,
    )
    foot_length = LENGTH_FRACTION["foot_length"] * H
    for side, s in SIDES.items():
        y = s * HIP_HALF_WIDTH_M
        lm[f"{side}_ankle"] = _p(0.0, y, ankle_z)
        lm[f"{side}_hip"] = _p(hip_x, y, hip_z)
        # straight leg: the knee is on the ankle-hip line
        lm[f"{side}_knee"] = _p(hip_x * (knee_z - ankle_z) / (hip_z - ankle_z), y, knee_z)
        lm[f"{side}_sole"] = _p(0.0, y, 0.0)
        lm[f"{side}_heel"] = _p(-HEEL_BEHIND_ANKLE_M, y, 0.0)
        lm[f"{side}_toe"] = _p(foot_length - HEEL_BEHIND_ANKLE_M, y, 0.0)
        lm[f"{side}_mt2"] = _p(
            MT2_FROM_HEEL_FRACTION * foot_length - HEEL_BEHIND_ANKLE_M, y, MT2_HEIGHT_M
        )
    lm["mid_hip"] = _p(hip_x, 0.0, hip_z)
    tilt = math.radians(PELVIC_TILT_DEG)
    lm["l5s1"] = lm["mid_hip"] + PELVIC_RADIUS_M * _p(-math.sin(tilt), 0.0, math.cos(tilt))
    lm["c7t1"] = _p(_wall("neck_joint"), 0.0, NECK_JOINT_HEIGHT_FRACTION * H)
    spine = (lm["c7t1"] - lm["l5s1"]) / np.linalg.norm(lm["c7t1"] - lm["l5s1"])
    lm["l4l5"] = lm["l5s1"] + L5_HEIGHT_M * spine
    lm["ear"] = _p(_wall("ear"), 0.0, LANDMARK_HEIGHT_FRACTION["eye"] * H - EAR_BELOW_EYE_M)
    head_z = LANDMARK_HEIGHT_FRACTION["vertex"] * H - RADIUS_M["head"]
    lm["head"] = _p(_wall("head_centre"), 0.0, head_z)
    carry = math.radians(CARRYING_ANGLE_DEG)
    for side, s in SIDES.items():
        shoulder = _p(
            _wall("shoulder"), s * SHOULDER_HALF_WIDTH_M, LANDMARK_HEIGHT_FRACTION["shoulder"] * H
        )
        elbow = shoulder + _p(0.0, 0.0, -LENGTH_FRACTION["upper_arm"] * H)
        forearm_dir = _p(0.0, s * math.sin(carry), -math.cos(carry))
        lm[f"{side}_shoulder"] = shoulder
        lm[f"{side}_elbow"] = elbow
        lm[f"{side}_wrist"] = elbow + LENGTH_FRACTION["forearm"] * H * forearm_dir
        lm[f"{side}_hand"] = lm[f"{side}_wrist"] + PALM_PAST_WRIST_M * forearm_dir
    return lm


# ---------------------------------------------------------------------------------------------
# Small data model of the URDF.  Everything is built in WORLD coordinates of the standing
# posture (all link frames are world-aligned at q = 0) and converted to link frames on the way.
# ---------------------------------------------------------------------------------------------
@dataclass
class Shape:
    kind: str  # "sphere" | "cylinder" | "box"
    size: tuple[float, ...]  # (radius,) | (radius, length) | (lx, ly, lz)
    xyz: np.ndarray  # centre
    rpy: Vec3 = (0.0, 0.0, 0.0)
    material: str = "skin"


@dataclass
class Inertial:
    mass: float
    com: np.ndarray
    rpy: Vec3  # orientation of the principal axes
    moments: Vec3  # principal moments about the CoM [kg m^2]


@dataclass
class Link:
    name: str
    comment: str = ""
    inertial: Inertial | None = None
    shapes: list[Shape] = field(default_factory=list)


@dataclass
class Joint:
    name: str
    kind: str  # "revolute" | "fixed"
    parent: str
    child: str
    xyz: np.ndarray  # child origin in the parent frame
    axis: Vec3 | None = None
    limits: tuple[float, float, float, float] | None = None  # lower, upper, effort, velocity
    comment: str = ""


@dataclass
class Body:
    """The links and joints built so far, and each link's origin (world, q = 0)."""

    links: dict[str, Link] = field(default_factory=dict)
    joints: list[Joint] = field(default_factory=list)
    origin: dict[str, np.ndarray] = field(default_factory=dict)

    def add_link(self, name: str, at: np.ndarray, comment: str = "") -> Link:
        self.links[name] = Link(name, comment)
        self.origin[name] = at
        return self.links[name]

    def local(self, link: str, world: np.ndarray) -> np.ndarray:
        return world - self.origin[link]

    def revolute(
        self,
        name: str,
        parent: str,
        child: str,
        at: np.ndarray,
        axis: Vec3,
        offset_deg: float = 0.0,
        link_comment: str = "",
    ) -> None:
        """Revolute joint ``name`` at world point ``at`` moving the new link ``child``.

        Limits: ROM_DEG minus ``offset_deg``, the anatomical angle of this joint at q = 0.
        """
        kind = name.removeprefix("left_").removeprefix("right_")
        lo, hi, source = ROM_DEG[kind]
        limits = (math.radians(lo - offset_deg), math.radians(hi - offset_deg))
        note = f"{POSITIVE_MEANS[kind]}; range {lo:g}..{hi:g} deg ({source})"
        if offset_deg:
            note += f", minus the {offset_deg:.1f} deg this joint has at q = 0"
        self.add_link(child, at, link_comment)
        self.joints.append(
            Joint(
                name,
                "revolute",
                parent,
                child,
                self.local(parent, at),
                axis,
                (*limits, EFFORT_NM[kind], VELOCITY_RAD_S),
                note,
            )
        )

    def frame(self, name: str, parent: str, at: np.ndarray, comment: str) -> None:
        """A named frame: a link without inertia, fixed to ``parent`` at world point ``at``."""
        self.add_link(name, at)
        xyz = self.local(parent, at)
        self.joints.append(Joint(f"{name}_joint", "fixed", parent, name, xyz, comment=comment))

    def attach(self, link: str, shapes: list[Shape]) -> None:
        """Add visual/collision primitives given in world coordinates."""
        for shape in shapes:
            self.links[link].shapes.append(replace(shape, xyz=self.local(link, shape.xyz)))

    def set_inertial(
        self,
        link: str,
        segment: str,
        proximal: np.ndarray,
        distal: np.ndarray,
        shape: tuple[str, tuple[float, ...]],
        rpy: Vec3 = (0.0, 0.0, 0.0),
    ) -> None:
        """Inertial of the [W41] ``segment`` whose table end points are ``proximal``/``distal``.

        Mass and CoM come from the table; the table's radius of gyration (times the segment
        length) sets the moment about the principal y axis (medio-lateral), the homogeneous
        solid ``shape`` the ratios of the two others (or all three when the table has none).
        """
        row = WINTER_TABLE_4_1[segment]
        mass = row.mass * BODY_MASS_KG
        com = proximal + row.com * (distal - proximal)
        unit = solid_moments(*shape)
        if row.rg is not None:
            rg = row.rg * float(np.linalg.norm(distal - proximal))
            unit = unit * (rg * rg / unit[1])
        moments = (float(mass * unit[0]), float(mass * unit[1]), float(mass * unit[2]))
        self.links[link].inertial = Inertial(mass, self.local(link, com), rpy, moments)


# ---------------------------------------------------------------------------------------------
# Geometry helpers
# ---------------------------------------------------------------------------------------------
def axis_rpy(direction: np.ndarray) -> Vec3:
    """URDF rpy of a frame whose z axis is ``direction`` (yaw = 0)."""
    d = direction / np.linalg.norm(direction)
    return (-math.asin(d[1]), math.atan2(d[0], d[2]), 0.0)


def cylinder(a: np.ndarray, b: np.ndarray, radius: float) -> Shape:
    axis = b - a if b[2] >= a[2] else a - b  # (a cylinder is symmetric: keep its z axis up)
    return Shape("cylinder", (radius, float(np.linalg.norm(b - a))), (a + b) / 2, axis_rpy(axis))


def sphere(centre: np.ndarray, radius: float, material: str = "skin_shade") -> Shape:
    return Shape("sphere", (radius,), centre, material=material)


def capsule(a: np.ndarray, b: np.ndarray, radius: float) -> list[Shape]:
    """Cylinder with end spheres (URDF has no capsule that every parser reads)."""
    return [cylinder(a, b, radius), sphere(a, radius), sphere(b, radius)]


def stadium(centre: np.ndarray, half_depth: float, half_width: float, height: float) -> list[Shape]:
    """Vertical prism with a stadium cross-section (box + two cylinders): a trunk piece."""
    dy = half_width - half_depth
    ends = [centre + _p(0.0, s * dy, 0.0) for s in (1.0, -1.0)]
    half = _p(0.0, 0.0, height / 2)
    return [Shape("box", (2 * half_depth, 2 * dy, height), centre)] + [
        cylinder(c - half, c + half, half_depth) for c in ends
    ]


def solid_moments(kind: str, dims: tuple[float, ...]) -> np.ndarray:
    """Principal moments per unit mass of a homogeneous solid, z = long axis."""
    if kind == "cylinder":  # radius, length
        r, length = dims
        transverse = (3 * r * r + length * length) / 12
        return np.array([transverse, transverse, r * r / 2])
    if kind == "box":  # lx, ly, lz
        lx, ly, lz = dims
        return np.array([ly * ly + lz * lz, lx * lx + lz * lz, lx * lx + ly * ly]) / 12
    if kind == "ellipsoid":  # semi-axes a, b, c
        a, b, c = dims
        return np.array([b * b + c * c, a * a + c * c, a * a + b * b]) / 5
    if kind == "elliptic_cylinder":  # semi-axes a, b, length
        a, b, length = dims
        return np.array([b * b / 4, a * a / 4, (a * a + b * b) / 4]) + np.array(
            [length * length / 12, length * length / 12, 0.0]
        )
    if kind == "sphere":  # radius
        return np.full(3, 0.4 * dims[0] ** 2)
    raise ValueError(f"unknown solid {kind!r}")


def limb(
    body: Body,
    link: str,
    segment: str,
    proximal: np.ndarray,
    distal: np.ndarray,
    radius: float,
    end_sphere: float,
) -> None:
    """A limb segment: cylinder between two joint centres, a sphere at the distal joint,
    inertia with the proportions of a solid cylinder."""
    body.attach(link, [cylinder(proximal, distal, radius), sphere(distal, end_sphere)])
    length = float(np.linalg.norm(distal - proximal))
    body.set_inertial(
        link, segment, proximal, distal, ("cylinder", (radius, length)), axis_rpy(proximal - distal)
    )


# ---------------------------------------------------------------------------------------------
# Segment chains
# ---------------------------------------------------------------------------------------------
Y_AXIS: Vec3 = (0.0, 1.0, 0.0)
MINUS_Y_AXIS: Vec3 = (0.0, -1.0, 0.0)


def build_pelvis(body: Body, lm: dict[str, np.ndarray]) -> None:
    """Root link ``pelvis``, origin at the midpoint of the hip joint centres: a capsule across
    the hips whose back touches the wall and whose ends reach the trochanters."""
    body.add_link("pelvis", lm["mid_hip"], "[W41] pelvis: L4-L5 -> greater trochanters")
    r = IN_FRONT_OF_WALL_M["hip"] - IN_FRONT_OF_WALL_M["buttocks"]  # the back touches the wall
    half = LENGTH_FRACTION["hip_width"] * H / 2 - r
    centre = lm["mid_hip"] + _p(0.0, 0.0, 0.03)
    body.attach("pelvis", capsule(centre + _p(0.0, half, 0.0), centre - _p(0.0, half, 0.0), r))
    body.set_inertial(
        "pelvis", "pelvis", lm["l4l5"], lm["mid_hip"], ("ellipsoid", (r, half + r, r))
    )


def build_leg(body: Body, lm: dict[str, np.ndarray], side: str) -> None:
    """Hip (flexion, then adduction), knee, ankle; frames heel, toe, sole."""
    hip, knee, ankle, mt2, heel, toe, sole = (
        lm[f"{side}_{k}"] for k in ("hip", "knee", "ankle", "mt2", "heel", "toe", "sole")
    )
    lean = math.degrees(math.atan2(hip[0] - ankle[0], hip[2] - ankle[2]))  # legs lean forward
    adduction_axis: Vec3 = (-SIDES[side], 0.0, 0.0)  # left: -x, right: +x
    thigh, shank, foot = f"{side}_thigh", f"{side}_shank", f"{side}_foot"
    between = f"{side}_hip_flexion_link"
    body.revolute(
        f"{side}_hip_flexion",
        "pelvis",
        between,
        hip,
        MINUS_Y_AXIS,
        lean,
        link_comment="massless: between hip flexion and hip adduction",
    )
    body.revolute(f"{side}_hip_adduction", between, thigh, hip, adduction_axis)
    body.revolute(f"{side}_knee_flexion", thigh, shank, knee, Y_AXIS)
    body.revolute(f"{side}_ankle_flexion", shank, foot, ankle, MINUS_Y_AXIS, lean)

    limb(body, thigh, "thigh", hip, knee, RADIUS_M["thigh"], RADIUS_M["knee"])
    limb(body, shank, "shank", knee, ankle, RADIUS_M["shank"], RADIUS_M["ankle"])
    box = (float(toe[0] - heel[0]), LENGTH_FRACTION["foot_width"] * H, FOOT_BOX_HEIGHT_M)
    centre = _p((heel[0] + toe[0]) / 2, heel[1], FOOT_BOX_HEIGHT_M / 2)
    body.attach(foot, [Shape("box", box, centre)])
    body.set_inertial(foot, "foot", ankle, mt2, ("box", box))

    body.frame(f"{side}_heel", foot, heel, "back of the heel, on the ground")
    body.frame(f"{side}_toe", foot, toe, "front of the toes, on the ground")
    body.frame(f"{side}_sole", foot, sole, "on the ground under the ankle: the foot contact frame")


def build_trunk(body: Body, lm: dict[str, np.ndarray]) -> None:
    """Lumbar joint at L5/S1 carrying thorax + abdomen; frames torso, backs, shoulders."""
    body.revolute(
        "lumbar_flexion",
        "pelvis",
        "trunk",
        lm["l5s1"],
        Y_AXIS,
        link_comment="[W41] thorax + abdomen: C7-T1 -> L4-L5",
    )
    r, w = RADIUS_M["trunk"], TRUNK_HALF_WIDTH_M
    bottom, split, top = lm["l5s1"][2] + 0.015, THORAX_BOTTOM_HEIGHT_M, lm["c7t1"][2] - 0.02
    abdomen = _p(_wall("lumbar_skin") + r, 0.0, (bottom + split) / 2)
    thorax = _p(_wall("scapulae") + r, 0.0, (split + top) / 2)
    body.attach(
        "trunk", stadium(abdomen, r, w, split - bottom) + stadium(thorax, r, w, top - split)
    )
    shape = ("elliptic_cylinder", (r, w, top - bottom))
    body.set_inertial("trunk", "thorax_abdomen", lm["c7t1"], lm["l4l5"], shape)

    lower_back = _p(_wall("lumbar_skin"), 0.0, LOWER_BACK_HEIGHT_M)
    upper_back = _p(_wall("scapulae"), 0.0, UPPER_BACK_HEIGHT_M)
    body.frame("torso", "trunk", thorax, "centre of the thorax (~T6)")
    body.frame("lower_back", "trunk", lower_back, "back surface of the lumbar region (~L3)")
    body.frame("upper_back", "trunk", upper_back, "back surface between the shoulder blades")
    for side in SIDES:
        body.frame(f"{side}_shoulder", "trunk", lm[f"{side}_shoulder"], "glenohumeral centre")


def build_head(body: Body, lm: dict[str, np.ndarray]) -> None:
    """Neck joint at C7/T1 carrying head + neck; frames neck and head."""
    body.revolute(
        "neck_flexion",
        "trunk",
        "head_neck",
        lm["c7t1"],
        Y_AXIS,
        link_comment="[W41] head and neck: C7-T1 -> ear canal",
    )
    skull_base = lm["head"] + _p(-0.01, 0.0, -0.07)
    jaw = _p(lm["head"][0] + 0.035, 0.0, LANDMARK_HEIGHT_FRACTION["chin"] * H + RADIUS_M["jaw"])
    body.attach(
        "head_neck",
        [
            cylinder(lm["c7t1"], skull_base, RADIUS_M["neck"]),
            sphere(lm["head"], RADIUS_M["head"], "skin"),  # cranium; its top is the vertex
            sphere(jaw, RADIUS_M["jaw"], "skin"),  # face and jaw down to the chin
        ],
    )
    shape = ("sphere", (RADIUS_M["head"],))
    body.set_inertial("head_neck", "head_neck", lm["c7t1"], lm["ear"], shape)
    body.frame("neck", "head_neck", lm["c7t1"], "neck joint centre (C7/T1)")
    body.frame("head", "head_neck", lm["head"], "centre of the head (cranium sphere)")


def build_arm(body: Body, lm: dict[str, np.ndarray], side: str) -> None:
    """Shoulder (flexion, then abduction), elbow; forearm and hand are one body; frame hand."""
    shoulder, elbow, wrist, hand = (
        lm[f"{side}_{k}"] for k in ("shoulder", "elbow", "wrist", "hand")
    )
    abduction_axis: Vec3 = (SIDES[side], 0.0, 0.0)  # left: +x, right: -x
    upper, fore, between = f"{side}_upper_arm", f"{side}_forearm", f"{side}_shoulder_flexion_link"
    body.revolute(
        f"{side}_shoulder_flexion",
        "trunk",
        between,
        shoulder,
        MINUS_Y_AXIS,
        link_comment="massless: between shoulder flexion and shoulder abduction",
    )
    body.revolute(f"{side}_shoulder_abduction", between, upper, shoulder, abduction_axis)
    body.revolute(
        f"{side}_elbow_flexion",
        upper,
        fore,
        elbow,
        MINUS_Y_AXIS,
        link_comment="[W41] forearm and hand as one body",
    )

    limb(body, upper, "upper_arm", shoulder, elbow, RADIUS_M["upper_arm"], RADIUS_M["upper_arm"])
    body.attach(upper, [sphere(shoulder, RADIUS_M["upper_arm"])])
    down = (wrist - elbow) / np.linalg.norm(wrist - elbow)
    finger_tips = wrist + HAND_LENGTH_IN_COLLISION_M * down
    body.attach(fore, [cylinder(elbow, wrist, RADIUS_M["forearm"])])
    body.attach(fore, capsule(wrist, finger_tips, RADIUS_M["hand"]))
    whole = (LENGTH_FRACTION["forearm"] + LENGTH_FRACTION["hand"]) * H  # elbow -> finger tip
    shape = ("cylinder", (RADIUS_M["forearm"], whole))
    body.set_inertial(fore, "forearm_hand", elbow, wrist, shape, axis_rpy(-down))
    body.frame(f"{side}_hand", fore, hand, "centre of the palm")


def build_body() -> Body:
    lm = standing_landmarks()
    body = Body()
    build_pelvis(body, lm)
    for side in SIDES:
        build_leg(body, lm, side)
    build_trunk(body, lm)
    build_head(body, lm)
    for side in SIDES:
        build_arm(body, lm, side)
    return body


# ---------------------------------------------------------------------------------------------
# Postures
# ---------------------------------------------------------------------------------------------
def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def relaxed_pelvis_position() -> np.ndarray:
    """Free-flyer position of the pelvis in the relaxed posture, soles where q_standing has
    them (the standing pelvis is at (0, 0, STANDING_PELVIS_HEIGHT_M))."""
    lm = standing_landmarks()
    a, k, h = (RELAXED_JOINTS_RAD[j] for j in ("ankle_flexion", "knee_flexion", "hip_flexion"))
    assert abs(a - k + h) < 1e-12, "the relaxed posture must keep the pelvis level"
    ankle, knee, hip = lm["left_ankle"], lm["left_knee"], lm["left_hip"]
    # feet flat: the shank is rotated by +a about y (dorsiflexion), the thigh by a - k
    knee_r = ankle + _rot_y(a) @ (knee - ankle)
    hip_r = knee_r + _rot_y(a - k) @ (hip - knee)
    return _p(hip_r[0] - hip[0], 0.0, hip_r[2])


# ---------------------------------------------------------------------------------------------
# URDF output
# ---------------------------------------------------------------------------------------------
def _f(value: float, digits: int = 6) -> str:
    text = f"{value:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _v(values: np.ndarray | Vec3, digits: int = 6) -> str:
    return " ".join(_f(float(v), digits) for v in values)


def _geometry(shape: Shape) -> str:
    if shape.kind == "sphere":
        return f'<sphere radius="{_f(shape.size[0])}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{_f(shape.size[0])}" length="{_f(shape.size[1])}"/>'
    return f'<box size="{_v(shape.size)}"/>'


def _link_xml(link: Link) -> list[str]:
    if link.inertial is None and not link.shapes:
        return [f'  <link name="{link.name}"/>']
    out = [f"  <!-- {link.comment} -->"] if link.comment else []
    out.append(f'  <link name="{link.name}">')
    if link.inertial is not None:
        i = link.inertial
        ixx, iyy, izz = (_f(m, 8) for m in i.moments)
        out += [
            "    <inertial>",
            f'      <origin xyz="{_v(i.com)}" rpy="{_v(i.rpy)}"/>',
            f'      <mass value="{_f(i.mass)}"/>',
            f'      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>',
            "    </inertial>",
        ]
    for tag in ("visual", "collision"):
        for shape in link.shapes:
            out += [
                f"    <{tag}>",
                f'      <origin xyz="{_v(shape.xyz)}" rpy="{_v(shape.rpy)}"/>',
                f"      <geometry>{_geometry(shape)}</geometry>",
            ]
            if tag == "visual":
                out.append(f'      <material name="{shape.material}"/>')
            out.append(f"    </{tag}>")
    out.append("  </link>")
    return out


def _joint_xml(joint: Joint) -> list[str]:
    out = [f"  <!-- {joint.comment} -->"] if joint.comment else []
    out += [
        f'  <joint name="{joint.name}" type="{joint.kind}">',
        f'    <parent link="{joint.parent}"/>',
        f'    <child link="{joint.child}"/>',
        f'    <origin xyz="{_v(joint.xyz)}" rpy="0 0 0"/>',
    ]
    if joint.axis is not None and joint.limits is not None:
        lo, hi, effort, velocity = (_f(v) for v in joint.limits)
        out += [
            f'    <axis xyz="{_v(joint.axis)}"/>',
            f'    <limit lower="{lo}" upper="{hi}" effort="{effort}" velocity="{velocity}"/>',
        ]
    out.append("  </joint>")
    return out


def header_lines() -> list[str]:
    """The URDF's leading comment: provenance, standing and relaxed postures, the table."""
    relaxed = relaxed_pelvis_position()
    sole_x, wall_x = -_wall("hip"), WALL_X - _wall("hip")  # world x with the pelvis at x = 0
    rows = [
        f"    {name:15s} {r.mass:.4f} M  CoM {r.com:.3f} L  rg "
        + ("  -  " if r.rg is None else f"{r.rg:.3f}")
        + f" L  ({r.ends})"
        for name, r in WINTER_TABLE_4_1.items()
    ]
    return [
        "<!--",
        "  human22: adult man, 1.75 m, 75 kg. 16 revolute joints (+ free flyer from the loader).",
        "  GENERATED by models/make_human22.py from anthropometric tables: do not edit by hand.",
        "  x forward, y left, z up; every frame is world-aligned at q = 0 (upright standing).",
        "",
        f"  STANDING_PELVIS_HEIGHT_M = {_f(STANDING_PELVIS_HEIGHT_M)}",
        "    q_standing = [0, 0, STANDING_PELVIS_HEIGHT_M, 0, 0, 0, 1] + [0] * 16: soles on z = 0",
        f"    at x = {_f(sole_x)}; heels and buttocks on the wall plane x = {_f(wall_x)}.",
        "  Relaxed posture: hip_flexion 0.1, knee_flexion 0.2, ankle_flexion 0.1 rad, both legs;",
        f"    pelvis (x, y, z) = ({relaxed[0]:.4f}, 0, {relaxed[2]:.4f}), level; soles unmoved.",
        "",
        "  Segments: Winter 2009, Biomechanics and Motor Control of Human Movement, Table 4.1",
        "  (Dempster 1955); M = body mass, L = segment length, CoM from the proximal end:",
        *rows,
        "  Lengths, heights: Winter 2009 Fig. 4.1 (Drillis & Contini 1966), fractions of height.",
        "  Joint ranges: AAOS (Greene & Heckman 1994), Soucie et al. 2011, Kapandji.",
        "-->",
    ]


def urdf_text() -> str:
    body = build_body()
    lines = ['<?xml version="1.0"?>', *header_lines(), '<robot name="human22">']
    for name, rgba in MATERIALS.items():
        lines.append(f'  <material name="{name}"><color rgba="{_v(rgba, 3)}"/></material>')
    for link in body.links.values():
        lines += _link_xml(link)
    for joint in body.joints:
        lines += _joint_xml(joint)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write the URDF (default: models/human22.urdf) and print the standing/relaxed numbers."""
    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0]) if args else Path(__file__).resolve().parent / "human22.urdf"
    out.write_text(urdf_text())
    x, _, z = relaxed_pelvis_position()
    print(f"wrote {out}")
    print(f"STANDING_PELVIS_HEIGHT_M = {STANDING_PELVIS_HEIGHT_M}")
    print(f"relaxed posture: pelvis (x, y, z) = ({x:.4f}, 0, {z:.4f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
