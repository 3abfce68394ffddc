"""The vbdrake humanoid: an SDFormat robot close to HRP-2, generated here, committed in models/.

HRP-2 (the thesis's robot) is about 1.54 m tall and 58 kg; standing in its half-sitting posture
(hip pitch -26 deg, knee 50 deg, ankle pitch -24 deg) its CoM is about 0.814 m high
(WalkingParameters.com_height). This module writes a robot of that size and mass from simple
shapes (boxes, cylinders, spheres), so that nothing is downloaded:

- ``pelvis``: the floating base.
- Legs, per side (``left_`` / ``right_``), from the pelvis down: ``hip_yaw`` (z), ``hip_roll``
  (x), ``hip_pitch`` (y), ``knee`` (y), ``ankle_pitch`` (y), ``ankle_roll`` (x); links
  ``*_hip_yaw_link``, ``*_hip_roll_link``, ``*_thigh``, ``*_shank``, ``*_ankle_link``,
  ``*_foot``. The sole frames ``left_sole`` / ``right_sole`` sit at the sole centre, axes
  aligned with the foot (x forward, z up); the sole is the FootGeometry rectangle, and each foot
  touches the ground through four small collision spheres whose lowest points are the sole
  corners (REFERENCE.md §5: 8 sole-corner contacts).
- Waist: ``waist_yaw`` then ``waist_pitch`` (HRP-2's CHEST_JOINT0/1), links ``waist_link``,
  ``chest``.
- Neck: ``neck_pan`` (z) then ``neck_tilt`` (y), links ``neck_link``, ``head``. The head carries
  the stereo pair: frames ``left_camera`` and ``right_camera``, CAMERA_BASELINE apart along the
  head's y axis, in Drake's camera convention (+z the optical axis, +x right in the image, +y
  down in the image), looking forward along the head's x axis and pitched down by
  CAMERA_PITCH = p. In the head frame H (x forward, y left, z up) the optical axis z_C is
  (cos p, 0, -sin p), the image x axis x_C is (0, -1, 0) (the robot's right) and the image y
  axis y_C is (-sin p, 0, -cos p); R_HC = [x_C y_C z_C] (:func:`camera_rotation_in_head`).
  With the neck at zero and the trunk upright the head frame is level, so in the nominal
  posture both cameras look forward and 32 deg down.
- Arms, per side: ``shoulder_pitch`` (y), ``shoulder_roll`` (x), ``elbow`` (y); links
  ``*_shoulder_link``, ``*_upper_arm``, ``*_forearm`` (the hand is part of the forearm).

All link frames are aligned with the pelvis when every joint is at zero (the robot stands
straight, arms down). Joint signs follow HRP-2: a negative hip pitch swings the thigh forward, a
positive knee bends the knee, a negative ankle pitch brings the toes up.

Every joint has position, velocity and effort limits; Drake's SDFormat parser makes a
JointActuator for every joint unless its ``<effort>`` limit is 0 (checked on pydrake 1.51.1: a
positive effort becomes the actuator's effort_limit, a missing or negative one an unlimited
actuator); every joint here has a positive effort limit. The joints also carry
``drake:rotor_inertia`` and ``drake:gear_ratio``: the reflected inertia of a geared actuator
(HRP-2 has harmonic drives with ratios of the order of 100), 0.256 kg m^2 for legs and trunk,
0.1 kg m^2 for neck and arms, which also keeps light distal links well conditioned at 1 ms.

Run ``python -m vbdrake.control.humanoid_model`` to rewrite ``models/humanoid/vbdrake_humanoid.sdf``
from the current FootGeometry; a test checks that the committed file equals the generator's
output, so FootGeometry stays the one place for the foot's size.
"""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
from pydrake.geometry import HalfSpace
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction

from vbdrake import resources
from vbdrake.parameters import CameraParameters, FootGeometry

MODEL_NAME = "vbdrake_humanoid"
PACKAGE_NAME = "vbdrake_models"
MODELS_DIR = resources.models_dir()  # the root of package://vbdrake_models
SDF_RELATIVE_PATH = "humanoid/vbdrake_humanoid.sdf"
SDF_PATH = MODELS_DIR / SDF_RELATIVE_PATH
SDF_URL = f"package://{PACKAGE_NAME}/{SDF_RELATIVE_PATH}"

# Bodies and frames the controller and the vision code use (names in the model instance).
PELVIS = "pelvis"
CHEST = "chest"
HEAD = "head"
LEFT_FOOT = "left_foot"
RIGHT_FOOT = "right_foot"
LEFT_SOLE = "left_sole"  # frame at the sole centre of the left foot, z up
RIGHT_SOLE = "right_sole"
LEFT_CAMERA = "left_camera"  # Drake camera convention: +z optical axis, +x right, +y down
RIGHT_CAMERA = "right_camera"
FOOT_BODIES = {"left": LEFT_FOOT, "right": RIGHT_FOOT}
SOLE_FRAMES = {"left": LEFT_SOLE, "right": RIGHT_SOLE}
SIDES = ("left", "right")

# Stereo pair on the head.
CAMERA_BASELINE = CameraParameters().baseline  # m between the two optical centres
CAMERA_PITCH = CameraParameters().pitch  # optical axis below the head's horizontal
CAMERA_POSITION = (0.10, 0.0, 0.08)  # m, midpoint of the pair in the head frame

# Leg and body dimensions (m).
ANKLE_HEIGHT = 0.105  # ankle roll axis above the sole (HRP-2)
THIGH_LENGTH = 0.30  # hip pitch axis to knee axis
SHANK_LENGTH = 0.30  # knee axis to ankle pitch axis
HIP_YAW_OFFSET = 0.04  # hip yaw joint below the pelvis origin
HIP_ROLL_OFFSET = 0.06  # hip roll/pitch axes below the hip yaw joint
WAIST_HEIGHT = 0.12  # waist joints above the pelvis origin
SHOULDER_POSITION = (0.0, 0.22, 0.33)  # left shoulder in the chest frame
NECK_HEIGHT = 0.40  # neck pan joint above the chest origin
NECK_TILT_OFFSET = 0.05  # neck tilt axis above the pan joint
UPPER_ARM_LENGTH = 0.25
FOREARM_LENGTH = 0.30  # elbow to the end of the hand
SOLE_CONTACT_RADIUS = 0.005  # radius of the four sole-corner collision spheres
FOOT_SHELL = "foot_shell"  # collision name of the foot's volume above the sole
FOOT_SHELL_CLEARANCE = 0.012  # m between the sole and the shell's bottom face
FOOT_SHELL_HEIGHT = 0.05  # m
SOLE_FRICTION = 1.0  # rubber sole: static and dynamic Coulomb friction coefficient

_DEG = math.pi / 180.0


@dc.dataclass(frozen=True)
class Shape:
    """A solid of uniform density: a box (size x, y, z), a cylinder along z (radius, length)
    or a sphere (radius), centred at ``xyz`` in its link frame."""

    kind: str
    dims: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def unit_inertia(self) -> np.ndarray:
        """Rotational inertia per unit mass about the centre, in the shape's axes."""
        if self.kind == "box":
            a, b, c = self.dims
            return np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) / 12.0
        if self.kind == "cylinder":
            r, h = self.dims
            lateral = (3.0 * r * r + h * h) / 12.0
            return np.diag([lateral, lateral, 0.5 * r * r])
        if self.kind == "sphere":
            (r,) = self.dims
            return np.eye(3) * 0.4 * r * r
        raise ValueError(f"unknown shape kind {self.kind!r}")

    def sdf(self) -> str:
        if self.kind == "box":
            return f"<box><size>{_vec(self.dims)}</size></box>"
        if self.kind == "cylinder":
            r, h = self.dims
            return f"<cylinder><radius>{_num(r)}</radius><length>{_num(h)}</length></cylinder>"
        (r,) = self.dims
        return f"<sphere><radius>{_num(r)}</radius></sphere>"


@dc.dataclass(frozen=True)
class Link:
    """A link: its mass is spread uniformly over ``body`` (which sets the inertia); ``visuals``
    are drawn too (no mass); ``collisions`` are the contact geometry."""

    name: str
    mass: float
    body: Shape
    colour: tuple[float, float, float]
    visuals: tuple[tuple[Shape, tuple[float, float, float]], ...] = ()
    collisions: tuple[Shape, ...] = ()
    frames: tuple[tuple[str, tuple[float, ...], tuple[float, ...]], ...] = ()


@dc.dataclass(frozen=True)
class Joint:
    """A revolute joint at the child link's origin, the child placed at ``xyz`` in the parent.

    ``effort`` N m, ``velocity`` rad/s, ``lower``/``upper`` rad, ``damping`` N m s/rad,
    ``rotor_inertia`` kg m^2 with ``gear_ratio`` (reflected inertia rotor_inertia * ratio^2).
    """

    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float
    effort: float
    damping: float = 0.2
    rotor_inertia: float = 1e-5
    gear_ratio: float = 100.0


# Colours (diffuse RGB).
_STEEL = (0.72, 0.74, 0.78)
_DARK = (0.18, 0.2, 0.24)
_BLUE = (0.16, 0.3, 0.62)
_WHITE = (0.92, 0.92, 0.9)
_BLACK = (0.05, 0.05, 0.05)
_RUBBER = (0.25, 0.25, 0.25)
_RED = (0.75, 0.18, 0.15)


def nominal_posture() -> dict[str, float]:
    """HRP-2's half-sitting: knees bent 50 deg, trunk upright, arms slightly forward and out.

    Joint name -> angle (rad). With the soles flat on the ground the CoM is about
    WalkingParameters().com_height above them.
    """
    q = {}
    for side, s in (("left", 1.0), ("right", -1.0)):
        q[f"{side}_hip_yaw"] = 0.0
        q[f"{side}_hip_roll"] = 0.0
        q[f"{side}_hip_pitch"] = -26.0 * _DEG
        q[f"{side}_knee"] = 50.0 * _DEG
        q[f"{side}_ankle_pitch"] = -24.0 * _DEG
        q[f"{side}_ankle_roll"] = 0.0
        q[f"{side}_shoulder_pitch"] = 15.0 * _DEG
        q[f"{side}_shoulder_roll"] = s * 10.0 * _DEG
        q[f"{side}_elbow"] = -30.0 * _DEG
    q["waist_yaw"] = 0.0
    q["waist_pitch"] = 0.0
    q["neck_pan"] = 0.0
    q["neck_tilt"] = 0.0
    return q


def camera_rotation_in_head(pitch: float = CAMERA_PITCH) -> np.ndarray:
    """R_HC: the camera frame's axes (columns) in the head frame, for a camera looking forward
    (head +x) pitched down by ``pitch``; Drake's convention: +z optical, +x right, +y down."""
    c, s = math.cos(pitch), math.sin(pitch)
    z_C = np.array([c, 0.0, -s])  # optical axis, forward and down
    x_C = np.array([0.0, -1.0, 0.0])  # image right = the robot's right
    y_C = np.cross(z_C, x_C)  # image down: (-s, 0, -c)
    return np.column_stack([x_C, y_C, z_C])


def _rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """Roll-pitch-yaw (SDFormat's fixed-axis x-y-z, R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = math.asin(-max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def _revolute(name, parent, child, xyz, axis, limits_deg, velocity, effort, actuator) -> Joint:
    """A Joint with its position limits in degrees and its actuator's damping/rotor/gear."""
    lower, upper = limits_deg
    return Joint(name, parent, child, tuple(xyz), axis, lower * _DEG, upper * _DEG,
                 velocity, effort, *actuator)


# Actuator groups: (damping N m s/rad, rotor inertia kg m^2, gear ratio); reflected inertia
# rotor * ratio^2 = 0.256 kg m^2 for legs and trunk, 0.1 kg m^2 for neck and arms.
_LEG_ACTUATOR = (0.2, 1e-5, 160.0)
_TRUNK_ACTUATOR = (0.5, 1e-5, 160.0)
_NECK_ACTUATOR = (0.05, 1e-5, 100.0)
_ARM_ACTUATOR = (0.1, 1e-5, 100.0)
_X, _Y, _Z = (1, 0, 0), (0, 1, 0), (0, 0, 1)


def _mirror(limits_deg, s):
    """Left-side limits (outward positive) mirrored for the right side (s = -1)."""
    lower, upper = limits_deg
    return (lower, upper) if s > 0 else (-upper, -lower)


def _leg(side: str, s: float, foot: FootGeometry) -> tuple[list[Link], list[Joint]]:
    p = f"{side}_"
    sole_z = -ANKLE_HEIGHT
    plate = 0.025  # the rubber sole plate's thickness (visual)
    thigh = Shape("box", (0.11, 0.10, THIGH_LENGTH - 0.04), (0.0, 0.0, -0.5 * THIGH_LENGTH))
    thigh_collision = Shape("box", (0.11, 0.10, THIGH_LENGTH - 0.10), thigh.xyz)
    shank = Shape("box", (0.10, 0.09, SHANK_LENGTH - 0.06), (0.0, 0.0, -0.5 * SHANK_LENGTH))
    shank_collision = Shape("box", (0.10, 0.09, SHANK_LENGTH - 0.12), shank.xyz)
    # Four small spheres whose lowest points are the sole's corners.
    corners = tuple(
        Shape("sphere", (SOLE_CONTACT_RADIUS,), (cx, cy, sole_z + SOLE_CONTACT_RADIUS))
        for cx, cy in foot.corners()
    )
    sole_plate = Shape("box", (foot.length, foot.width, plate), (0.0, 0.0, sole_z + 0.5 * plate))
    # The foot's volume above the sole, FOOT_SHELL_CLEARANCE clear of flat ground: it never
    # touches a floor the sole stands on, and catches the toe, heel or edges of a swing foot
    # that hits the terrain (a toe stub; the sole corners alone would miss most of them).
    shell = Shape("box", (foot.length, foot.width, FOOT_SHELL_HEIGHT),
                  (0.0, 0.0, sole_z + FOOT_SHELL_CLEARANCE + 0.5 * FOOT_SHELL_HEIGHT))
    ankle_block = Shape(
        "box", (0.09, 0.08, ANKLE_HEIGHT - plate), (0.0, 0.0, -0.5 * (ANKLE_HEIGHT + plate))
    )
    # The foot's mass: a plate on top of the rubber sole (they do not overlap, no z-fighting).
    foot_body = Shape("box", (foot.length, foot.width, 0.03), (0.0, 0.0, sole_z + plate + 0.015))
    links = [
        Link(p + "hip_yaw_link", 1.0, Shape("cylinder", (0.05, 0.06), (0.0, 0.0, -0.03)), _DARK),
        Link(p + "hip_roll_link", 0.8, Shape("box", (0.10, 0.08, 0.08)), _STEEL),
        Link(p + "thigh", 3.6, thigh, _STEEL, collisions=(thigh_collision,)),
        Link(p + "shank", 2.1, shank, _STEEL, visuals=((Shape("sphere", (0.055,)), _DARK),),
             collisions=(shank_collision,)),
        Link(p + "ankle_link", 0.5, Shape("box", (0.08, 0.07, 0.07)), _DARK),
        Link(p + "foot", 1.5, foot_body, _STEEL, visuals=((sole_plate, _RUBBER), (ankle_block, _STEEL)),
             collisions=corners + (shell,),
             frames=((f"{side}_sole", (0.0, 0.0, sole_z), (0.0, 0.0, 0.0)),)),
    ]
    hip = (0.0, s * 0.5 * foot.lateral_separation, -HIP_YAW_OFFSET)  # legs straight onto the feet
    a = _LEG_ACTUATOR
    joints = [  # name, parent, child, xyz in parent, axis, limits deg, rad/s, N m
        _revolute(p + "hip_yaw", PELVIS, p + "hip_yaw_link", hip, _Z,
                  _mirror((-30.0, 45.0), s), 6.0, 120.0, a),  # REFERENCE.md §1
        _revolute(p + "hip_roll", p + "hip_yaw_link", p + "hip_roll_link",
                  (0.0, 0.0, -HIP_ROLL_OFFSET), _X,
                  _mirror((-25.0, 35.0), s), 6.0, 200.0, a),
        _revolute(p + "hip_pitch", p + "hip_roll_link", p + "thigh", (0.0, 0.0, 0.0), _Y,
                  (-125.0, 42.0), 6.0, 250.0, a),
        _revolute(p + "knee", p + "thigh", p + "shank", (0.0, 0.0, -THIGH_LENGTH), _Y,
                  (-2.0, 150.0), 6.0, 300.0, a),
        _revolute(p + "ankle_pitch", p + "shank", p + "ankle_link", (0.0, 0.0, -SHANK_LENGTH), _Y,
                  (-75.0, 42.0), 6.0, 200.0, a),
        _revolute(p + "ankle_roll", p + "ankle_link", p + "foot", (0.0, 0.0, 0.0), _X,
                  _mirror((-20.0, 35.0), s), 6.0, 150.0, a),
    ]
    return links, joints


def _arm(side: str, s: float) -> tuple[list[Link], list[Joint]]:
    p = f"{side}_"
    sx, sy, sz = SHOULDER_POSITION
    upper = Shape("cylinder", (0.045, UPPER_ARM_LENGTH - 0.02), (0.0, 0.0, -0.5 * UPPER_ARM_LENGTH))
    fore = Shape(
        "cylinder", (0.04, FOREARM_LENGTH - 0.08), (0.0, 0.0, -0.5 * (FOREARM_LENGTH - 0.06))
    )
    hand = Shape("box", (0.07, 0.04, 0.08), (0.0, 0.0, -(FOREARM_LENGTH - 0.04)))
    links = [
        Link(p + "shoulder_link", 0.8, Shape("sphere", (0.055,)), _DARK),
        Link(p + "upper_arm", 1.9, upper, _STEEL, collisions=(upper,)),
        Link(p + "forearm", 1.3, fore, _STEEL, visuals=((hand, _DARK),), collisions=(fore, hand)),
    ]
    a = _ARM_ACTUATOR
    joints = [
        _revolute(p + "shoulder_pitch", CHEST, p + "shoulder_link", (sx, s * sy, sz), _Y,
                  (-180.0, 60.0), 4.0, 80.0, a),
        _revolute(p + "shoulder_roll", p + "shoulder_link", p + "upper_arm", (0.0, 0.0, 0.0), _X,
                  _mirror((-10.0, 95.0), s), 4.0, 80.0, a),
        _revolute(p + "elbow", p + "upper_arm", p + "forearm", (0.0, 0.0, -UPPER_ARM_LENGTH), _Y,
                  (-135.0, 0.0), 4.0, 50.0, a),
    ]
    return links, joints


def _links_and_joints(foot: FootGeometry) -> tuple[list[Link], list[Joint]]:
    pelvis_box = Shape("box", (0.20, 0.30, 0.14), (0.0, 0.0, -0.01))
    links = [Link(PELVIS, 8.0, pelvis_box, _BLUE, collisions=(pelvis_box,))]
    joints: list[Joint] = []
    for side, s in (("left", 1.0), ("right", -1.0)):
        leg_links, leg_joints = _leg(side, s, foot)
        links += leg_links
        joints += leg_joints

    # Waist and chest (HRP-2 carries its computers and batteries in the chest).
    chest_box = Shape("box", (0.24, 0.32, 0.38), (-0.01, 0.0, 0.21))
    front_panel = Shape("box", (0.02, 0.18, 0.14), (0.115, 0.0, 0.24))
    links += [
        Link("waist_link", 0.5, Shape("cylinder", (0.06, 0.05), (0.0, 0.0, -0.02)), _DARK),
        Link(CHEST, 20.0, chest_box, _WHITE, visuals=((front_panel, _RED),),
             collisions=(chest_box,)),
    ]
    joints += [
        _revolute("waist_yaw", PELVIS, "waist_link", (0.0, 0.0, WAIST_HEIGHT), _Z,
                  (-45.0, 45.0), 3.0, 150.0, _TRUNK_ACTUATOR),
        _revolute("waist_pitch", "waist_link", CHEST, (0.0, 0.0, 0.0), _Y,
                  (-5.0, 60.0), 3.0, 250.0, _TRUNK_ACTUATOR),
    ]

    # Neck and head with the stereo pair (two camera frames and their lenses drawn).
    R_HC = camera_rotation_in_head()
    rpy = _rpy_of(R_HC)
    cx, cy, cz = CAMERA_POSITION
    half = 0.5 * CAMERA_BASELINE
    lenses = tuple(
        (Shape("cylinder", (0.018, 0.03), tuple([cx, y, cz] - 0.005 * R_HC[:, 2]), rpy), _BLACK)
        for y in (cy + half, cy - half)
    )
    head_box = Shape("box", (0.18, 0.17, 0.165), (0.01, 0.0, 0.0825))
    cameras = ((LEFT_CAMERA, (cx, cy + half, cz), rpy), (RIGHT_CAMERA, (cx, cy - half, cz), rpy))
    links += [
        Link("neck_link", 0.3, Shape("cylinder", (0.035, 0.05), (0.0, 0.0, 0.025)), _DARK),
        Link(HEAD, 2.6, head_box, _WHITE, visuals=lenses, collisions=(head_box,), frames=cameras),
    ]
    joints += [
        _revolute("neck_pan", CHEST, "neck_link", (0.0, 0.0, NECK_HEIGHT), _Z,
                  (-45.0, 45.0), 4.0, 20.0, _NECK_ACTUATOR),
        _revolute("neck_tilt", "neck_link", HEAD, (0.0, 0.0, NECK_TILT_OFFSET), _Y,
                  (-30.0, 45.0), 4.0, 20.0, _NECK_ACTUATOR),
    ]

    for side, s in (("left", 1.0), ("right", -1.0)):
        arm_links, arm_joints = _arm(side, s)
        links += arm_links
        joints += arm_joints
    return links, joints


def _num(x: float) -> str:
    """A float written the same way every time (no '-0')."""
    text = f"{float(x):.12g}"
    return "0" if text in ("-0", "0") else text


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _pose(xyz, rpy=(0.0, 0.0, 0.0), relative_to: str | None = None) -> str:
    rel = f' relative_to="{relative_to}"' if relative_to else ""
    return f"<pose{rel}>{_vec(xyz)} {_vec(rpy)}</pose>"


def _rgba(colour) -> str:
    return _vec((*colour, 1.0))


def _link_sdf(link: Link, pose_line: str) -> list[str]:
    I = link.mass * link.body.unit_inertia()
    out = [f'    <link name="{link.name}">', f"      {pose_line}" if pose_line else None]
    out += [
        "      <inertial>",
        f"        {_pose(link.body.xyz, link.body.rpy)}",
        f"        <mass>{_num(link.mass)}</mass>",
        "        <inertia>",
        f"          <ixx>{_num(I[0, 0])}</ixx><ixy>0</ixy><ixz>0</ixz>",
        f"          <iyy>{_num(I[1, 1])}</iyy><iyz>0</iyz><izz>{_num(I[2, 2])}</izz>",
        "        </inertia>",
        "      </inertial>",
    ]
    visuals = ((link.body, link.colour),) + link.visuals
    for i, (shape, colour) in enumerate(visuals):
        out += [
            f'      <visual name="visual_{i}">',
            f"        {_pose(shape.xyz, shape.rpy)}",
            f"        <geometry>{shape.sdf()}</geometry>",
            f"        <material><diffuse>{_rgba(colour)}</diffuse></material>",
            "      </visual>",
        ]
    for i, shape in enumerate(link.collisions):
        friction = ""
        if link.name.endswith("foot"):
            friction = (
                "<drake:proximity_properties>"
                f"<drake:mu_dynamic>{_num(SOLE_FRICTION)}</drake:mu_dynamic>"
                f"<drake:mu_static>{_num(SOLE_FRICTION)}</drake:mu_static>"
                "</drake:proximity_properties>"
            )
        if link.name.endswith("foot"):
            name = FOOT_SHELL if shape.kind == "box" else f"sole_corner_{i}"
        else:
            name = f"collision_{i}"
        out += [
            f'      <collision name="{name}">',
            f"        {_pose(shape.xyz, shape.rpy)}",
            f"        <geometry>{shape.sdf()}</geometry>",
        ]
        if friction:
            out.append(f"        {friction}")
        out.append("      </collision>")
    out.append("    </link>")
    for name, xyz, rpy in link.frames:
        out += [
            f'    <frame name="{name}" attached_to="{link.name}">',
            f"      {_pose(xyz, rpy, relative_to=link.name)}",
            "    </frame>",
        ]
    return [line for line in out if line is not None]


def _joint_sdf(joint: Joint) -> list[str]:
    return [
        f'    <joint name="{joint.name}" type="revolute">',
        f"      <parent>{joint.parent}</parent>",
        f"      <child>{joint.child}</child>",
        "      <axis>",
        f"        <xyz>{_vec(joint.axis)}</xyz>",
        "        <limit>",
        f"          <lower>{_num(joint.lower)}</lower>",
        f"          <upper>{_num(joint.upper)}</upper>",
        f"          <effort>{_num(joint.effort)}</effort>",
        f"          <velocity>{_num(joint.velocity)}</velocity>",
        "        </limit>",
        f"        <dynamics><damping>{_num(joint.damping)}</damping></dynamics>",
        "      </axis>",
        f"      <drake:rotor_inertia>{_num(joint.rotor_inertia)}</drake:rotor_inertia>",
        f"      <drake:gear_ratio>{_num(joint.gear_ratio)}</drake:gear_ratio>",
        "    </joint>",
    ]


def humanoid_sdf(foot: FootGeometry | None = None) -> str:
    """The humanoid's SDFormat text for this foot (FootGeometry() by default)."""
    foot = FootGeometry() if foot is None else foot
    if not (foot.length > 0 and foot.width > 0 and foot.lateral_separation > foot.width):
        raise ValueError(f"foot geometry is not a valid pair of separate soles: {foot!r}")
    links, joints = _links_and_joints(foot)
    parent_of = {j.child: j for j in joints}
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by `python -m vbdrake.control.humanoid_model`; do not edit by hand. -->",
        '<sdf version="1.10" xmlns:drake="http://drake.mit.edu">',
        f'  <model name="{MODEL_NAME}">',
    ]
    for link in links:
        j = parent_of.get(link.name)
        pose_line = _pose(j.xyz, relative_to=j.parent) if j else ""
        lines += _link_sdf(link, pose_line)
    for joint in joints:
        lines += _joint_sdf(joint)
    # The robot's own geometries never collide with each other; only with the world.
    lines += ['    <drake:collision_filter_group name="robot">']
    lines += [f"      <drake:member>{link.name}</drake:member>" for link in links]
    lines += [
        "      <drake:ignored_collision_filter_group>robot</drake:ignored_collision_filter_group>",
        "    </drake:collision_filter_group>",
        "  </model>",
        "</sdf>",
        "",
    ]
    return "\n".join(lines)


def write_humanoid_sdf(path: str | Path | None = None, foot: FootGeometry | None = None) -> str:
    """Write the humanoid's SDFormat to ``path`` (by default the committed file, in the
    checkout's models/: never into an installed package) and return the text."""
    text = humanoid_sdf(foot)
    path = resources.checkout_models_dir() / SDF_RELATIVE_PATH if path is None else Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


# ---- Loading into a MultibodyPlant -------------------------------------------------------------


def add_package(parser) -> None:
    """Make ``package://vbdrake_models/...`` resolve to models/ (offline; the installed
    package's or the checkout's, resources.models_dir())."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.Add(PACKAGE_NAME, str(MODELS_DIR))


def add_humanoid(plant, parser=None):
    """Load the committed humanoid into ``plant``; returns its ModelInstanceIndex."""
    parser = Parser(plant) if parser is None else parser
    add_package(parser)
    (instance,) = parser.AddModels(url=SDF_URL)
    return instance


def add_ground(plant, friction: float = SOLE_FRICTION, name: str = "ground"):
    """A half-space z <= 0 with Coulomb friction, welded to the world, with a visual."""
    if not (math.isfinite(friction) and friction > 0.0):
        raise ValueError(f"ground friction must be positive, got {friction!r}")
    X_WG = RigidTransform()
    body = plant.world_body()
    plant.RegisterCollisionGeometry(
        body, X_WG, HalfSpace(), f"{name}_collision", CoulombFriction(friction, friction)
    )
    plant.RegisterVisualGeometry(body, X_WG, HalfSpace(), f"{name}_visual", [0.55, 0.6, 0.5, 1.0])


def _instance(plant, model_instance):
    return plant.GetModelInstanceByName(MODEL_NAME) if model_instance is None else model_instance


def set_nominal_joints(plant, context, model_instance=None, posture: dict | None = None) -> None:
    """Set the joint angles (nominal_posture() by default) and zero joint velocities."""
    instance = _instance(plant, model_instance)
    posture = nominal_posture() if posture is None else posture
    for name, angle in posture.items():
        joint = plant.GetJointByName(name, instance)
        joint.set_angle(context, angle)
        joint.set_angular_rate(context, 0.0)


def set_standing_pose(plant, context, x: float = 0.0, y: float = 0.0, yaw: float = 0.0,
                      model_instance=None, posture: dict | None = None, z: float = 0.0) -> None:
    """Put the robot in the nominal posture (or ``posture``: joint name -> angle), soles flat
    on z (0: the floor), midway between the sole centres at (x, y), facing ``yaw``; all
    velocities zero."""
    for name, value in (("x", x), ("y", y), ("yaw", yaw), ("z", z)):
        if not math.isfinite(value):
            raise ValueError(f"standing pose {name} must be finite, got {value!r}")
    instance = _instance(plant, model_instance)
    set_nominal_joints(plant, context, instance, posture)
    pelvis = plant.GetBodyByName(PELVIS, instance)
    plant.SetFreeBodyPose(context, pelvis, RigidTransform())
    plant.SetFreeBodySpatialVelocity(context, pelvis, SpatialVelocity(np.zeros(3), np.zeros(3)))
    X_PL = plant.GetFrameByName(LEFT_SOLE, instance).CalcPose(context, pelvis.body_frame())
    X_PR = plant.GetFrameByName(RIGHT_SOLE, instance).CalcPose(context, pelvis.body_frame())
    # M: midway between the soles, oriented like the left sole (both are flat when standing).
    X_PM = RigidTransform(X_PL.rotation(), 0.5 * (X_PL.translation() + X_PR.translation()))
    X_WM = RigidTransform(RotationMatrix.MakeZRotation(yaw), [x, y, z])
    plant.SetFreeBodyPose(context, pelvis, X_WM @ X_PM.inverse())


if __name__ == "__main__":
    write_humanoid_sdf()
    print(f"wrote {resources.checkout_models_dir() / SDF_RELATIVE_PATH}")
