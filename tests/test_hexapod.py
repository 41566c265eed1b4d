"""Robot description, pybullet world and evaluator pool."""

import os
import signal
import subprocess
import sys
import threading
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import pytest

from daqd.config import ConfigError, from_dict
from daqd.errors import WorkerDied
from daqd.hexapod import controller, robot
from daqd.hexapod.evaluator import Evaluator
from daqd.hexapod.sim import REALITY_GAP, HexapodSim, Perturbation, SimConfig
from daqd.trajectory import ANG_VEL, LIN_VEL, POS, QDOT, Q, ROTVEC, STATE_DIM, T


def tripod(forward: bool = True) -> np.ndarray:
    """Alternating-tripod gait: legs {0, 2, 4} against {1, 3, 5}, left coxae
    (legs 3-5, mirrored mounts) in antiphase with the right ones; femurs lead
    their coxa by 1/8 period to walk along +x, lag by 3/8 to walk along -x."""
    lift = 0.125 if forward else 0.625
    params = np.zeros((6, 6))
    for leg in range(6):
        group = 0.5 * (leg % 2)
        side = 0.5 * (leg >= 3)
        params[leg] = [1.0, (group + side) % 1, 0.5, 1.0, (group + lift) % 1, 0.5]
    return params.ravel()


@pytest.fixture(scope="module")
def sim():
    with HexapodSim() as world:
        yield world


@pytest.fixture(scope="module")
def random_params():
    return np.random.default_rng(0).uniform(size=(4, controller.N_PARAMS))


# -- robot ------------------------------------------------------------------


def _urdf_masses(text):
    return [float(m.get("value")) for m in ET.fromstring(text).iter("mass")]


def test_urdf_total_mass_and_structure():
    root = ET.fromstring(robot.urdf())
    assert sum(_urdf_masses(robot.urdf())) == pytest.approx(2.468, abs=5e-4)
    assert robot.TOTAL_MASS == pytest.approx(2.468, abs=5e-4)
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert len(joints) == 18
    assert joints["leg_3_1_2"].find("axis").get("xyz") == "0 1 0"
    assert joints["leg_3_2_3"].find("axis").get("xyz") == "0 -1 0"
    assert float(joints["body_leg_5"].find("limit").get("effort")) == 40
    assert len(list(root.iter("sphere"))) == 12  # one foot per leg, visual + collision


def test_urdf_without_legs_keeps_indices():
    text = robot.urdf(removed_legs=(1, 4))
    names = {j.get("name") for j in ET.fromstring(text).iter("joint")}
    assert len(names) == 12 and "body_leg_1" not in names and "leg_5_2_3" in names
    assert sum(_urdf_masses(text)) == pytest.approx(robot.BODY_MASS + 4 * (0.0199 + 0.1872 + 0.0911))
    with pytest.raises(ValueError, match="0..5"):
        robot.urdf(removed_legs=(6,))


def test_loaded_robot_mass(sim):
    masses = [p.getDynamicsInfo(sim._robot, link, physicsClientId=sim._client)[0] for link in range(-1, 18)]
    assert sum(masses) == pytest.approx(2.468, abs=5e-4)


# -- config -----------------------------------------------------------------


def test_sim_config_validation():
    with pytest.raises(ConfigError, match="whole multiple"):
        SimConfig(physics_step=0.004)
    with pytest.raises(ConfigError, match="physics_step"):
        SimConfig(physics_step=0.01)
    with pytest.raises(ConfigError, match="frictio"):
        from_dict(SimConfig, {"frictio": 0.5})
    with pytest.raises(ConfigError, match="mass_scale"):
        Perturbation(mass_scale=0)


# -- episodes ---------------------------------------------------------------


def test_episode_layout(sim, random_params):
    states, actions = sim.episode(random_params[0])
    assert states.shape == (T + 1, STATE_DIM) and actions.shape == (T, 18)
    assert states.dtype == actions.dtype == np.float64
    np.testing.assert_array_equal(states[0], sim.start_state())
    np.testing.assert_array_equal(states[0, POS], 0.0)
    np.testing.assert_array_equal(actions, controller.targets(random_params[0]))
    # the servo tracks the command: joints stay near their targets
    assert np.abs(states[1:, Q] - actions).mean() < 0.1


def test_episode_is_repeatable_whatever_ran_before(sim, random_params):
    first = sim.episode(random_params[0])
    sim.episode(random_params[1])
    sim.place(0.5, -0.3, 1.0)
    sim.run_skill(random_params[2], zero_posture_s=0.1)
    again = sim.episode(random_params[0])
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])


def test_tripod_walks_forward(sim):
    states, _ = sim.episode(tripod())
    x, y = states[-1, POS][:2]
    assert x > 0.4 and abs(y) < 0.2


def test_base_velocities_are_in_the_body_frame_as_dart_reports_them(sim, random_params):
    from scipy.spatial.transform import Rotation

    with HexapodSim(SimConfig(base_velocity_frame="world")) as world_sim:
        world, _ = world_sim.episode(random_params[1])
    body, _ = sim.episode(random_params[1])
    # the same episode: only the velocities' frame differs
    np.testing.assert_array_equal(body[:, :ANG_VEL.start], world[:, :ANG_VEL.start])
    np.testing.assert_array_equal(body[:, LIN_VEL.stop:], world[:, LIN_VEL.stop:])
    turn = Rotation.from_rotvec(body[:, ROTVEC])  # base to world
    np.testing.assert_allclose(turn.apply(body[:, LIN_VEL]), world[:, LIN_VEL], atol=1e-12)
    np.testing.assert_allclose(turn.apply(body[:, ANG_VEL]), world[:, ANG_VEL], atol=1e-12)
    assert np.abs(np.abs(body[:, LIN_VEL]) - np.abs(world[:, LIN_VEL])).max() > 1e-3  # the skill turns
    # the world-frame velocity integrates to the displacement (the body-frame one would not)
    moved = world[:, LIN_VEL][1:, :2].sum(axis=0) * SimConfig().control_dt
    np.testing.assert_allclose(moved, world[-1, POS][:2], atol=0.05)


def test_damaged_robot_still_walks():
    with HexapodSim(removed_legs=(1,)) as world:
        assert len(world.active_slots) == 15
        states, actions = world.episode(tripod())
    assert np.linalg.norm(states[-1, POS][:2]) > 0.1
    removed = slice(3, 6)
    np.testing.assert_array_equal(states[:, Q][:, removed], 0.0)
    np.testing.assert_array_equal(states[:, QDOT][:, removed], 0.0)
    assert actions.shape == (T, 18)  # the commands are those of the intact controller


def test_reality_gap_world_differs(sim):
    with HexapodSim(perturbation=REALITY_GAP, seed=3) as world:
        masses = [p.getDynamicsInfo(world._robot, link, physicsClientId=world._client)[0] for link in range(-1, 18)]
        assert sum(masses) == pytest.approx(2.468 * 1.1, abs=1e-3)
        gap = world.episode(tripod())[0][-1, POS]
        noisy = np.array([world.measured_pose() for _ in range(200)])
        true = np.array(world.pose())
    assert not np.allclose(gap, sim.episode(tripod())[0][-1, POS], atol=1e-3)
    assert np.std(noisy[:, 0]) == pytest.approx(0.02, rel=0.3)
    np.testing.assert_allclose(noisy.mean(axis=0), true, atol=0.01)


# -- navigation -------------------------------------------------------------


def test_place_pose_and_collisions():
    with HexapodSim(obstacles=[(0.5, 0.0, 0.08)]) as world:
        world.place(0.0, 0.0, 0.0)
        hit = world.run_skill(tripod(), zero_posture_s=0.2)
        assert hit.collided and hit.states.shape == (T + 1, STATE_DIM)
        world.place(-0.2, 0.1, np.pi / 2)  # walks towards +y, past the obstacle
        x, y, yaw = world.pose()
        assert (x, y, yaw) == pytest.approx((-0.2, 0.1, np.pi / 2), abs=1e-3)
        free = world.run_skill(tripod(), zero_posture_s=0.2)
        assert not free.collided
        np.testing.assert_array_equal(free.states[0, POS], 0.0)
        x1, y1, _ = world.pose()
        # positions are world-frame offsets from the skill's start
        assert free.states[-1, POS][:2] == pytest.approx((x1 + 0.2, y1 - 0.1), abs=0.05)
        assert y1 - 0.1 > 0.3


# -- evaluator --------------------------------------------------------------


def test_evaluator_bit_identical_for_any_split(random_params):
    with Evaluator(workers=0) as ev0:
        ref = ev0.evaluate(random_params)
        start = ev0.start_state
    with Evaluator(workers=2) as ev2:
        np.testing.assert_array_equal(ev2.start_state, start)
        whole = ev2.evaluate(random_params)
        order = [3, 1, 0, 2]
        shuffled = ev2.evaluate(random_params[order])
        single = ev2.evaluate(random_params[2:3])
        empty = ev2.evaluate(np.zeros((0, controller.N_PARAMS)))
    with Evaluator(workers=1) as ev1:
        one = ev1.evaluate(random_params[1:])
    np.testing.assert_array_equal(whole.states, ref.states)
    np.testing.assert_array_equal(whole.actions, ref.actions)
    np.testing.assert_array_equal(shuffled.states, ref.states[order])
    np.testing.assert_array_equal(single.states, ref.states[2:3])
    np.testing.assert_array_equal(one.states, ref.states[1:])
    assert whole.states.dtype == np.float64 and empty.states.shape == (0, T + 1, STATE_DIM)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.full((2, 35), 0.5), "shape"),
        (np.full(36, 0.5), "shape"),
        (np.where(np.eye(1, 36, 4, dtype=bool), np.nan, 0.5), "NaN"),
        (np.where(np.eye(1, 36, 7, dtype=bool), 1.5, 0.5), r"\[0, 1\].*column 7"),
    ],
)
def test_bad_params_are_named(bad, message):
    ev = Evaluator(workers=0)
    with pytest.raises(ValueError, match=message):
        ev.evaluate(bad)
    ev.close()


def test_killed_worker_raises_not_hangs(random_params):
    ev = Evaluator(workers=2)
    with pytest.raises(ValueError, match="NaN"):  # rejected before anything is sent
        ev.evaluate(np.full((2, 36), np.nan))
    assert ev.evaluate(random_params[:2]).states.shape == (2, T + 1, STATE_DIM)
    victim = ev._procs[1]
    killer = threading.Timer(0.3, os.kill, (victim.pid, signal.SIGKILL))
    killer.start()
    with pytest.raises(WorkerDied, match=r"worker 1 .*was killed by SIGKILL"):
        ev.evaluate(np.tile(random_params, (10, 1)))
    killer.join()
    assert not any(proc.is_alive() for proc in ev._procs)  # the survivor was stopped too
    with pytest.raises(RuntimeError, match="closed"):
        ev.evaluate(random_params[:1])
    ev.close()


def test_close_leaves_no_processes():
    ev = Evaluator(workers=1)
    procs = list(ev._procs)
    ev.close()
    ev.close()
    assert all(proc.exitcode is not None for proc in procs)


def test_worker_code_does_not_import_torch():
    code = "import sys, daqd.hexapod.evaluator, daqd.benchmarks.sim; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


#: run in a subprocess: the controller's targets, two episodes and their omni fitness, saved
_EPISODES = """
import sys
import numpy as np
from daqd import tasks
from daqd.hexapod import controller
from daqd.hexapod.sim import HexapodSim
params = np.random.default_rng(3).uniform(size=(2, 36))
with HexapodSim() as sim:
    states = np.stack([sim.episode(g)[0] for g in params])
np.savez(sys.argv[1], kernel=controller.KERNEL, targets=controller.targets_batch(params), states=states,
         fitness=tasks.omni_fitness(states), forward=tasks.forward_descriptor(states))
"""


@pytest.mark.slow
def test_episodes_do_not_depend_on_numpys_cpu_specific_paths(tmp_path):
    """numpy takes its own AVX-512 exp and arctan2 where the CPU has them; they differ from
    the C library's in the last bit, and the simulator turns a bit into another walk (the
    reference's QD runs, made on a CPU without AVX-512, came out otherwise on one with it).
    With every numpy path above its baseline switched off, the same episodes, bit for bit."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy 1.x (pyproject allows >= 1.24)
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    above = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
    if not above:
        pytest.skip("numpy takes no CPU-specific path on this CPU: nothing to switch off")
    found = {}
    for name, extra in (("native", {}), ("baseline", {"NPY_DISABLE_CPU_FEATURES": " ".join(above)})):
        out = tmp_path / f"{name}.npz"
        subprocess.run([sys.executable, "-c", _EPISODES, str(out)], check=True, env={**os.environ, **extra})
        with np.load(out, allow_pickle=False) as f:
            found[name] = {k: f[k] for k in f.files}
    for key, value in found["native"].items():
        np.testing.assert_array_equal(value, found["baseline"][key], err_msg=f"{key} (switched off: {above})")
