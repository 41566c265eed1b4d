"""Selection and Iso+LineDD variation (Vassiliades & Mouret 2018), pure functions.

Every function takes an explicit ``numpy.random.Generator``, so a run is a
function of its seed (no global RNG, as in QDax's key threading).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daqd.config import require


@dataclass(frozen=True)
class VariationConfig:
    """``iso_sigma``: isotropic Gaussian noise (sigma_1); ``line_sigma``: noise
    along the line between the parents (sigma_2). The paper's 0.01 and 0.2."""

    iso_sigma: float = 0.01
    line_sigma: float = 0.2

    def __post_init__(self):
        require(self.iso_sigma >= 0, f"variation.iso_sigma must be >= 0, got {self.iso_sigma}")
        require(self.line_sigma >= 0, f"variation.line_sigma must be >= 0, got {self.line_sigma}")


def iso_line(parents_x, parents_y, rng: np.random.Generator, iso_sigma: float = 0.01,
             line_sigma: float = 0.2, low: float = 0.0, high: float = 1.0) -> np.ndarray:
    """Offspring ``z = x + iso_sigma*N(0, I) + line_sigma*N(0, 1)*(y - x)``,
    clipped to ``[low, high]``, with one line-noise scalar per offspring.

    The authors write the line term with ``(x - y)``; N(0, 1) is symmetric, so
    the distribution is the same. Draw order (iso noise, then line noise) is
    part of the seeded behaviour.
    """
    x = np.asarray(parents_x, dtype=float)
    y = np.asarray(parents_y, dtype=float)
    if x.shape != y.shape or x.ndim != 2:
        raise ValueError(f"parents must both have shape (B, G), got {x.shape} and {y.shape}")
    iso = rng.standard_normal(x.shape)
    line = rng.standard_normal((x.shape[0], 1))
    return np.clip(x + iso_sigma * iso + line_sigma * line * (y - x), low, high)


def select_uniform(n_archive: int, batch_size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Two parent index arrays drawn uniformly with replacement."""
    if n_archive < 1:
        raise ValueError("cannot select parents from an empty archive")
    return rng.integers(n_archive, size=batch_size), rng.integers(n_archive, size=batch_size)


def emit(genotypes, batch_size: int, rng: np.random.Generator, **sigmas) -> np.ndarray:
    """``batch_size`` offspring of uniformly selected parents; ``sigmas`` are
    :func:`iso_line`'s keyword arguments (e.g. ``**asdict(VariationConfig())``)."""
    genotypes = np.asarray(genotypes, dtype=float)
    idx_x, idx_y = select_uniform(len(genotypes), batch_size, rng)
    return iso_line(genotypes[idx_x], genotypes[idx_y], rng, **sigmas)


def random_genotypes(n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform in [0, 1]^dim, the random-initialisation phase."""
    return rng.random((n, dim))
