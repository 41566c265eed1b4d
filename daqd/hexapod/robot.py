"""The authors' hexapod (``hexapod_v2.urdf``, a modified resibots "pexod"), written by code.

Dimensions, masses, joint placements and axes are the published ones
(docs/authors-code.md §2). The source gives an inertia only for the
body; every leg link gets the inertia of a solid box of its collision size
(the tibia: its shank box, the foot sphere being a contact shape only).

Leg ``i`` keeps its index when other legs are removed: the simulator maps the
joint names ``body_leg_i``, ``leg_i_1_2``, ``leg_i_2_3`` to slots 3i..3i+2.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from daqd.config import ConfigError

N_LEGS = 6
JOINTS_PER_LEG = 3

BODY_SIZE = (0.228, 0.181, 0.042)
BODY_MASS = 0.6791
BODY_INERTIA = (0.001854, 0.003218, 0.004888)

# (x, y, yaw) of body_leg_i: front-right, middle-right, rear-right, rear-left,
# middle-left, front-left, with x forward (the source's slightly uneven yaws kept).
LEG_MOUNTS = (
    (0.093, -0.053, -0.7864),
    (0.0, -0.075, -math.pi / 2),
    (-0.093, -0.053, -2.3562),
    (-0.093, 0.053, 2.3516),
    (0.0, 0.075, math.pi / 2),
    (0.093, 0.053, 0.7854),
)

JOINT_LIMIT = math.pi / 2
JOINT_EFFORT = 40.0
JOINT_VELOCITY = 5.0

FOOT_RADIUS = 0.025


@dataclass(frozen=True)
class Box:
    size: tuple[float, float, float]
    origin: tuple[float, float, float]
    mass: float

    def inertia(self) -> tuple[float, float, float]:
        a, b, c = self.size
        k = self.mass / 12.0
        return (k * (b * b + c * c), k * (a * a + c * c), k * (a * a + b * b))


COXA = Box((0.061, 0.041, 0.041), (0.028, 0.0, 0.0), 0.0199)
FEMUR = Box((0.0835, 0.0424, 0.0285), (0.0405, 0.0, 0.0), 0.1872)
TIBIA = Box((0.026, 0.026, 0.158), (0.039, 0.0, -0.03195), 0.0911)
FOOT_ORIGIN = (0.039, 0.0, -0.11095)
# joint origins along the parent link's x axis
COXA_TO_FEMUR = 0.056
FEMUR_TO_TIBIA = 0.081

TOTAL_MASS = BODY_MASS + N_LEGS * (COXA.mass + FEMUR.mass + TIBIA.mass)


def joint_names(leg: int) -> tuple[str, str, str]:
    """URDF names of leg ``leg``'s [coxa, femur, tibia] joints."""
    return (f"body_leg_{leg}", f"leg_{leg}_1_2", f"leg_{leg}_2_3")


def _xyz(v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _inertial(mass: float, origin, inertia) -> str:
    ixx, iyy, izz = inertia
    return (
        f'<inertial><origin xyz="{_xyz(origin)}" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>'
    )


def _box_shapes(box: Box) -> str:
    geom = f'<origin xyz="{_xyz(box.origin)}" rpy="0 0 0"/><geometry><box size="{_xyz(box.size)}"/></geometry>'
    return f"<visual>{geom}</visual><collision>{geom}</collision>"


def _box_link(name: str, box: Box, extra: str = "") -> str:
    return f'<link name="{name}">{_box_shapes(box)}{extra}{_inertial(box.mass, box.origin, box.inertia())}</link>'


def _joint(name: str, parent: str, child: str, xyz, yaw: float, axis) -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_xyz(xyz)}" rpy="0 0 {yaw:.6g}"/><axis xyz="{_xyz(axis)}"/>'
        f'<limit lower="{-JOINT_LIMIT:.10g}" upper="{JOINT_LIMIT:.10g}" effort="{JOINT_EFFORT:g}" velocity="{JOINT_VELOCITY:g}"/>'
        f'<dynamics damping="0" friction="0"/></joint>'
    )


def _leg(i: int) -> str:
    x, y, yaw = LEG_MOUNTS[i]
    coxa, femur, tibia = (f"leg_{i}_{k}" for k in (1, 2, 3))
    j0, j1, j2 = joint_names(i)
    foot = (
        f'<visual><origin xyz="{_xyz(FOOT_ORIGIN)}" rpy="0 0 0"/><geometry><sphere radius="{FOOT_RADIUS}"/></geometry></visual>'
        f'<collision><origin xyz="{_xyz(FOOT_ORIGIN)}" rpy="0 0 0"/><geometry><sphere radius="{FOOT_RADIUS}"/></geometry></collision>'
    )
    return "\n".join(
        [
            _joint(j0, "base_link", coxa, (x, y, 0.0), yaw, (0, 0, 1)),
            _box_link(coxa, COXA),
            _joint(j1, coxa, femur, (COXA_TO_FEMUR, 0, 0), 0.0, (0, 1, 0)),
            _box_link(femur, FEMUR),
            # reversed axis: femur and tibia get the same target and bend in opposition
            _joint(j2, femur, tibia, (FEMUR_TO_TIBIA, 0, 0), 0.0, (0, -1, 0)),
            _box_link(tibia, TIBIA, foot),
        ]
    )


def _check_legs(removed_legs) -> tuple[int, ...]:
    legs = tuple(sorted(set(int(i) for i in removed_legs)))
    bad = [i for i in legs if not 0 <= i < N_LEGS]
    if bad:
        raise ConfigError(f"removed_legs must be leg indices in 0..{N_LEGS - 1}, got {bad}")
    return legs


def urdf(removed_legs=()) -> str:
    """URDF text of the hexapod without the legs in ``removed_legs``."""
    removed = _check_legs(removed_legs)
    body = Box(BODY_SIZE, (0.0, 0.0, 0.0), BODY_MASS)
    base = f'<link name="base_link">{_box_shapes(body)}{_inertial(BODY_MASS, body.origin, BODY_INERTIA)}</link>'
    legs = [_leg(i) for i in range(N_LEGS) if i not in removed]
    return "\n".join(['<?xml version="1.0"?>', '<robot name="pexod">', base, *legs, "</robot>", ""])


def write_urdf(path: str | os.PathLike, removed_legs=()) -> str:
    """Write :func:`urdf` to ``path`` (pybullet loads files only); return the path."""
    path = os.fspath(path)
    with open(path, "w") as f:
        f.write(urdf(removed_legs))
    return path
