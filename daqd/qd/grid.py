"""MAP-Elites' grid archive (Mouret & Clune 2015): one elite per cell of a
regular grid over the task's descriptor bounds.

A candidate goes to the cell holding its descriptor (descriptors outside the
bounds go to the nearest edge cell, as QDax's grids do); it fills an empty cell
(status 1) or replaces the cell's elite if its fitness is strictly higher
(status 2), else it is rejected (status 0). A batch is processed in order, one
candidate at a time, so later candidates compete with earlier ones.

Rows follow the unstructured archive's contract (``daqd.qd.archive``): a new
elite is appended, a replacing one takes its cell's row, and ``state()`` holds
the same arrays, so run files, metrics and resume treat both archives alike.
The cell of a row is recomputed from its descriptor when a state is restored.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from daqd.config import check_bounds, param
from daqd.qd.archive import ADDED, REJECTED, REPLACED, UnstructuredArchive


@dataclass(frozen=True)
class GridConfig:
    """MAP-Elites grid: ``cells`` per descriptor dimension over the task's bounds."""

    cells: int | None = param(
        None, ge=1,
        doc="cells per descriptor dimension; null = ceil(range / the task's archive l), cells as wide as the "
            "unstructured archive's novelty distance (omni 67 x 67, forward 5^6)",
    )

    def __post_init__(self):
        check_bounds(self, "grid")

    def for_task(self, task) -> "GridConfig":
        """This config with ``cells`` filled in from the task when it is null."""
        return self if self.cells is not None else dataclasses.replace(self, cells=default_cells(task))


def default_cells(task) -> int:
    return math.ceil((task.descriptor_high - task.descriptor_low) / task.archive_l - 1e-9)


class GridArchive:
    """Grid archive with the archive contract: ``add``, ``genotypes``/``descriptors``/
    ``fitness``/``extra``, ``len``, ``copy``, ``state``/``restore``."""

    def __init__(self, low: float, high: float, cells: int, descriptor_dim: int, genotype_dim: int,
                 extra: Mapping[str, int] | None = None):
        if not high > low:
            raise ValueError(f"grid bounds must satisfy low < high, got [{low}, {high}]")
        if cells < 1:
            raise ValueError(f"grid cells per dimension must be >= 1, got {cells}")
        self.low, self.high, self.cells = float(low), float(high), int(cells)
        self.descriptor_dim, self.genotype_dim = int(descriptor_dim), int(genotype_dim)
        # the rows, stored like the unstructured archive's (one growable buffer each)
        self._rows = UnstructuredArchive(1.0, 0.0, 1, descriptor_dim, genotype_dim, extra)
        self._cell_row: dict[int, int] = {}

    @classmethod
    def for_task(cls, task, config: GridConfig, genotype_dim: int, extra=None) -> "GridArchive":
        cells = config.cells if config.cells is not None else default_cells(task)
        return cls(task.descriptor_low, task.descriptor_high, cells, task.descriptor_dim, genotype_dim, extra)

    def cell_of(self, descriptors: np.ndarray) -> np.ndarray:
        """Flat cell indices (B,) of descriptors (B, D), edge cells for those outside."""
        unit = (np.asarray(descriptors, float) - self.low) / (self.high - self.low)
        idx = np.clip(np.floor(unit * self.cells), 0, self.cells - 1).astype(np.int64)
        return np.ravel_multi_index(idx.T, (self.cells,) * self.descriptor_dim) if len(idx) else np.empty(0, np.int64)

    # -- the contract -------------------------------------------------------------

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def genotypes(self) -> np.ndarray:
        return self._rows.genotypes

    @property
    def descriptors(self) -> np.ndarray:
        return self._rows.descriptors

    @property
    def fitness(self) -> np.ndarray:
        return self._rows.fitness

    @property
    def extra(self) -> dict[str, np.ndarray]:
        return self._rows.extra

    @property
    def extra_widths(self) -> dict[str, int]:
        return self._rows.extra_widths

    def add(self, genotypes, descriptors, fitness, extra: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        g, d, f, cols = self._rows._check_batch(genotypes, descriptors, fitness, extra)
        statuses = np.zeros(len(f), np.int8)
        valid = np.isfinite(f) & np.isfinite(d).all(axis=1)
        cells = self.cell_of(np.where(valid[:, None], d, self.low))
        # the row each candidate would be written to; -1 when rejected
        slots = np.full(len(f), -1, np.int64)
        n = len(self)
        best = {}  # cell -> fitness of its elite after the candidates so far
        for i in np.flatnonzero(valid):
            c = int(cells[i])
            if c in best or c in self._cell_row:
                current = best[c] if c in best else self._rows.fitness[self._cell_row[c]]
                if not f[i] > current:
                    continue
                statuses[i] = REPLACED
            else:
                statuses[i] = ADDED
                self._cell_row[c] = n
                n += 1
            best[c] = f[i]
            slots[i] = self._cell_row[c]
        self._write(slots, g, d, f, cols, n)
        return statuses

    def _write(self, slots, g, d, f, cols, n):
        rows = self._rows
        rows._reserve(n)
        # the last candidate written to a row is the one that stays there
        written = np.flatnonzero(slots >= 0)[::-1]
        _, first = np.unique(slots[written], return_index=True)
        winners = written[first]
        r = slots[winners]
        rows._genotypes[r], rows._descriptors[r], rows._fitness[r] = g[winners], d[winners], f[winners]
        for name, col in cols.items():
            rows._extra[name][r] = col[winners]
        rows._size = n

    def copy(self) -> "GridArchive":
        new = copy.copy(self)
        new._rows = self._rows.copy()
        new._cell_row = dict(self._cell_row)
        return new

    def state(self) -> dict[str, np.ndarray]:
        return self._rows.state()

    def restore(self, state: Mapping[str, np.ndarray]) -> "GridArchive":
        """A new grid with this one's settings holding ``state``'s entries."""
        return GridArchive.from_state(state, self.low, self.high, self.cells)

    @classmethod
    def from_state(cls, state: Mapping[str, np.ndarray], low: float, high: float, cells: int) -> "GridArchive":
        """Rebuild a grid from :meth:`state` (row order kept)."""
        rows = UnstructuredArchive.from_state(state, 1.0, 0.0, 1)
        new = cls(low, high, cells, rows.descriptor_dim, rows.genotype_dim, rows.extra_widths)
        new._rows = rows
        cells = new.cell_of(rows.descriptors)
        if len(np.unique(cells)) != len(cells):
            raise ValueError("grid archive state holds two elites in one cell")
        new._cell_row = {int(c): i for i, c in enumerate(cells)}
        return new


__all__ = ["GridArchive", "GridConfig", "REJECTED", "ADDED", "REPLACED", "default_cells"]
