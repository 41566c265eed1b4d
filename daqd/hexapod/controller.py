"""The 36-parameter open-loop controller of the authors (a port of resibots'
``hexapod_controller_simple``), vectorised over batches of parameter vectors.

Leg ``l`` uses ``p[6l:6l+6]``: (amplitude, phase, duty) of the coxa, then
(amplitude, phase, duty) shared by femur and tibia. The gait period is 1 s,
sampled at 100 Hz.
"""

from __future__ import annotations

import math

import numpy as np

from daqd.trajectory import ACTION_DIM, T

N_PARAMS = 36
SAMPLES = 100  # per 1 s period
KERNEL_HALF = 10  # 21 taps
# sigma = 10/3 as in the Python controller the paper ran (the C++ original used
# integer division, sigma = 3); docs/decisions.md §5.1 keeps the paper's behaviour.
SIGMA = KERNEL_HALF / 3
COXA_RANGE = np.pi / 8
LEG_RANGE = np.pi / 4


def _kernel() -> np.ndarray:
    # math.exp (the C library's), not np.exp: on a CPU with AVX-512 numpy takes its own exp,
    # which differs in the last bit of two of these taps, and the simulator turns that bit into
    # other walks. The C library's values are what numpy gives everywhere else, so every
    # machine runs the same controller (docs/decisions.md §2.7).
    k = np.array([math.exp(-(d * d) / (2 * SIGMA**2)) for d in range(-KERNEL_HALF, KERNEL_HALF + 1)])
    return k / k.sum()


KERNEL = _kernel()


def _circulant() -> np.ndarray:
    # command[i] = sum_d square[(i+d) mod 100] * k[10+d]  ->  command = square @ C
    c = np.zeros((SAMPLES, SAMPLES))
    for offset, weight in zip(range(-KERNEL_HALF, KERNEL_HALF + 1), KERNEL):
        i = np.arange(SAMPLES)
        c[(i + offset) % SAMPLES, i] += weight
    return c


_SMOOTH = _circulant()


def signals(amplitude, phase, duty) -> np.ndarray:
    """Vectorised :func:`signal`: broadcastable inputs -> ``(..., 100)``."""
    amplitude, phase, duty = np.broadcast_arrays(
        np.asarray(amplitude, float), np.asarray(phase, float), np.asarray(duty, float)
    )
    i = np.arange(SAMPLES)
    high = i < np.floor(SAMPLES * duty)[..., None]
    square = np.where(high, amplitude[..., None], -amplitude[..., None])
    smooth = square @ _SMOOTH
    start = np.floor(SAMPLES * phase).astype(int)[..., None]
    return np.take_along_axis(smooth, (i + start) % SAMPLES, axis=-1)


def signal(amplitude: float, phase: float, duty: float) -> np.ndarray:
    """One joint's periodic command, 100 samples over one 1 s period.

    Square wave of +amplitude for the first floor(100*duty) samples and
    -amplitude after, smoothed by a normalised 21-tap circular Gaussian, then
    shifted left by floor(100*phase) samples.
    """
    return signals(amplitude, phase, duty)


def validate_params(params, *, batch: bool = True) -> np.ndarray:
    """Return ``params`` as float64 ``(B, 36)`` or raise ValueError naming the problem."""
    p = np.asarray(params, dtype=float)
    if not batch:
        if p.shape != (N_PARAMS,):
            raise ValueError(f"controller parameters must have shape ({N_PARAMS},), got {p.shape}")
        p = p[None]
    if p.ndim != 2 or p.shape[1] != N_PARAMS:
        raise ValueError(f"controller parameters must have shape (B, {N_PARAMS}), got {p.shape}")
    if np.isnan(p).any():
        rows = np.unique(np.nonzero(np.isnan(p))[0])
        raise ValueError(f"controller parameters contain NaN (rows {rows[:5].tolist()})")
    if (p < 0).any() or (p > 1).any():
        bad = np.argwhere((p < 0) | (p > 1))[0]
        raise ValueError(
            f"controller parameters must lie in [0, 1]; row {bad[0]} column {bad[1]} is {float(p[tuple(bad)])!r}"
        )
    return p


def targets_batch(params) -> np.ndarray:
    """Joint targets ``(B, 300, 18)`` at the start of control steps k = 0..299."""
    p = validate_params(params).reshape(-1, 6, 2, 3)  # (B, leg, {coxa, femur+tibia}, (A, phi, d))
    s = signals(p[..., 0], p[..., 1], p[..., 2])  # (B, 6, 2, 100)
    k = np.arange(T) % SAMPLES
    coxa = -COXA_RANGE * s[:, :, 0, k]  # (B, 6, T)
    leg = LEG_RANGE * s[:, :, 1, k]
    # Femur and tibia receive the same target; the tibia joint's reversed axis
    # (0, -1, 0) makes the two bend in opposition, as in the authors' URDF.
    out = np.stack([coxa, leg, leg], axis=-1)  # (B, 6, T, 3)
    return out.transpose(0, 2, 1, 3).reshape(-1, T, ACTION_DIM)


def targets(params) -> np.ndarray:
    """Joint targets ``(300, 18)`` for one 36-parameter vector."""
    return targets_batch(validate_params(params, batch=False))[0]
