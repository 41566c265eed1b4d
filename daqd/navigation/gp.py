"""RTE's Gaussian process over the repertoire (docs/rte.md §1.4, §7).

Inputs are skill descriptors, outputs the 4-vector (dx, dy, cos dθ, sin dθ) of
the skill's outcome in the robot's frame at the start of the skill. The prior
mean of skill i is its repertoire outcome, so the GP regresses the residual
(observed − repertoire) with a zero-mean squared-exponential kernel
σ_f² exp(−‖d − d'‖² / 2l²), one shared kernel and Cholesky factor for the four
outputs, fixed hyperparameters, per-observation noise σ_n² on the diagonal,
and the noise-free ("latent") predictive variance, as RTE's limbo fork.

Only repertoire skills are ever queried, so the posterior mean (M, 4) and
variance (M,) are tabulated after every observation; the planner reads them in
O(1). Each observation extends the Cholesky factor by one row and adds one
rank-one term to the tables: O(n² + nM), no refit.

Length-scale units: RTE's descriptor is a 60×60 grid index / 60 over a 4 m
range, and its l = 0.03 is 0.12 m of outcome space (docs/rte.md §6.2 item 5). Our
omni descriptor maps a 3 m range ([-1.5, 1.5] m) to [0, 1], so the same
0.12 m is l = 0.12 / 3 = 0.04. σ_f² and σ_n² are in the output's units
(metres and cos/sin), which do not change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from daqd.config import check_bounds, param

#: 0.12 m of outcome space (RTE's 0.03 × 4 m) in omni descriptor units (3 m range)
DEFAULT_LENGTH_SCALE = 0.12 / 3.0


@dataclass(frozen=True)
class GPConfig:
    """The GP's fixed hyperparameters (squared-exponential kernel, observation noise)."""

    signal_var: float = param(0.5, gt=0, doc="kernel signal variance sigma_f^2 (output units)")
    length_scale: float = param(DEFAULT_LENGTH_SCALE, gt=0,
                                doc="kernel length scale l in omni descriptor units (0.04 = RTE's 0.12 m)")
    noise_var: float = param(0.01, gt=0, doc="observation noise variance sigma_n^2 (output units)")

    def __post_init__(self):
        check_bounds(self, "gp")


def outcome_to_prior(outcome) -> np.ndarray:
    """(M, 3) repertoire outcomes (dx, dy, dyaw) -> (M, 4) GP targets (dx, dy, cos, sin).
    Departure from RTE's hexapod code: it used the descriptor cell's corner as
    (dx, dy) (up to 0.067 m off); we use the exact achieved displacement, as
    RTE's mobile-robot code does."""
    o = np.asarray(outcome, dtype=np.float64)
    return np.stack([o[:, 0], o[:, 1], np.cos(o[:, 2]), np.sin(o[:, 2])], axis=1)


def relative_outcome(before, after) -> np.ndarray:
    """GP target (dx, dy, cos dθ, sin dθ) of world pose ``after`` in the robot
    frame of world pose ``before`` (each (x, y, yaw))."""
    x0, y0, th0 = before
    x1, y1, th1 = after
    c, s = np.cos(th0), np.sin(th0)
    dx, dy, dth = x1 - x0, y1 - y0, th1 - th0
    return np.array([c * dx + s * dy, -s * dx + c * dy, np.cos(dth), np.sin(dth)])


class RepertoireGP:
    """Exact GP over a fixed set of M repertoire descriptors.

    ``mean`` (M, 4) and ``var`` (M,) are the posterior at every skill;
    ``std`` = sqrt(var) is what the planner samples with.
    """

    def __init__(self, descriptors, prior, signal_var: float = 0.5, length_scale: float = DEFAULT_LENGTH_SCALE, noise_var: float = 0.01):
        d = np.ascontiguousarray(descriptors, dtype=np.float64)
        p = np.ascontiguousarray(prior, dtype=np.float64)
        if d.ndim != 2 or p.shape != (d.shape[0], 4):
            raise ValueError(f"descriptors must be (M, d) and prior (M, 4); got {d.shape} and {p.shape}")
        GPConfig(signal_var, length_scale, noise_var)  # range checks
        self.descriptors, self.prior = d, p
        self.signal_var, self.length_scale, self.noise_var = float(signal_var), float(length_scale), float(noise_var)
        m = d.shape[0]
        self.indices: list[int] = []
        self._y = np.zeros((0, 4))  # observed outcomes
        self._chol = np.zeros((0, 0))  # lower Cholesky factor of K + σ_n² I
        # V = L⁻¹ K(X, D) (n, M) and W = L⁻¹ (Y − P[X]) (n, 4): appending an
        # observation appends one row to each, and mean = P + Vᵀ W, var = σ_f² − colsum(V²)
        self._v = np.zeros((0, m))
        self._w = np.zeros((0, 4))
        self._mean = p.copy()
        self._var = np.full(m, self.signal_var)

    @classmethod
    def from_config(cls, descriptors, prior, config: GPConfig) -> RepertoireGP:
        return cls(descriptors, prior, config.signal_var, config.length_scale, config.noise_var)

    def kernel(self, a, b) -> np.ndarray:
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        sq = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
        return self.signal_var * np.exp(-sq / (2.0 * self.length_scale**2))

    def observe(self, index: int, outcome) -> None:
        """Add the observed outcome (dx, dy, cos dθ, sin dθ) of skill ``index``."""
        index = int(index)
        if not 0 <= index < len(self.prior):
            raise IndexError(f"skill index {index} outside the repertoire of {len(self.prior)}")
        y = np.asarray(outcome, dtype=np.float64).reshape(4)
        k_row = self.kernel(self.descriptors[index], self.descriptors)[0]  # k(x_new, D), (M,)
        n = len(self.indices)
        k_old = k_row[self.indices] if n else np.zeros(0)
        # new Cholesky row [lᵀ, l_nn]: L l = k(X, x_new), l_nn² = k(x,x) + σ_n² − lᵀl
        l = solve_triangular(self._chol, k_old, lower=True) if n else np.zeros(0)
        l_nn = np.sqrt(max(self.signal_var + self.noise_var - l @ l, 1e-12))
        chol = np.zeros((n + 1, n + 1))
        chol[:n, :n] = self._chol
        chol[n, :n], chol[n, n] = l, l_nn
        # forward substitution appends one row to V and W
        v_new = (k_row - l @ self._v) / l_nn
        w_new = (y - self.prior[index] - l @ self._w) / l_nn
        self._chol = chol
        self._v = np.vstack([self._v, v_new])
        self._w = np.vstack([self._w, w_new])
        self._y = np.vstack([self._y, y])
        self.indices.append(index)
        self._mean += np.outer(v_new, w_new)
        self._var = np.maximum(self._var - v_new**2, 0.0)

    @property
    def mean(self) -> np.ndarray:
        return self._mean

    @property
    def var(self) -> np.ndarray:
        return self._var

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self._var)

    @property
    def n_observations(self) -> int:
        return len(self.indices)

    @property
    def observations(self) -> tuple[np.ndarray, np.ndarray]:
        """(indices (n,), outcomes (n, 4)) observed so far."""
        return np.array(self.indices, dtype=np.int64), self._y.copy()
