"""Dynamics ensemble, training, replay, imagination, direct model and surrogates."""

import copy
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from daqd.config import ConfigError, from_dict
from daqd.hexapod.controller import targets_batch
from daqd.models.direct import DirectConfig, DirectModel
from daqd.models.ensemble import EnsembleConfig, ProbabilisticEnsemble
from daqd.models.imagination import aggregate, disagreement, folded_layers, imagine
from daqd.models.replay import ReplayBuffer
from daqd.models.surrogates import DirectSurrogate, DynamicsSurrogate, rng_from_state, rng_state
from daqd.models.training import TrainingConfig, make_optimizer, train
from daqd.tasks import get_task
from daqd.trajectory import T, Trajectory

SMALL = EnsembleConfig(hidden=(32, 32))


# tiny models: one torch thread (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("one_torch_thread")
START = np.zeros(48)
START[5] = -0.014


def linear_system(rng, n):
    """Transitions of s' = s + 0.1 tanh(A s + B a): smooth, learnable, nonlinear."""
    A = rng.normal(size=(48, 48)) / 7
    B = rng.normal(size=(18, 48)) / 4
    s = rng.normal(size=(n, 48)).astype(np.float32)
    a = rng.uniform(-1, 1, size=(n, 18)).astype(np.float32)
    s1 = s + 0.1 * np.tanh(s @ A + a @ B)
    return s, a, s1.astype(np.float32)


def fake_episodes(rng, n):
    """Real-looking Trajectories (n, 301, 48) driven by the controller's actions."""
    params = rng.random((n, 36))
    actions = targets_batch(params)
    states = np.zeros((n, T + 1, 48))
    states[:, 0] = START
    drift = rng.normal(scale=0.01, size=(n, 1, 48))
    for t in range(T):
        states[:, t + 1] = 0.98 * states[:, t] + drift[:, 0] + 0.01 * np.pad(actions[:, t], ((0, 0), (6, 24)))
    return params, Trajectory(states, actions)


def fitted_model(seed=0, cfg=SMALL):
    """A model with non-trivial normaliser statistics, so folding is exercised."""
    rng = np.random.default_rng(seed)
    model = ProbabilisticEnsemble(cfg, seed=seed)
    s, a, s1 = linear_system(rng, 500)
    model.fit_normaliser(np.concatenate([s * 3 + 1, a], 1), (s1 - s) * 0.5 + 0.2)
    return model


# --- ensemble -------------------------------------------------------------


def test_config_validation():
    with pytest.raises(ConfigError, match="weight_decay"):
        EnsembleConfig(weight_decay=(1e-5,))
    with pytest.raises(ConfigError, match="logstd_min"):
        EnsembleConfig(logstd_min=1.0, logstd_max=0.0)
    with pytest.raises(ConfigError, match="unknown"):
        from_dict(EnsembleConfig, {"member": 4})
    assert from_dict(EnsembleConfig, {"hidden": [8, 8]}).hidden == (8, 8)
    with pytest.raises(ConfigError):
        TrainingConfig(holdout_fraction=1.5)


def test_logstd_bounds_respected():
    cfg = EnsembleConfig(members=2, hidden=(16,), logstd_min=-0.5, logstd_max=0.3, weight_decay=(0.0, 0.0))
    model = ProbabilisticEnsemble(cfg)
    with torch.no_grad():
        for w in model.weights:
            w.mul_(1000.0)
        _, logstd = model(torch.randn(2, 256, 66))
    # The authors' two softplus steps bound log-std to (min, min + softplus(max - min)]:
    # the second step lifts the upper bound slightly above `max` (1.127 for [-1, 1]).
    upper = -0.5 + np.log1p(np.exp(0.8))
    assert logstd.min() >= -0.5 and logstd.max() <= upper + 1e-6
    assert logstd.min() < -0.49 and logstd.max() > upper - 1e-3  # saturated both ways


def test_batched_members_equal_one_by_one():
    model = fitted_model()
    x = torch.randn(4, 7, 66)
    with torch.no_grad():
        mean, logstd = model(x)
        for e in range(4):
            h = x[e]
            for i, (w, b) in enumerate(model.layers()):
                h = h @ w[e] + b[e, 0]
                if i < len(model.weights) - 1:
                    h = torch.relu(h)
            torch.testing.assert_close(mean[e], h[:, :48])
            softplus = torch.nn.functional.softplus
            bounded = 1 - softplus(1 - h[:, 48:])
            bounded = -1 + softplus(bounded + 1)
            torch.testing.assert_close(logstd[e], bounded)


def test_state_round_trip_gives_identical_predictions():
    model = fitted_model()
    s, a = np.random.default_rng(1).normal(size=(2, 4, 9, 48)), np.random.default_rng(2).normal(size=(9, 18))
    state = copy.deepcopy(model.state())
    fresh = ProbabilisticEnsemble(SMALL, seed=123)
    fresh.load_state(state)
    rebuilt = ProbabilisticEnsemble.from_state(state)
    with torch.no_grad():
        expected = model.step(s[0], a)
        assert torch.equal(fresh.step(s[0], a), expected)
        assert torch.equal(rebuilt.step(s[0], a), expected)
    with pytest.raises(ValueError, match="model state is for"):
        ProbabilisticEnsemble(EnsembleConfig(hidden=(8, 8))).load_state(state)
    assert model.architecture()["layer_sizes"] == [66, 32, 32, 96]


def test_init_is_seeded_without_the_global_rng():
    torch.manual_seed(0)
    a = ProbabilisticEnsemble(SMALL, seed=5).state()
    torch.manual_seed(1)
    b = ProbabilisticEnsemble(SMALL, seed=5).state()
    for k in a["weights"]:
        np.testing.assert_array_equal(a["weights"][k], b["weights"][k])
    w = a["weights"]["layer0"]
    assert np.abs(w).max() <= 2 / (2 * np.sqrt(66)) and not np.array_equal(w[0], w[1])


# --- replay ---------------------------------------------------------------


def test_replay_fifo_order_and_capacity():
    def rows(lo, hi):  # transition i carries i in its action
        i = np.arange(lo, hi)[:, None]
        return i * np.ones(2), i, np.zeros((hi - lo, 2))

    buf = ReplayBuffer(capacity=5, state_dim=2, action_dim=1)
    buf.add(*rows(0, 3))
    assert len(buf) == 3 and buf.arrays()[1].ravel().tolist() == [0, 1, 2]
    buf.add(*rows(3, 7))
    assert len(buf) == 5 and buf.transitions_seen == 7
    assert buf.arrays()[1].ravel().tolist() == [2, 3, 4, 5, 6]
    assert buf.arrays()[0].dtype == np.float32
    buf.add(*rows(7, 20))  # more than capacity at once: the newest survive
    assert buf.arrays()[1].ravel().tolist() == [15, 16, 17, 18, 19]
    again = ReplayBuffer.from_state(copy.deepcopy(buf.state()))
    assert again.transitions_seen == 20
    for x, y in zip(again.arrays(), buf.arrays()):
        np.testing.assert_array_equal(x, y)
    _, a, _ = buf.sample(50, np.random.default_rng(0))
    assert set(a.ravel()) <= set(range(15, 20))


# --- training -------------------------------------------------------------


def test_training_lowers_holdout_loss():
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(10_000)
    buf.add(*linear_system(rng, 4000))
    model = ProbabilisticEnsemble(SMALL, seed=0)
    opt = make_optimizer(model, TrainingConfig())
    cfg = TrainingConfig(batch_size=128, max_steps=600)
    info = train(model, opt, buf, cfg, np.random.default_rng(1))
    assert info["n_holdout"] == 400 and info["n_train"] == 3600
    assert info["steps"] <= 600 and len(info["holdout_loss_history"]) == info["epochs"]
    hist = info["holdout_loss_history"]
    assert hist[-1] < hist[0]
    s, a, s1 = linear_system(np.random.default_rng(0), 4000)  # same system, same draws
    s, a, s1 = s[:500], a[:500], s1[:500]
    with torch.no_grad():
        pred = model.predict_delta(s, a).numpy()
    err = ((pred - (s1 - s)) / model.target_std.numpy()) ** 2
    assert err.mean() < 0.4  # predicting the mean Δ scores 1
    # warm start: a second call continues from the trained weights
    again = train(model, opt, buf, cfg, np.random.default_rng(2))
    assert again["holdout_loss_history"][0] < hist[0]


def test_training_is_deterministic_given_the_rng():
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(5000)
    buf.add(*linear_system(rng, 1000))
    cfg = TrainingConfig(batch_size=64, max_steps=40)
    weights = []
    for _ in range(2):
        model = ProbabilisticEnsemble(SMALL, seed=3)
        train(model, make_optimizer(model, cfg), buf, cfg, np.random.default_rng(7))
        weights.append(model.state()["weights"])
    for k in weights[0]:
        np.testing.assert_array_equal(weights[0][k], weights[1][k])


def _raw_logstd_physical(model, s, a):
    """The log-std before the soft bounds, in physical units (what the preserving refit keeps)."""
    h = model.normalise_inputs(model._inputs(s, a))
    for i, (w, b) in enumerate(model.layers()):
        h = torch.baddbmm(b, h, w)
        if i < len(model.weights) - 1:
            h = torch.relu(h)
    return (h[..., model.out_dim:] + torch.log(model.target_std)).numpy()


def test_preserving_refit_keeps_the_function_and_the_authors_refit_moves_it():
    model = fitted_model(seed=1)
    s, a, _ = linear_system(np.random.default_rng(5), 200)
    with torch.no_grad():
        before, raw_before = model.predict_delta(s, a).numpy(), _raw_logstd_physical(model, s, a)
    # new data with other statistics than the fitted ones
    s2, a2, s21 = linear_system(np.random.default_rng(6), 800)
    inputs, targets = np.concatenate([s2 * 0.5 - 2, a2], 1), (s21 - s2) * 3 - 1
    kept = copy.deepcopy(model)
    kept.fit_normaliser(inputs, targets)
    model.refit_normaliser_preserving(inputs, targets)
    np.testing.assert_array_equal(model.input_std.numpy(), kept.input_std.numpy())
    with torch.no_grad():
        after, raw_after = model.predict_delta(s, a).numpy(), _raw_logstd_physical(model, s, a)
        moved = kept.predict_delta(s, a).numpy()
    scale = np.abs(before).mean()
    assert np.abs(after - before).max() < 1e-4 * max(scale, 1)
    assert np.abs(moved - before).mean() > 0.1 * scale  # keeping the weights changes what they compute
    np.testing.assert_allclose(raw_after, raw_before, atol=1e-4)


def test_preserving_refit_of_an_unfitted_model_only_fits():
    model = ProbabilisticEnsemble(SMALL, seed=0)
    plain = ProbabilisticEnsemble(SMALL, seed=0)
    s, a, s1 = linear_system(np.random.default_rng(0), 300)
    x, y = np.concatenate([s * 3 + 1, a], 1), s1 - s
    model.refit_normaliser_preserving(x, y)
    plain.fit_normaliser(x, y)
    for k, v in plain.state()["weights"].items():
        np.testing.assert_array_equal(model.state()["weights"][k], v)


@pytest.mark.parametrize("refit", ["keep", "preserve", "fresh"])
def test_refit_modes_of_a_training_call(refit):
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(5000)
    buf.add(*linear_system(rng, 1000))
    cfg = TrainingConfig(batch_size=64, max_steps=40, refit=refit)
    model = ProbabilisticEnsemble(SMALL, seed=3)
    opt = make_optimizer(model, cfg)
    train(model, opt, buf, cfg, np.random.default_rng(7))
    first, std_first = model.state()["weights"], model.input_std.numpy().copy()
    buf.add(*(x * 2 for x in linear_system(np.random.default_rng(1), 1000)))  # the statistics move
    probe = copy.deepcopy(model)
    probe.reinitialise(torch.Generator().manual_seed(0))
    info = train(model, opt, buf, TrainingConfig(batch_size=64, max_steps=1, refit=refit), np.random.default_rng(8))
    assert info["steps"] == 1
    second = model.state()["weights"]
    # keep: one step of lr 1e-3 from the first call's weights; preserve: the same after the
    # first layer's rows were rescaled by the ratio of the input stds; fresh: unrelated weights
    rescaled = first["layer0"] * (model.input_std.numpy() / std_first)[:, None]
    near = {k: np.abs(second["layer0"] - w).max() < 0.01 for k, w in
            (("keep", first["layer0"]), ("preserve", rescaled))}
    assert near == {"keep": refit == "keep", "preserve": refit == "preserve"}
    if refit == "fresh":
        assert np.abs(second["layer0"] - first["layer0"]).max() > 0.1
    assert np.abs(probe.state()["weights"]["layer0"]).max() > 0  # reinitialise draws real weights


# --- imagination ----------------------------------------------------------


def test_imagine_shapes_member0_and_step_agreement():
    model = fitted_model()
    params = np.random.default_rng(0).random((3, 36))
    traj = imagine(model, params, START)
    assert traj.states.shape == (4, 3, T + 1, 48) and traj.actions.shape == (4, 3, T, 18)
    assert traj.states.dtype == np.float32
    np.testing.assert_allclose(traj.states[:, :, 0], np.broadcast_to(START, (4, 3, 48)).astype(np.float32))
    task = get_task("omni")
    d, f = aggregate(traj, task, "member0")
    np.testing.assert_array_equal(d, task.descriptor(traj.states[0]))
    np.testing.assert_array_equal(f, task.fitness(traj.states[0]))
    d, f = aggregate(traj, task, "mean")
    np.testing.assert_array_equal(f, task.fitness(traj.states.mean(0)))
    assert aggregate(traj, get_task("forward"))[0].shape == (3, 6)
    # the folded fast loop agrees with the model's own step
    s = torch.as_tensor(START, dtype=torch.float32).expand(4, 3, 48)
    a = targets_batch(params)
    with torch.no_grad():
        for t in range(20):
            s = model.step(s, a[:, t])
    np.testing.assert_allclose(traj.states[:, :, 20], s.numpy(), rtol=1e-4, atol=1e-4)
    chunked = imagine(model, params, START, chunk=2)
    np.testing.assert_allclose(chunked.states, traj.states, rtol=1e-4, atol=1e-4)


def test_folded_layers_match_normalised_forward():
    model = fitted_model()
    s, a = torch.randn(4, 5, 48), torch.randn(4, 5, 18)
    x = torch.cat([s, a], -1)
    h = x
    layers = folded_layers(model)
    for i, (w, b) in enumerate(layers):
        h = torch.baddbmm(b, h, w)
        if i < len(layers) - 1:
            h = h.relu()
    with torch.no_grad():
        torch.testing.assert_close(h, model.predict_delta(s, a), rtol=1e-4, atol=1e-5)


def test_disagreement():
    model = fitted_model()
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(p[:1].expand_as(p))
    params = np.random.default_rng(0).random((2, 36))
    np.testing.assert_array_equal(disagreement(imagine(model, params, START)), 0.0)
    assert (disagreement(imagine(fitted_model(), params, START)) > 0).all()
    # by hand: members at 0, 1, 2, 3 in every dim -> mean |gap| over 6 pairs = 10/6
    states = np.zeros((4, 1, T + 1, 48))
    states[:, 0, -1] = np.arange(4)[:, None]
    traj = Trajectory(states, np.zeros((4, 1, T, 18)))
    np.testing.assert_allclose(disagreement(traj), [10 / 6])


# --- direct model ---------------------------------------------------------


def test_direct_model_fits_a_simple_function():
    rng = np.random.default_rng(0)
    g = rng.random((2000, 36))
    desc = np.stack([g[:, 0], 0.5 * g[:, 1] + 0.2 * g[:, 2]], 1)
    fit = np.sin(3 * g[:, 3]) - g[:, 4]
    model = DirectModel(2, DirectConfig(patience=5, max_steps=3000), seed=0)
    info = model.fit(g, desc, fit, np.random.default_rng(1))
    assert info["holdout_loss"] < 0.05
    gt = rng.random((200, 36))
    d, f = model.predict(gt)
    assert d.shape == (200, 2) and f.shape == (200,)
    assert np.abs(d[:, 0] - gt[:, 0]).mean() < 0.05
    assert np.corrcoef(f, np.sin(3 * gt[:, 3]) - gt[:, 4])[0, 1] > 0.95


# --- surrogates -----------------------------------------------------------


def test_rng_state_round_trip():
    rng = np.random.default_rng(42)
    rng.random(3)
    rng.integers(10, size=1, dtype=np.int32)  # leaves a buffered uint32
    again = rng_from_state(rng_state(rng))
    assert np.array_equal(again.integers(1 << 40, size=10), rng.integers(1 << 40, size=10))


def _weights(sur):
    return sur.model_state()["weights"]


def _assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_same(a[k], b[k])
    else:
        np.testing.assert_array_equal(a, b)


def test_dynamics_surrogate_resume_is_exact():
    rng = np.random.default_rng(0)
    batches = [fake_episodes(rng, 3) for _ in range(3)]
    cfg = TrainingConfig(batch_size=64, max_steps=30, train_every_evals=4)

    def make():
        return DynamicsSurrogate("omni", START, SMALL, cfg, seed=1)

    def feed(sur, batch, iteration):
        params, traj = batch
        sur.observe(params, traj, None, None)
        return sur.maybe_train(iteration, None)

    straight = make()
    for i, b in enumerate(batches):
        feed(straight, b, 40 * i)

    first = make()
    info = feed(first, batches[0], 0)
    assert info["n_transitions"] == 900 and info["steps"] <= 30
    saved = first.state()
    feed(first, batches[1], 40)  # the original goes on: the saved state must not move
    resumed = make()
    resumed.load_state(copy.deepcopy(saved))
    for i, b in enumerate(batches[1:], start=1):
        feed(resumed, b, 40 * i)
    _assert_same(_weights(resumed), _weights(straight))
    _assert_same(resumed.state(), straight.state())
    params = np.random.default_rng(5).random((4, 36))
    for x, y in zip(resumed.predict(params), straight.predict(params)):
        np.testing.assert_array_equal(x, y)
    summary = straight.summary()
    assert summary["transitions_seen"] == 2700 and summary["trainings"] == 3
    assert len(summary["holdout_history"]) == sum(summary["epochs_per_training"])


def test_training_schedule():
    rng = np.random.default_rng(0)
    sur = DynamicsSurrogate("omni", START, SMALL, TrainingConfig(batch_size=32, max_steps=2, train_every_evals=5), seed=0)
    assert sur.maybe_train(0, None) is None  # nothing observed yet
    params, traj = fake_episodes(rng, 3)
    sur.observe(params, traj, None, None)
    assert sur.maybe_train(0, None) is not None  # iteration % 40 == 0
    sur.observe(params, traj, None, None)
    assert sur.maybe_train(1, None) is None  # 3 evals since: not > 5
    sur.observe(params, traj, None, None)
    assert sur.maybe_train(2, None) is not None  # 6 > 5


def test_direct_surrogate_resume_is_exact():
    rng = np.random.default_rng(0)
    g = rng.random((300, 36))
    archive = SimpleNamespace(genotypes=g, descriptors=g[:, :2], fitness=g[:, 2] - g[:, 3])
    cfg = DirectConfig(max_steps=40)

    def run(sur, iterations):
        for it in iterations:
            sur.observe(g[:10], None, None, None)
            sur.maybe_train(it, archive)

    straight = DirectSurrogate("omni", cfg, seed=2)
    run(straight, [0, 40, 80])
    first = DirectSurrogate("omni", cfg, seed=2)
    run(first, [0])
    saved = copy.deepcopy(first.state())
    resumed = DirectSurrogate("omni", cfg, seed=2)
    resumed.load_state(saved)
    run(resumed, [40, 80])
    _assert_same(resumed.state(), straight.state())
    d, f, dis = resumed.predict(g[:5])
    assert d.shape == (5, 2) and f.shape == (5,) and (dis == 0).all()
    assert straight.summary()["trainings"] == 3


def test_early_stopping_counts_epochs_below_the_relative_gain():
    from daqd.models.training import EarlyStopping

    stop = EarlyStopping(patience=2, min_improvement=0.01)
    for loss in (10.0, 5.0, 4.99):
        stop.update(loss)
    assert not stop.stop and stop.best == 5.0  # 4.99 gains 0.2 %, < 1 % of 5
    stop.update(4.0)  # a real gain resets the count
    assert stop.stale == 0 and stop.best == 4.0
    stop.update(3.99)
    stop.update(3.98)
    assert stop.stop and stop.history == [10.0, 5.0, 4.99, 4.0, 3.99, 3.98]
    negative = EarlyStopping(patience=1, min_improvement=0.01)
    negative.update(-50.0)
    negative.update(-50.6)  # NLL losses are negative: the gain is relative to |best|
    assert negative.stale == 0
    negative.update(-50.7)
    assert negative.stop
