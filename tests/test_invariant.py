"""DA-QD (invariant model): the heading-frame state, episode holdouts, the spread limit."""

import dataclasses

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from daqd.algorithms import get_algorithm, typed_sections
from daqd.config import ConfigError
from daqd.models.config import EnsembleConfig, TrainingConfig
from daqd.models.ensemble import ProbabilisticEnsemble
from daqd.models.frames import REPRESENTATIONS, heading_features, heading_states
from daqd.models.imagination import disagreement, imagine
from daqd.models.replay import ReplayBuffer
from daqd.models.training import episode_split, make_optimizer, train
from daqd.tasks import get_task
from daqd.trajectory import ANG_VEL, LIN_VEL, POS, ROTVEC, T, Trajectory

from fakes import FakeEvaluator, fake_run

pytestmark = pytest.mark.usefixtures("one_torch_thread")
OMNI = get_task("omni")
HEADING = EnsembleConfig(hidden=(16, 16), state="heading", disagreement="position")


def turning_states(n=3, seed=0):
    """Smooth episodes that walk and turn through +-pi, velocities consistent with the path."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, T + 1)
    states = np.zeros((n, T + 1, 48))
    yaw = (rng.uniform(-1, 1, (n, 1)) * 5.0) * t  # up to 5 rad: the rotation vector wraps
    states[..., POS.start] = rng.normal(size=(n, 1)) * t
    states[..., POS.start + 1] = rng.normal(size=(n, 1)) * t
    states[..., POS.start + 2] = 0.01 * np.sin(9 * t)
    roll = 0.05 * np.sin(7 * t) * np.ones((n, 1))
    rot = Rotation.from_euler("ZYX", np.stack([yaw, 0.03 * np.cos(5 * t) * np.ones((n, 1)), roll], -1).reshape(-1, 3))
    states[..., ROTVEC] = rot.as_rotvec().reshape(n, T + 1, 3)
    states[..., 6:24] = rng.normal(size=(n, T + 1, 18)) * 0.2
    states[..., ANG_VEL] = rng.normal(size=(n, T + 1, 3))
    states[..., LIN_VEL] = rng.normal(size=(n, T + 1, 3))
    states[..., 30:48] = rng.normal(size=(n, T + 1, 18))
    return states


def test_heading_features_rebuild_the_state_and_their_changes_the_path():
    states = turning_states()
    feats, yaw = heading_features(states)
    assert feats.shape == (3, T + 1, 46)
    assert np.abs(feats[..., 0:3]).max() < 0.2  # orientation relative to the heading: roll and pitch only
    pose = np.stack([states[..., POS.start], states[..., POS.start + 1], np.unwrap(yaw, axis=-1)], -1)
    np.testing.assert_allclose(heading_states(feats, pose), states, atol=1e-9)
    # integrating the targets from the start gives back the path, through the rotation vector's wrap
    rep = REPRESENTATIONS["heading"]
    for ep in states:
        d = rep.targets(ep[:-1], ep[1:]).astype(np.float64)
        x = y = 0.0
        th = yaw[0, 0] if ep is states[0] else heading_features(ep[:1])[1][0]
        for k in range(T):
            c, s = np.cos(th), np.sin(th)
            x, y, th = x + c * d[k, 46] - s * d[k, 47], y + s * d[k, 46] + c * d[k, 47], th + d[k, 48]
        np.testing.assert_allclose([x, y], ep[-1, POS][:2], atol=1e-4)
        assert abs(np.angle(np.exp(1j * (th - heading_features(ep[-1:])[1][0])))) < 1e-4


def _start(shift=(0.0, 0.0), turn=0.0):
    start = turning_states(1, seed=3)[0, 0].copy()
    rot = Rotation.from_euler("z", turn) * Rotation.from_rotvec(start[ROTVEC])
    start[ROTVEC] = rot.as_rotvec()
    start[POS.start:POS.start + 2] = shift  # body-frame velocities and joints: unchanged
    return start


def _small_model(state):
    model = ProbabilisticEnsemble(dataclasses.replace(HEADING, state=state), seed=1)
    with torch.no_grad():
        model.weights[-1].mul_(0.05)  # small steps: a rollout that stays in range
        model.target_std.fill_(0.1)
    return model


def test_a_heading_model_predicts_the_same_walk_from_any_start_and_heading():
    model = _small_model("heading")
    params = np.random.default_rng(0).random((5, 36))
    base = imagine(model, params, _start()).final[..., POS][..., :2]
    shifted = imagine(model, params, _start(shift=(0.3, -0.2))).final[..., POS][..., :2]
    turned = imagine(model, params, _start(turn=np.pi / 2)).final[..., POS][..., :2]
    assert np.abs(base).max() > 0.01  # it moves
    np.testing.assert_allclose(shifted, base + [0.3, -0.2], atol=1e-4)
    np.testing.assert_allclose(turned, np.stack([-base[..., 1], base[..., 0]], -1), atol=1e-4)
    # the authors' model has the position among its inputs: it is not invariant
    authors = _small_model("authors")
    a_base = imagine(authors, params, _start()).final[..., POS][..., :2]
    a_shift = imagine(authors, params, _start(shift=(0.3, -0.2))).final[..., POS][..., :2]
    assert np.abs(a_shift - (a_base + [0.3, -0.2])).max() > 1e-3


def test_position_disagreement_is_the_members_spread_in_metres():
    states = np.zeros((3, 2, T + 1, 48))
    states[:, 0, -1, POS.start] = [0.0, 0.3, 0.6]  # skill 0: members 0.3 m apart on a line
    traj = Trajectory(states, np.zeros((3, 2, T, 18)))
    np.testing.assert_allclose(disagreement(traj, "position"), [0.2, 0.0])
    with pytest.raises(ValueError, match="position"):
        disagreement(traj, "entropy")


def test_the_episode_holdout_holds_whole_episodes():
    rng = np.random.default_rng(0)
    cfg = TrainingConfig(holdout_split="episode", holdout_fraction=0.25)
    n, length = 10 * 30 + 7, 30  # a wrapped ring: the oldest 7 transitions are part of an episode
    train_rows, test_rows = (r.numpy() for r in episode_split(n, length, cfg, rng))
    assert sorted(np.concatenate([train_rows, test_rows]).tolist()) == list(range(n))
    episode = (n - 1 - np.arange(n)) // length
    held = set(episode[test_rows].tolist())
    assert held.isdisjoint(episode[train_rows].tolist()) and len(held) == round(0.25 * n / length)
    with pytest.raises(ValueError, match="2 episodes"):
        episode_split(30, 30, cfg, rng)


def test_a_heading_model_learns_from_whole_episodes():
    rng = np.random.default_rng(1)
    states = turning_states(6, seed=2)
    buffer = ReplayBuffer(10_000)
    buffer.add_episodes(rng.random((6, 36)), states, rng.uniform(-1, 1, (6, T, 18)))
    model = ProbabilisticEnsemble(HEADING, seed=0)
    cfg = TrainingConfig(holdout_split="episode", max_steps=40, batch_size=64)
    info = train(model, make_optimizer(model, cfg), buffer, cfg, rng)
    assert info["n_holdout"] % T == 0 and info["n_holdout"] > 0 and info["steps"] == 40
    assert model.input_mean.shape == (64,) and model.target_mean.shape == (49,)


def test_the_invariant_algorithm_resolves_its_sections_and_refuses_bad_combinations():
    typed = typed_sections("daqd-inv", OMNI, {})
    assert typed["ensemble"].state == "heading" and typed["ensemble"].disagreement == "position"
    assert typed["training"].holdout_split == "episode" and typed["training"].max_steps == 100_000
    assert typed["ensemble"].step == 5 and typed["training"].train_every_evals == 100
    # the members' mean is on by default, the spread limit off; both are switches
    assert typed["discovery"].aggregate == "mean" and typed["discovery"].max_spread is None
    on = typed_sections("daqd-inv", OMNI, {"invariant": {"mean_of_members": False, "max_spread": 2.0}})
    assert on["discovery"].aggregate == "member0" and on["discovery"].max_spread == 2.0
    # each element is a switch: off, the shared section's value stays
    off = typed_sections("daqd-inv", OMNI, {"invariant": {"heading_state": False, "max_spread": None},
                                            "training": {"max_steps": 7}})
    assert off["ensemble"].state == "authors" and off["discovery"].max_spread is None
    assert off["training"].max_steps == 100_000
    # the authors' DA-QD is unchanged
    daqd = typed_sections("daqd", OMNI, {})
    assert daqd["ensemble"].state == "authors" and daqd["discovery"].aggregate == "member0"
    assert daqd["ensemble"].step == 1 and daqd["training"].train_every_evals == 500
    with pytest.raises(ConfigError, match="invariant.model_step must be a divisor of 300, got 7"):
        typed_sections("daqd-inv", OMNI, {"invariant": {"model_step": 7}})
    with pytest.raises(ConfigError, match="disagreement: position"):
        typed_sections("daqd", OMNI, {"discovery": {"max_spread": 1.0}})
    with pytest.raises(ConfigError, match="base_velocity_frame"):
        typed_sections("daqd-inv", OMNI, {"sim": {"base_velocity_frame": "world"}})
    with pytest.raises(ConfigError, match="invariant"):
        typed_sections("daqd-inv", OMNI, {"invariant": {"max_spread": -1}})


def test_the_spread_limit_keeps_uncertain_skills_out_of_imagination():
    from daqd.qd.emitters import ImaginationEmitter, IsoLineEmitter

    class Unsure:  # predicts the truth, with a disagreement that grows with the first gene
        task = OMNI

        def predict(self, genotypes):
            from fakes import fake_states

            d, f = OMNI.evaluate(fake_states(genotypes))
            return d, f, genotypes[:, 0]

    run = fake_run("qd", 300, 0)
    while not run.finished:
        run.step()
    rng = np.random.default_rng(0)
    emitter = ImaginationEmitter(Unsure(), IsoLineEmitter(0.01, 0.2), batch_size=100, min_additions=20,
                                 max_generations=5, max_disagreement=0.5)
    proposal = emitter.ask(run.archive, 100, rng)
    assert len(proposal) > 0 and proposal.predicted["disagreement"].max() <= 0.5


def test_a_tiny_invariant_run_writes_a_heading_model(tmp_path):
    from daqd import h5
    from daqd.experiment import build_run, write_model
    from daqd.transfer import load_model

    typed = typed_sections("daqd-inv", OMNI, {"ensemble": {"hidden": [8, 8]}, "invariant": {"max_steps": 10},
                                              "discovery": {"max_imagined_generations": 2, "batch_size": 50,
                                                            "min_imagined_additions": 10}})
    from daqd.hexapod.controller import targets_batch

    def robot(params):
        from fakes import fake_states

        return Trajectory(fake_states(params), targets_batch(params))

    run = build_run("daqd-inv", "omni", typed, evaluate=robot, start_state=np.zeros(48), seed=0, budget=400)
    while not run.finished:
        run.step()
    assert run.trainings and run.surrogate.model.config.state == "heading"
    path = write_model(tmp_path / "model.h5", run.surrogate, {"task": "omni"}, 0)
    model, start, _ = load_model(path)
    assert model.config.state == "heading" and model.config.disagreement == "position"
    assert h5.read_file(path, "daqd.dynamics_model").attrs["architecture"]


# --- the model's time step --------------------------------------------------------------


def test_coarse_episodes_are_every_kth_state_and_the_windows_of_actions_between():
    from daqd.models.frames import coarsen

    rng = np.random.default_rng(0)
    states, actions = rng.random((2, T + 1, 48)), rng.random((2, T, 18))
    s, a = coarsen(states, actions, 5)
    assert s.shape == (2, 61, 48) and a.shape == (2, 60, 90)
    np.testing.assert_array_equal(s[:, 7], states[:, 35])
    np.testing.assert_array_equal(a[:, 7].reshape(2, 5, 18), actions[:, 35:40])  # in time order
    s1, a1 = coarsen(states, actions, 1)
    np.testing.assert_array_equal(s1, states)
    np.testing.assert_array_equal(a1, actions)
    with pytest.raises(ValueError, match="does not divide"):
        coarsen(states, actions, 7)


@pytest.mark.parametrize("state", ["authors", "heading"])
def test_a_coarse_model_predicts_every_kth_state_and_interpolates_between(state):
    """Imagination with step k = T/k predictions, each from the state and the window of k
    actions, and the control steps in between on the line between two predictions."""
    from daqd.hexapod.controller import targets_batch
    from daqd.models.frames import heading_features, heading_states

    k = 5
    model = ProbabilisticEnsemble(dataclasses.replace(HEADING, state=state, step=k), seed=1)
    assert model.in_dim == (46 if state == "heading" else 48) + 18 * k
    genotypes = np.random.default_rng(0).random((3, 36))
    start = turning_states(1)[0, 0]
    traj = imagine(model, genotypes, start)
    assert traj.states.shape == (4, 3, T + 1, 48) and traj.actions.shape == (4, 3, T, 18)
    windows = torch.from_numpy(targets_batch(genotypes).astype(np.float32).reshape(3, T // k, 18 * k))
    # the same rollout by hand, with the unfolded network
    s = np.broadcast_to(start, (4, 3, 48)).astype(np.float64)
    if state == "heading":
        feats, yaw = heading_features(s)
        pose = np.stack([s[..., POS.start], s[..., POS.start + 1], yaw], -1)
    for j in range(4):  # the first few predictions
        np.testing.assert_allclose(traj.states[:, :, j * k], s, atol=2e-4)
        with torch.no_grad():
            if state == "authors":
                s = s + model.predict_delta(torch.tensor(s, dtype=torch.float32), windows[:, j]).numpy()
                continue
            d = model.predict_delta(torch.tensor(feats, dtype=torch.float32), windows[:, j]).numpy().astype(np.float64)
        c, sn = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        feats = feats + d[..., :46]
        pose = pose + np.stack([c * d[..., 46] - sn * d[..., 47], sn * d[..., 46] + c * d[..., 47], d[..., 48]], -1)
        s = heading_states(feats, pose)
    # in between: on the line (the heading model's: of its features and pose, so that the
    # orientation in between is one)
    a, b, mid = (traj.states[:, :, t].astype(np.float64) for t in (10, 15, 12))
    # the heading model's orientation and velocities pass through its yaw (not linear in the
    # state); position, height and joints are
    linear = np.r_[POS, 6:24, 30:48] if state == "heading" else slice(None)
    np.testing.assert_allclose(mid[..., linear], (a + (b - a) * 0.4)[..., linear], rtol=1e-4, atol=1e-5)
    if state == "heading":  # and the yaw in between is the interpolated one, unwrapped
        yaw10, yaw12, yaw15 = np.unwrap([heading_features(traj.states[:, :, t].astype(np.float64))[1]
                                         for t in (10, 12, 15)], axis=0)
        np.testing.assert_allclose(yaw12, yaw10 * 0.6 + yaw15 * 0.4, atol=2e-3)


def test_a_coarse_surrogate_learns_from_coarse_transitions_and_derives_their_actions():
    """The buffer holds (s_t, a_t..a_t+k-1, s_t+k), t = 0, k, ...: the real episode's states,
    not interpolated; the actions a checkpoint derives from the genotype are those, bit for
    bit (so a resumed run rebuilds the same ring)."""
    from daqd.hexapod.controller import targets_batch
    from daqd.models.surrogates import DynamicsSurrogate
    from fakes import fake_states

    sur = DynamicsSurrogate(OMNI, np.zeros(48), dataclasses.replace(HEADING, step=10),
                            TrainingConfig(holdout_split="episode", max_steps=5, batch_size=16), seed=0)
    genotypes = np.random.default_rng(0).random((4, 36))
    real = Trajectory(fake_states(genotypes), targets_batch(genotypes))
    sur.observe(genotypes, real)
    s, a, s1 = sur.buffer.arrays()
    assert len(s) == 4 * 30 and sur.buffer.episode_length == 30 and sur.buffer.capacity == 100_000
    np.testing.assert_array_equal(s.reshape(4, 30, 48), real.states[:, :-1:10].astype(np.float32))
    np.testing.assert_array_equal(s1.reshape(4, 30, 48), real.states[:, 10::10].astype(np.float32))
    derived = sur.episode_actions(genotypes, 30)
    assert derived.shape == (4, 30, 180)
    assert derived.tobytes() == a.reshape(4, 30, 180).tobytes()
    assert sur.maybe_train(0)["n_transitions"] == 120
    assert sur.summary()["architecture"]["layer_sizes"][0] == 46 + 180
