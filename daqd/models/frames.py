"""What the dynamics model sees of a state, and how its predictions become states again.

Two representations, named by ``EnsembleConfig.state``:

``authors``
    The 48-D state as recorded (``daqd.trajectory``), and its change Δs: the authors'
    model. Position and yaw are inputs, so a walk learnt from one start is not the same
    walk from another, and the rotation vector flips at ±π once a skill turns.

``heading``
    The state in the robot's heading frame (the world turned by the robot's yaw about z):
    no x, y or yaw among the inputs. Inputs (46 + 18 actions): the orientation relative
    to the heading (a rotation vector that stays near zero: roll and pitch), the height,
    the joint angles, the base's angular and linear velocity in the heading frame, the
    joint velocities. Outputs (49): the change of those 46, then Δx, Δy in the heading
    frame at step t and the yaw change Δyaw. A rollout integrates the world pose with an
    unwrapped yaw and rebuilds the 48-D state, so the tasks score it as a real one. A walk
    learnt from one start is predicted the same from any start and heading.

Both need the recorded base velocities in the body frame (``sim.base_velocity_frame``).

Either can predict over a coarser time step (``EnsembleConfig.step`` = k): the change from
state t to state t + k, from the state and the k actions of the window (18 k inputs), so
that an episode is 300 / k compounding predictions instead of 300 (:func:`coarsen`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from daqd.trajectory import ACTION_DIM, ANG_VEL, LIN_VEL, POS, Q, QDOT, ROTVEC, STATE_DIM

#: heading-frame features: relative rotation vector, z, q, angular and linear velocity, qdot
FEATURES = 3 + 1 + 18 + 3 + 3 + 18
#: pose change in the heading frame at step t: dx, dy, dyaw
POSE_DELTA = 3


def wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def _yaw_of(matrix: np.ndarray) -> np.ndarray:
    """Heading of the body's x axis on the floor (``daqd.hexapod.sim.heading``)."""
    return np.arctan2(matrix[..., 1, 0], matrix[..., 0, 0])


def _turn_z(yaw: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about z by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.zeros((*np.shape(yaw), 3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1], m[..., 2, 2] = c, -s, s, c, 1.0
    return m


def _apply(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """m (..., 3, 3) @ v (..., 3), written per row (no batched matmul whose rounding
    could depend on the batch)."""
    return m[..., :, 0] * v[..., 0:1] + m[..., :, 1] * v[..., 1:2] + m[..., :, 2] * v[..., 2:3]


def _apply_t(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """m^T @ v, per row."""
    return m[..., 0, :] * v[..., 0:1] + m[..., 1, :] * v[..., 1:2] + m[..., 2, :] * v[..., 2:3]


def heading_features(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States (..., 48) -> heading-frame features (..., 46) and world yaw (...,)."""
    s = np.asarray(states, np.float64)
    lead = s.shape[:-1]
    r = Rotation.from_rotvec(s[..., ROTVEC].reshape(-1, 3)).as_matrix().reshape(*lead, 3, 3)
    yaw = _yaw_of(r)
    rel = np.swapaxes(_turn_z(yaw), -1, -2) @ r  # Rz(-yaw) R: roll and pitch only
    rel_vec = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(*lead, 3)
    feats = np.concatenate([
        rel_vec, s[..., POS][..., 2:3], s[..., Q],
        _apply(rel, s[..., ANG_VEL]), _apply(rel, s[..., LIN_VEL]),  # body -> heading frame
        s[..., QDOT],
    ], axis=-1)
    return feats, yaw


def heading_states(features: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Features (..., 46) and world pose (..., 3: x, y, unwrapped yaw) -> states (..., 48)."""
    f = np.asarray(features, np.float64)
    p = np.asarray(pose, np.float64)
    lead = f.shape[:-1]
    rel = Rotation.from_rotvec(f[..., 0:3].reshape(-1, 3)).as_matrix().reshape(*lead, 3, 3)
    world = _turn_z(p[..., 2]) @ rel
    out = np.empty((*lead, STATE_DIM))
    out[..., ROTVEC] = Rotation.from_matrix(world.reshape(-1, 3, 3)).as_rotvec().reshape(*lead, 3)
    out[..., POS.start] = p[..., 0]
    out[..., POS.start + 1] = p[..., 1]
    out[..., POS.start + 2] = f[..., 3]
    out[..., Q] = f[..., 4:22]
    out[..., ANG_VEL] = _apply_t(rel, f[..., 22:25])
    out[..., LIN_VEL] = _apply_t(rel, f[..., 25:28])
    out[..., QDOT] = f[..., 28:46]
    return out


def coarsen(states: np.ndarray, actions: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Episodes on the model's time step: states (..., T+1, S) -> every ``step``-th state
    (..., T/step + 1, S), actions (..., T, A) -> the windows of ``step`` actions between
    them, flattened in time order (..., T/step, step A). ``step`` 1 keeps every state and action."""
    return states[..., ::step, :], action_windows(actions, step)


def action_windows(actions: np.ndarray, step: int) -> np.ndarray:
    """Actions (..., T, A) -> the windows of ``step`` of them (..., T/step, step A)."""
    t = actions.shape[-2]
    if t % step:
        raise ValueError(f"a model step of {step} control steps does not divide episodes of {t}")
    return actions.reshape(*actions.shape[:-2], t // step, step * actions.shape[-1])


@dataclass(frozen=True)
class Representation:
    """Model inputs and targets from real transitions; ``in_dim`` counts the actions too
    (all of a prediction's window: :func:`representation`)."""

    name: str
    in_dim: int
    out_dim: int

    def inputs(self, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        if self.name == "authors":
            return np.concatenate([s, a], axis=1).astype(np.float32)
        feats, _ = heading_features(s)
        return np.concatenate([feats, a], axis=1).astype(np.float32)

    def targets(self, s: np.ndarray, s1: np.ndarray) -> np.ndarray:
        if self.name == "authors":
            return (np.asarray(s1, np.float32) - np.asarray(s, np.float32))
        f0, yaw0 = heading_features(s)
        f1, yaw1 = heading_features(s1)
        step = np.asarray(s1, np.float64)[:, POS] - np.asarray(s, np.float64)[:, POS]
        c, sn = np.cos(yaw0), np.sin(yaw0)
        dx = c * step[:, 0] + sn * step[:, 1]  # Rz(-yaw0) (dx, dy)
        dy = -sn * step[:, 0] + c * step[:, 1]
        return np.concatenate([f1 - f0, dx[:, None], dy[:, None], wrap(yaw1 - yaw0)[:, None]],
                              axis=1).astype(np.float32)


REPRESENTATIONS = {
    "authors": Representation("authors", STATE_DIM + ACTION_DIM, STATE_DIM),
    "heading": Representation("heading", FEATURES + ACTION_DIM, FEATURES + POSE_DELTA),
}


def representation(name: str, step: int = 1) -> Representation:
    """The representation ``name`` predicting over ``step`` control steps."""
    try:
        base = REPRESENTATIONS[name]
    except KeyError:
        raise ValueError(f"unknown model state {name!r}; choose one of {sorted(REPRESENTATIONS)}") from None
    return Representation(name, base.in_dim + (step - 1) * ACTION_DIM, base.out_dim)
