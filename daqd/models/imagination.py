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
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import torch

from daqd.hexapod.controller import targets_batch
from daqd.models.ensemble import ProbabilisticEnsemble
from daqd.trajectory import STATE_DIM, T, Trajectory


def folded_layers(model: ProbabilisticEnsemble) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(W, b) per layer mapping physical (s, a) to the physical mean Δs."""
    layers = [(w.detach(), b.detach()) for w, b in model.layers()]
    w0, b0 = layers[0]
    inv = 1.0 / model.input_std
    w0f = w0 * inv[:, None]
    b0f = b0 - torch.matmul(model.input_mean * inv, w0).unsqueeze(1)
    layers[0] = (w0f, b0f)
    wl, bl = layers[-1]
    scale = model.target_std
    layers[-1] = (wl[..., :STATE_DIM] * scale, bl[..., :STATE_DIM] * scale + model.target_mean)
    return [(w.contiguous(), b.contiguous()) for w, b in layers]


def _rollout(layers, start: torch.Tensor, actions: torch.Tensor, states: torch.Tensor) -> None:
    """Fill states (E, b, T+1, 48) from start (48,) under actions (b, T, 18)."""
    E, b = states.shape[:2]
    x = torch.empty(E, b, layers[0][0].shape[1])  # [s, a] of the current step
    hidden = [torch.empty(E, b, w.shape[2]) for w, _ in layers[:-1]]
    delta = torch.empty(E, b, STATE_DIM)
    s = x[..., :STATE_DIM]
    a = x[..., STATE_DIM:]
    s.copy_(start)
    states[:, :, 0] = start
    (w_out, b_out) = layers[-1]
    for t in range(actions.shape[1]):
        a.copy_(actions[:, t])  # the same open-loop action for every member
        h = x
        for (w, bias), buf in zip(layers[:-1], hidden):
            torch.baddbmm(bias, h, w, out=buf)
            buf.relu_()
            h = buf
        torch.baddbmm(b_out, h, w_out, out=delta)
        s.add_(delta)
        states[:, :, t + 1] = s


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
        acts = torch.from_numpy(actions)
        for lo in range(0, B, chunk):
            _rollout(layers, start, acts[lo : lo + chunk], states[:, lo : lo + chunk])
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


def disagreement(trajectory: Trajectory) -> np.ndarray:
    """(B,) mean over state dims of the mean |s_a − s_b| over member pairs at the final step."""
    final = trajectory.final  # (E, B, 48)
    pairs = list(combinations(range(final.shape[0]), 2))
    if not pairs:
        return np.zeros(final.shape[1], final.dtype)
    gaps = [np.abs(final[i] - final[j]) for i, j in pairs]
    return np.mean(gaps, axis=0).mean(axis=-1)
