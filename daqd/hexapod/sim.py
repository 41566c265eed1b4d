"""One pybullet world holding the hexapod: settle once, snapshot, run episodes.

The authors simulated with DART (1 kHz) and RobotDART "servo" actuators; here
the same servo law runs on pybullet's velocity motors: at 100 Hz every joint
is commanded the velocity (q* - q) / (pi * 0.01 s), clipped to the velocity
limit, with the motor force limited to the URDF effort (40). The command is
held over the physics substeps of a control step, as RobotDART holds it.

States follow docs/architecture.md §2: ``[rotvec(3), base_xyz(3) relative to the start,
q(18), ang_vel(3), lin_vel(3), qdot(18)]``, base velocities in the base's own frame
as DART's FreeJoint reports them (``SimConfig.base_velocity_frame``).
Joints of removed legs read 0.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Literal, NamedTuple

import numpy as np

from daqd.config import check_bounds, param, require
from daqd.hexapod import controller, robot
from daqd.trajectory import ANG_VEL, LIN_VEL, POS, QDOT, ROTVEC, STATE_DIM, T, Q


def _rotation():
    """scipy's Rotation, imported when first used: scipy.spatial is half a second of
    every ``daqd`` command (the CLI reads the algorithm registry, which reads SimConfig)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def _import_pybullet():
    """pybullet, imported without the "pybullet build time: ..." line its C code
    prints to stderr on import (it began the stderr of every daqd command)."""
    import importlib
    import os
    import sys

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            return importlib.import_module("pybullet")
    finally:
        os.dup2(saved, 2)
        os.close(saved)


p = _import_pybullet()

# The servo's proportional gain divides by pi (the authors' "1/(pi*dt)").
SERVO_GAIN_DT = math.pi

OBSTACLE_HEIGHT = 0.2


def to_body_frame(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World-frame vectors ``v`` (N, 3) in the frames of orientations ``quat`` (N, 4,
    x y z w): ``R^T v``, written out per row so that a row's result does not depend on how
    many rows are converted together (the start state is one row, an episode 301)."""
    r = _rotation().from_quat(quat).as_matrix()  # (N, 3, 3), body to world
    return r[:, 0, :] * v[:, 0:1] + r[:, 1, :] * v[:, 1:2] + r[:, 2, :] * v[:, 2:3]


@dataclass(frozen=True)
class SimConfig:
    """The pybullet world: physics and control rates, settling, contact physics."""

    physics_step: float = param(0.005, gt=0, le=0.005,
                                doc="physics step (s); chosen by step_study (notes/hexapod.md)")
    control_dt: float = param(0.01, gt=0, doc="control period (s): the authors' 100 Hz; a whole multiple of "
                                              "physics_step")
    settle_s: float = param(1.0, ge=0, doc="time (s) standing with all targets 0 after the drop, before the snapshot")
    drop_height: float = param(0.15, gt=0, doc="base height (m) the robot is dropped from, as RobotDART's "
                                               "free_from_world")
    episode_steps: int = param(T, ge=1, le=T, doc="control steps per episode")
    #: Bullet multiplies the two bodies' coefficients; the robot's are 1, so
    #: this is the floor's.
    friction: float = param(1.0, gt=0, doc="robot-floor Coulomb coefficient (the authors left DART's default, 1)")
    solver_iterations: int = param(50, ge=1, doc="sequential-impulse iterations per physics step "
                                                 "(pybullet default 50)")
    gravity: float = param(9.81, ge=0, doc="gravity magnitude (m/s^2)")
    base_velocity_frame: Literal["body", "world"] = param(
        "body", doc="frame of the state's base angular and linear velocities: body (the authors' DART "
                    "FreeJoint velocities) or world (pybullet's getBaseVelocity as it is)")

    def __post_init__(self):
        check_bounds(self, "sim")
        ratio = self.control_dt / self.physics_step
        require(
            abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1,
            f"sim.control_dt ({self.control_dt}) must be a whole multiple of physics_step ({self.physics_step})",
        )

    @property
    def substeps(self) -> int:
        return round(self.control_dt / self.physics_step)


@dataclass(frozen=True)
class Perturbation:
    """A "reality-gap" world: physics scaled away from the nominal model, and
    noisy pose measurements (what a motion-capture system would report)."""

    friction_scale: float = 1.0
    motor_strength_scale: float = 1.0
    velocity_limit_scale: float = 1.0
    mass_scale: float = 1.0
    pose_noise_xy: float = 0.0
    pose_noise_yaw: float = 0.0

    def __post_init__(self):
        for name in ("friction_scale", "motor_strength_scale", "velocity_limit_scale", "mass_scale"):
            require(getattr(self, name) > 0, f"{name} must be positive, got {getattr(self, name)}")
        for name in ("pose_noise_xy", "pose_noise_yaw"):
            require(getattr(self, name) >= 0, f"{name} must be >= 0, got {getattr(self, name)}")


#: Moderate gap standing in for the real robot: slipperier floor, weaker and
#: slower servos (worn batteries), a heavier body (cables, markers), and
#: motion-capture noise of 2 cm / 0.03 rad.
REALITY_GAP = Perturbation(
    friction_scale=0.7,
    motor_strength_scale=0.8,
    velocity_limit_scale=0.9,
    mass_scale=1.1,
    pose_noise_xy=0.02,
    pose_noise_yaw=0.03,
)


class SkillResult(NamedTuple):
    states: np.ndarray
    actions: np.ndarray
    collided: bool


def heading(quat) -> float:
    """Yaw of the body's x axis projected on the floor (world frame)."""
    x, y, z, w = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class HexapodSim:
    """One pybullet world: the hexapod settled on a plane, optional obstacles.

    ``episode`` always starts from the settled snapshot (reset-based QD
    evaluation); ``place``/``run_skill`` move the robot without resets
    (navigation). ``step_seconds`` accumulates the wall time spent inside
    ``stepSimulation`` (the benchmark's ceiling).
    """

    def __init__(
        self,
        config: SimConfig = SimConfig(),
        removed_legs=(),
        perturbation: Perturbation | None = None,
        obstacles=(),
        seed: int = 0,
    ):
        self.config = config
        self.perturbation = perturbation or Perturbation()
        self.removed_legs = tuple(sorted(set(int(i) for i in removed_legs)))
        self.step_seconds = 0.0
        self._rng = np.random.default_rng(seed)
        self._client = p.connect(p.DIRECT)
        try:
            self._build(obstacles)
            self._settle()
        except BaseException:
            self.close()
            raise

    # -- construction -------------------------------------------------------

    def _call(self, fn, *args, **kwargs):
        return fn(*args, physicsClientId=self._client, **kwargs)

    def _build(self, obstacles):
        cfg, pert = self.config, self.perturbation
        self._call(p.setGravity, 0, 0, -cfg.gravity)
        self._call(
            p.setPhysicsEngineParameter,
            fixedTimeStep=cfg.physics_step,
            numSubSteps=0,
            numSolverIterations=cfg.solver_iterations,
            # sorted broadphase pairs: the contact order, hence the solver's
            # result, must not depend on the world's history
            deterministicOverlappingPairs=1,
        )
        plane = self._call(p.createCollisionShape, p.GEOM_PLANE)
        self._plane = self._call(p.createMultiBody, 0, plane)
        self._call(p.changeDynamics, self._plane, -1, lateralFriction=cfg.friction * pert.friction_scale)
        self._obstacles = tuple(self._add_obstacle(*o) for o in obstacles)

        with tempfile.TemporaryDirectory() as tmp:
            path = robot.write_urdf(Path(tmp) / "hexapod.urdf", self.removed_legs)
            self._robot = self._call(
                p.loadURDF,
                path,
                [0, 0, cfg.drop_height],
                flags=p.URDF_USE_INERTIA_FROM_FILE,  # self-collision stays off
            )
        self._map_joints()
        for link in range(-1, self._call(p.getNumJoints, self._robot)):
            self._set_link_dynamics(link)

        self._force = np.full(len(self._joint_ids), robot.JOINT_EFFORT * pert.motor_strength_scale)
        self._vmax = robot.JOINT_VELOCITY * pert.velocity_limit_scale
        self._gain = 1.0 / (SERVO_GAIN_DT * cfg.control_dt)

    def _add_obstacle(self, x, y, radius):
        shape = self._call(p.createCollisionShape, p.GEOM_CYLINDER, radius=float(radius), height=OBSTACLE_HEIGHT)
        return self._call(p.createMultiBody, 0, shape, basePosition=[float(x), float(y), OBSTACLE_HEIGHT / 2])

    def _set_link_dynamics(self, link: int):
        pert = self.perturbation
        info = self._call(p.getDynamicsInfo, self._robot, link)
        mass, inertia = info[0], info[2]
        # DART has no link damping; pybullet defaults to 0.04.
        self._call(
            p.changeDynamics,
            self._robot,
            link,
            mass=mass * pert.mass_scale,
            localInertiaDiagonal=[i * pert.mass_scale for i in inertia],
            lateralFriction=1.0,  # the floor carries SimConfig.friction
            linearDamping=0.0,
            angularDamping=0.0,
            jointDamping=0.0,
        )

    def _map_joints(self):
        by_name = {}
        for j in range(self._call(p.getNumJoints, self._robot)):
            info = self._call(p.getJointInfo, self._robot, j)
            by_name[info[1].decode()] = j
        ids, slots = [], []
        for leg in range(robot.N_LEGS):
            for k, name in enumerate(robot.joint_names(leg)):
                if name in by_name:
                    ids.append(by_name[name])
                    slots.append(robot.JOINTS_PER_LEG * leg + k)
        self._joint_ids = ids
        self._slots = np.array(slots, dtype=int)

    def _settle(self):
        steps = round(self.config.settle_s / self.config.control_dt)
        zero = np.zeros(len(self._joint_ids))
        for _ in range(steps):
            self._command(zero, self._read_joints()[0])
            self._step()
        self._snapshot = self._call(p.saveState)
        pos, quat = self._call(p.getBasePositionAndOrientation, self._robot)
        self._settled_pos = np.array(pos)
        self._settled_quat = np.array(quat)
        self._start_state = self._record(1, self._settled_pos)[0]

    # -- one control step ---------------------------------------------------

    def _read_joints(self):
        js = self._call(p.getJointStates, self._robot, self._joint_ids)
        return [s[0] for s in js], [s[1] for s in js]

    def _command(self, target, q):
        vel = np.clip((target - np.asarray(q)) * self._gain, -self._vmax, self._vmax)
        self._call(
            p.setJointMotorControlArray,
            self._robot,
            self._joint_ids,
            p.VELOCITY_CONTROL,
            targetVelocities=vel,
            forces=self._force,
        )

    def _step(self, on_substep=None):
        t0 = time.perf_counter()
        for _ in range(self.config.substeps):
            self._call(p.stepSimulation)
            if on_substep is not None:
                on_substep()
        self.step_seconds += time.perf_counter() - t0

    # -- rollouts -----------------------------------------------------------

    def _record(self, n_states, origin, targets=None, on_substep=None):
        """Run ``len(targets)`` control steps, recording ``n_states`` states
        (positions relative to ``origin``), commanding ``targets[k]`` after state k."""
        n = len(self._joint_ids)
        quat, pos = np.empty((n_states, 4)), np.empty((n_states, 3))
        vel = np.empty((n_states, 6))
        q, qd = np.empty((n_states, n)), np.empty((n_states, n))
        robot_id, client = self._robot, self._client
        for k in range(n_states):
            pk, quat[k] = p.getBasePositionAndOrientation(robot_id, physicsClientId=client)
            pos[k] = pk
            lin, ang = p.getBaseVelocity(robot_id, physicsClientId=client)
            vel[k, :3], vel[k, 3:] = ang, lin
            q[k], qd[k] = self._read_joints()
            if targets is not None and k < len(targets):
                self._command(targets[k], q[k])
                self._step(on_substep)
        states = np.zeros((n_states, STATE_DIM))
        # one vectorised conversion per episode, not one per step
        states[:, ROTVEC] = _rotation().from_quat(quat).as_rotvec()
        states[:, POS] = pos - origin
        if self.config.base_velocity_frame == "body":
            # DART's FreeJoint velocities, which the authors' state holds, are the base's
            # twist in its own frame (docs/decisions.md §4.7); pybullet's are in the world frame.
            # The base's inertial origin is its link origin, so no lever-arm term.
            vel = np.concatenate([to_body_frame(quat, vel[:, :3]), to_body_frame(quat, vel[:, 3:])], axis=1)
        states[:, ANG_VEL.start : LIN_VEL.stop] = vel
        states[:, Q.start + self._slots] = q
        states[:, QDOT.start + self._slots] = qd
        return states

    def _rollout(self, params, origin, on_substep=None):
        full = controller.targets(params)[: self.config.episode_steps]
        states = self._record(len(full) + 1, origin, full[:, self._slots], on_substep)
        return states, full.copy()

    def episode(self, params, on_substep: Callable[[], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """States ``(episode_steps+1, 48)`` and commanded targets ``(episode_steps, 18)``
        of one episode from the settled snapshot. ``on_substep`` is called after every
        physics substep (the renderer takes its frames there); it must not touch the world."""
        params = controller.validate_params(params, batch=False)[0]
        self.restore()
        return self._rollout(params, self._settled_pos, on_substep)

    def restore(self) -> None:
        """Put the world back in the settled snapshot (the state every episode starts in)."""
        self._call(p.restoreState, self._snapshot)

    @property
    def client(self) -> int:
        """The pybullet client id (for read-only queries such as rendering)."""
        return self._client

    @property
    def bodies(self) -> dict[str, int]:
        """pybullet body ids: ``robot``, ``floor``, and ``obstacles`` (a tuple)."""
        return {"robot": self._robot, "floor": self._plane, "obstacles": self._obstacles}

    def settled_position(self) -> np.ndarray:
        """World position of the base after settling: where every episode starts."""
        return self._settled_pos.copy()

    @property
    def active_slots(self) -> np.ndarray:
        """State/action joint slots (0..17) of the joints this robot has."""
        return self._slots.copy()

    def start_state(self) -> np.ndarray:
        """State 0 of every episode: the settled robot."""
        return self._start_state.copy()

    # -- navigation: reset-free ---------------------------------------------

    def place(self, x: float, y: float, yaw: float):
        """Put the settled robot at world pose (x, y, yaw), joints as settled."""
        self.restore()
        rotation = _rotation()
        turn = rotation.from_euler("z", yaw - heading(self._settled_quat))
        quat = (turn * rotation.from_quat(self._settled_quat)).as_quat()
        self._call(p.resetBasePositionAndOrientation, self._robot, [x, y, self._settled_pos[2]], quat)
        lin, ang = self._call(p.getBaseVelocity, self._robot)
        self._call(p.resetBaseVelocity, self._robot, turn.apply(lin), turn.apply(ang))

    def pose(self) -> tuple[float, float, float]:
        """True world pose (x, y, yaw)."""
        pos, quat = self._call(p.getBasePositionAndOrientation, self._robot)
        return float(pos[0]), float(pos[1]), heading(quat)

    def measured_pose(self) -> tuple[float, float, float]:
        """:meth:`pose` with the perturbation's Gaussian measurement noise."""
        x, y, yaw = self.pose()
        pert = self.perturbation
        dx, dy = self._rng.normal(0.0, pert.pose_noise_xy, 2) if pert.pose_noise_xy else (0.0, 0.0)
        dyaw = self._rng.normal(0.0, pert.pose_noise_yaw) if pert.pose_noise_yaw else 0.0
        return x + dx, y + dy, math.atan2(math.sin(yaw + dyaw), math.cos(yaw + dyaw))

    def run_skill(self, params, zero_posture_s: float = 1.0) -> SkillResult:
        """Run a skill from wherever the robot stands, then hold all targets at 0
        for ``zero_posture_s`` (unrecorded) so the next skill starts from a
        standing posture. State positions are world-frame offsets from the
        base position at the start of this skill; rotvec is the absolute world
        orientation. ``collided``: any robot-obstacle contact during either phase."""
        params = controller.validate_params(params, batch=False)[0]
        hit = [False]
        obstacles = set(self._obstacles)

        def check():
            if not hit[0] and obstacles:
                contacts = self._call(p.getContactPoints, bodyA=self._robot)
                hit[0] = any(c[2] in obstacles for c in contacts)

        origin = np.array(self._call(p.getBasePositionAndOrientation, self._robot)[0])
        states, actions = self._rollout(params, origin, check)
        zero = np.zeros(len(self._joint_ids))
        for _ in range(round(zero_posture_s / self.config.control_dt)):
            self._command(zero, self._read_joints()[0])
            self._step(check)
        return SkillResult(states, actions, hit[0])

    # -- lifetime -----------------------------------------------------------

    def close(self):
        """Disconnect the world (idempotent)."""
        if getattr(self, "_client", None) is not None:
            with contextlib.suppress(p.error):
                p.disconnect(physicsClientId=self._client)
        self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        # at interpreter exit pybullet may already be torn down
        with contextlib.suppress(Exception):
            self.close()


def step_study(
    steps=(0.001, 0.002, 0.0025, 0.005),
    n: int = 50,
    seed: int = 0,
    solver_iterations=(50,),
    reference: SimConfig = SimConfig(physics_step=0.001),
):
    """Final (x, y, yaw) of ``n`` uniform random controllers at each physics
    step x solver-iteration count, against the ``reference`` world; one dict
    per variant with median / 90th-percentile absolute deviations and the
    wall time per episode. (Steps must divide the 10 ms control period.)"""
    params = np.random.default_rng(seed).uniform(size=(n, controller.N_PARAMS))
    ref, _ = _final_poses(reference, params)
    rows = []
    for iterations in solver_iterations:
        for dt in steps:
            out, seconds = _final_poses(replace(reference, physics_step=dt, solver_iterations=iterations), params)
            dev = np.abs(out - ref)
            dev[:, 2] = np.abs((out[:, 2] - ref[:, 2] + np.pi) % (2 * np.pi) - np.pi)
            row = {"physics_step": dt, "solver_iterations": iterations, "s_per_episode": seconds}
            for j, name in enumerate(("x", "y", "yaw")):
                row[f"{name}_median"] = float(np.median(dev[:, j]))
                row[f"{name}_p90"] = float(np.percentile(dev[:, j], 90))
            rows.append(row)
    return rows


def _final_poses(config: SimConfig, params) -> tuple[np.ndarray, float]:
    """Final (x, y, yaw) of each controller, and wall seconds per episode."""
    with HexapodSim(config) as sim:
        t0 = time.perf_counter()
        finals = np.array([sim.episode(x)[0][-1] for x in params])
        seconds = (time.perf_counter() - t0) / len(params)
    yaw = [heading(q) for q in _rotation().from_rotvec(finals[:, 0:3]).as_quat()]
    return np.stack([finals[:, 3], finals[:, 4], yaw], -1), seconds
