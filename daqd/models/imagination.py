"""Imagined episodes: the controller's open-loop actions rolled out through every member.

Each member propagates its own mean prediction for the whole episode (TS∞ with
deterministic means, as the authors), so an imagined batch is a Trajectory with
leading dims (E, B) that the tasks score exactly like a real one.

Speed: for the rollout the input standardisation is folded into the first layer
(W' = W / σ_in, b' = b − (μ_in / σ_in) W) and the de-standardisation of Δs into
the output layer, which is also cut to its 48 mean columns (log-std is unused in
rollouts). The loop then is three in-place ``baddbmm`` into preallocated buffers
per step. Folding changes float32 rounding, so rollouts agree with
``ProbabilisticEnsemble.step`` to float tolerance, not bit for bit.

A model on a coarser time step (``EnsembleConfig.step`` = k) rolls out T / k predictions,
each from the window of k actions, and its states are laid back on the control grid by
linear interpolation (:func:`refine`; the heading model's features and unwrapped pose, so
that every state in between is an orientation): exact at every k-th step and at the end
(which is all the omni task reads; the forward descriptor reads every 5th state, exact for
k dividing 5), so the tasks score an imagined episode as they score a real one.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import torch

from daqd.hexapod.controller import targets_batch
from daqd.models.ensemble import ProbabilisticEnsemble
from daqd.models.frames import action_windows
from daqd.trajectory import POS, STATE_DIM, T, Trajectory


def folded_layers(model: ProbabilisticEnsemble) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(W, b) per layer mapping physical inputs to the physical mean targets (Δs)."""
    layers = [(w.detach(), b.detach()) for w, b in model.layers()]
    w0, b0 = layers[0]
    inv = 1.0 / model.input_std
    w0f = w0 * inv[:, None]
    b0f = b0 - torch.matmul(model.input_mean * inv, w0).unsqueeze(1)
    layers[0] = (w0f, b0f)
    wl, bl = layers[-1]
    scale, out = model.target_std, model.out_dim
    layers[-1] = (wl[..., :out] * scale, bl[..., :out] * scale + model.target_mean)
    return [(w.contiguous(), b.contiguous()) for w, b in layers]


def _mlp(layers, x, hidden, out) -> None:
    """One forward pass of every member into preallocated buffers: ``baddbmm`` per layer."""
    h = x
    for (w, bias), buf in zip(layers[:-1], hidden):
        torch.baddbmm(bias, h, w, out=buf)
        buf.relu_()
        h = buf
    w_out, b_out = layers[-1]
    torch.baddbmm(b_out, h, w_out, out=out)


def _rollout(layers, start: torch.Tensor, actions: torch.Tensor, states: torch.Tensor) -> None:
    """Fill states (E, b, n+1, 48) from start (48,) under actions (b, n, 18 k): n predictions
    of k control steps each."""
    E, b = states.shape[:2]
    x = torch.empty(E, b, layers[0][0].shape[1])  # [s, a] of the current step
    hidden = [torch.empty(E, b, w.shape[2]) for w, _ in layers[:-1]]
    delta = torch.empty(E, b, STATE_DIM)
    s = x[..., :STATE_DIM]
    a = x[..., STATE_DIM:]
    s.copy_(start)
    states[:, :, 0] = start
    for t in range(actions.shape[1]):
        a.copy_(actions[:, t])  # the same open-loop action for every member
        _mlp(layers, x, hidden, delta)
        s.add_(delta)
        states[:, :, t + 1] = s


def _rollout_heading(layers, start: np.ndarray, actions: torch.Tensor, states: torch.Tensor, step: int = 1) -> None:
    """As :func:`_rollout` for a heading-frame model: the features step by their
    predicted change, the world pose by the heading-frame displacement turned by the
    current (unwrapped) yaw; then the 48-D states are rebuilt from both, on the control
    grid of ``states`` (E, b, n step + 1, 48): features and pose interpolated between the
    ``step``-apart predictions, so that an orientation in between is one (a rotation
    vector interpolated across its wrap at pi would not be)."""
    from daqd.models.frames import FEATURES, heading_features, heading_states

    E, b = states.shape[:2]
    steps = actions.shape[1]
    feats0, yaw0 = heading_features(start[None])
    x = torch.empty(E, b, layers[0][0].shape[1])
    hidden = [torch.empty(E, b, w.shape[2]) for w, _ in layers[:-1]]
    delta = torch.empty(E, b, layers[-1][0].shape[2])
    u, a = x[..., :FEATURES], x[..., FEATURES:]
    u.copy_(torch.from_numpy(feats0[0].astype(np.float32)))
    feats = torch.empty(E, b, steps + 1, FEATURES)
    # the pose in float64: 300 small steps, summed
    pose = np.empty((E, b, steps + 1, 3))
    pose[:, :, 0] = [float(start[3]), float(start[4]), float(yaw0[0])]
    feats[:, :, 0] = u
    for t in range(steps):
        a.copy_(actions[:, t])
        _mlp(layers, x, hidden, delta)
        u.add_(delta[..., :FEATURES])
        feats[:, :, t + 1] = u
        d = delta[..., FEATURES:].numpy().astype(np.float64)
        yaw = pose[:, :, t, 2]
        c, sn = np.cos(yaw), np.sin(yaw)
        pose[:, :, t + 1, 0] = pose[:, :, t, 0] + c * d[..., 0] - sn * d[..., 1]
        pose[:, :, t + 1, 1] = pose[:, :, t, 1] + sn * d[..., 0] + c * d[..., 1]
        pose[:, :, t + 1, 2] = yaw + d[..., 2]
    states.copy_(torch.from_numpy(heading_states(refine(feats.numpy(), step), refine(pose, step)).astype(np.float32)))


def refine(coarse: np.ndarray, step: int) -> np.ndarray:
    """Values every ``step`` control steps (..., n + 1, S) -> on the control grid
    (..., n step + 1, S), linearly in between (exact at every ``step``-th)."""
    if step == 1:
        return coarse
    lead, n = coarse.shape[:-2], coarse.shape[-2] - 1
    frac = (np.arange(step, dtype=coarse.dtype) / step)[:, None]
    a, b = coarse[..., :-1, None, :], coarse[..., 1:, None, :]
    inner = (a + (b - a) * frac).reshape(*lead, n * step, coarse.shape[-1])
    return np.concatenate([inner, coarse[..., -1:, :]], axis=-2)


def imagine(model: ProbabilisticEnsemble, params, start_state, chunk: int | None = None) -> Trajectory:
    """Imagined episodes of ``params`` (B, 36) from ``start_state`` (48,).

    Returns states (E, B, T+1, 48) float32 and the shared actions as a read-only
    broadcast view (E, B, T, 18). ``chunk`` bounds how many candidates are rolled
    out together (memory); None rolls out all B at once.
    """
    actions = targets_batch(params).astype(np.float32)
    B = len(actions)
    E = model.members
    chunk = B if chunk is None else int(chunk)
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    with torch.inference_mode():
        states = torch.empty(E, B, T + 1, STATE_DIM)
        layers = folded_layers(model)
        start = torch.as_tensor(np.asarray(start_state, np.float32))
        if start.shape != (STATE_DIM,):
            raise ValueError(f"start_state must have shape ({STATE_DIM},), got {tuple(start.shape)}")
        k = model.config.step
        acts = torch.from_numpy(action_windows(actions, k))  # (B, T/k, 18 k)
        for lo in range(0, B, chunk):
            part, out = acts[lo : lo + chunk], states[:, lo : lo + chunk]
            if model.config.state == "heading":
                _rollout_heading(layers, np.asarray(start_state, np.float64), part, out, k)
            elif k == 1:
                _rollout(layers, start, part, out)
            else:  # the rotation vector interpolated as it is (across a wrap, no orientation)
                coarse = torch.empty(E, len(part), T // k + 1, STATE_DIM)
                _rollout(layers, start, part, coarse)
                out.copy_(torch.from_numpy(refine(coarse.numpy(), k)))
    return Trajectory(states.numpy(), np.broadcast_to(actions, (E, *actions.shape)))


def aggregate_states(trajectory: Trajectory, mode: str = "member0") -> np.ndarray:
    """The states (B, T+1, 48) an imagined batch is scored on: member 0's
    trajectory (what the authors ran) or the members' mean trajectory."""
    if mode == "member0":
        return trajectory.states[0]
    if mode == "mean":
        return trajectory.states.mean(axis=0)
    raise ValueError(f"aggregate mode must be 'member0' or 'mean', got {mode!r}")


def aggregate(trajectory: Trajectory, task, mode: str = "member0") -> tuple[np.ndarray, np.ndarray]:
    """Descriptors (B, D) and fitness (B,) of an imagined batch (see :func:`aggregate_states`)."""
    states = aggregate_states(trajectory, mode)
    return task.descriptor(states), task.fitness(states)


def disagreement(trajectory: Trajectory, kind: str = "state") -> np.ndarray:
    """(B,) uncertainty of each imagined skill: ``state``, the mean over state dims of the
    mean |s_a − s_b| over member pairs at the final step (the authors'); ``position``, the
    mean distance (m) of the members' final (x, y) from their mean."""
    if kind == "position":
        xy = trajectory.final[..., POS][..., :2]  # (E, B, 2)
        return np.linalg.norm(xy - xy.mean(axis=0), axis=-1).mean(axis=0)
    if kind != "state":
        raise ValueError(f"disagreement kind must be 'state' or 'position', got {kind!r}")
    final = trajectory.final  # (E, B, 48)
    pairs = list(combinations(range(final.shape[0]), 2))
    if not pairs:
        return np.zeros(final.shape[1], final.dtype)
    gaps = [np.abs(final[i] - final[j]) for i, j in pairs]
    return np.mean(gaps, axis=0).mean(axis=-1)
