"""The unstructured archive of Cully & Demiris (sferes2), as used by DA-QD.

Insertion rule, for a candidate ``c`` with descriptor ``b`` and fitness ``f_c``
(``d1``, ``d2``: distances from ``b`` to the nearest and second-nearest member;
``n``: the nearest member):

1. a candidate with a non-finite descriptor or fitness is rejected (the
   authors reject "dead" solutions);
2. empty archive: add (status 1);
3. ``d1 > l`` (strict): add as novel (status 1);
4. archive of one member: reject (c is not novel);
5. ``d2 < (1 - eps) * l`` (strict): reject, the neighbourhood is crowded;
6. otherwise ``c`` replaces ``n`` (status 2) iff, with ``sgn(0) = +1``,

       f_c   >= (1 - sgn(f_n)   * eps) * f_n
       nov_c >= (1 - sgn(nov_n) * eps) * nov_n
       (f_c - f_n) * |nov_n| > -(nov_c - nov_n) * |f_n|

   (epsilon-dominance on fitness and novelty), else reject (status 0).

Novelty is the mean distance to the ``k`` nearest *other* members: for ``c``
the ``k`` nearest members of the archive, for ``n`` the ``k`` nearest members
except ``n`` itself (all of them when fewer exist). The third inequality is the
C++ form; the authors' Python misplaces a parenthesis (``-(nov_c - nov_n*|f_n|)``)
and averages over ``k + 1`` neighbours including ``n`` itself: neither is
reproduced (docs/decisions.md §1).

Determinism of ties and rounding, which the vectorised kernel and any
one-at-a-time reference must share for statuses to agree exactly:

* squared distances are accumulated dimension by dimension from 0.0,
  ``s += (x_j - b_j)**2``, and distances are their ``sqrt``;
* the nearest member is the lowest index among equal squared distances;
* a novelty sums the square roots of the ``k`` smallest squared distances in
  ascending order, left to right, and divides by their count.

Entry order: a novel candidate is appended; a replacing candidate takes its
neighbour's row in place (the authors pop the neighbour and append instead), so
rows never move and ``add`` costs no O(N) shifting.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from numba import njit

from daqd.config import check_bounds, param, require

REJECTED, ADDED, REPLACED = 0, 1, 2
_CORE = ("genotypes", "descriptors", "fitness")
# per-row storage besides the extra columns: entries, then the sorted index
_ROW_ARRAYS = ("_genotypes", "_descriptors", "_fitness", "_keys", "_order", "_where")


@dataclass(frozen=True)
class ArchiveConfig:
    """``l``: novelty distance in descriptor units (0.015 = 4.5 cm for omni);
    ``eps``: tolerance of the crowding and dominance tests; ``k``: neighbours
    in the novelty score."""

    l: float | None = param(None, gt=0, doc="novelty distance in descriptor units; null = the task's "
                                              "(omni 0.015 = 4.5 cm, forward 0.2)")
    eps: float = param(0.1, ge=0, lt=1, doc="tolerance of the crowding and epsilon-dominance tests")
    k: int = param(15, ge=1, doc="neighbours in the novelty score")

    def __post_init__(self):
        check_bounds(self, "archive")

    def for_task(self, task) -> "ArchiveConfig":
        """This config with ``l`` filled in from the task when it is null."""
        return self if self.l is not None else dataclasses.replace(self, l=task.archive_l)


# -- the sequential kernel ---------------------------------------------------
# Candidates are inserted one at a time by a compiled kernel, so a batch is
# exactly a sequence of single insertions (later candidates see earlier ones).
# Neighbour queries stay sub-linear through a sort-based index (sferes2's
# "sort_based_storage"): rows sorted by their first descriptor coordinate, and
# a scan outward from the query that stops once that coordinate alone is
# farther than the k-th best squared distance found. Pruning is exact: the
# squared distance is accumulated from the first coordinate's term upwards
# and float addition of non-negative terms never decreases, so a pruned row
# is strictly farther than every kept one.


@njit(cache=True)
def _sq_dist(desc, row, b):
    s = 0.0
    for j in range(desc.shape[1]):
        t = desc[row, j] - b[j]
        s += t * t
    return s


@njit(cache=True)
def _knn(desc, keys, order, size, b, exclude, k, best_sq, best_row):
    """The min(k, available) nearest rows to ``b`` except row ``exclude``,
    into ``best_sq``/``best_row`` sorted by (squared distance, row), so ties
    go to the lowest row. Returns how many were found."""
    m = 0
    hi = np.searchsorted(keys[:size], b[0])
    lo = hi - 1
    while lo >= 0 or hi < size:
        # the first coordinate's term of the squared distance, exactly as
        # _sq_dist computes it, on each side of the query
        t_lo = (keys[lo] - b[0]) * (keys[lo] - b[0]) if lo >= 0 else np.inf
        t_hi = (keys[hi] - b[0]) * (keys[hi] - b[0]) if hi < size else np.inf
        if hi >= size or (lo >= 0 and t_lo <= t_hi):
            t, p = t_lo, lo
            lo -= 1
        else:
            t, p = t_hi, hi
            hi += 1
        if m == k and t > best_sq[k - 1]:
            break
        row = order[p]
        if row == exclude:
            continue
        v = _sq_dist(desc, row, b)
        if m < k:
            j = m
            m += 1
        elif v < best_sq[k - 1] or (v == best_sq[k - 1] and row < best_row[k - 1]):
            j = k - 1
        else:
            continue
        while j > 0 and (best_sq[j - 1] > v or (best_sq[j - 1] == v and best_row[j - 1] > row)):
            best_sq[j] = best_sq[j - 1]
            best_row[j] = best_row[j - 1]
            j -= 1
        best_sq[j] = v
        best_row[j] = row
    return m


@njit(cache=True)
def _novelty(best_sq, m):
    """Mean distance over the ascending squared distances ``best_sq[:m]``."""
    s = 0.0
    for j in range(m):
        s += math.sqrt(best_sq[j])
    return s / m


@njit(cache=True)
def _dominates(f_c, f_n, nov_c, nov_n, eps):
    sf = 1.0 if f_n >= 0 else -1.0
    sn = 1.0 if nov_n >= 0 else -1.0
    return (
        f_c >= (1.0 - sf * eps) * f_n
        and nov_c >= (1.0 - sn * eps) * nov_n
        and (f_c - f_n) * abs(nov_n) > -(nov_c - nov_n) * abs(f_n)
    )


@njit(cache=True)
def _sift(keys, order, where, size, p):
    """Restore the key order after ``keys[p]`` changed, by adjacent swaps:
    a replacement moves its key by at most l, so only appends travel far."""
    while True:
        if p > 0 and keys[p - 1] > keys[p]:
            q = p - 1
        elif p + 1 < size and keys[p + 1] < keys[p]:
            q = p + 1
        else:
            return
        keys[p], keys[q] = keys[q], keys[p]
        order[p], order[q] = order[q], order[p]
        where[order[p]] = p
        where[order[q]] = q
        p = q


@njit(cache=True)
def _insert(desc, fit, keys, order, where, size, cand_desc, cand_fit, valid, l, eps, k, statuses, slots):
    """Insert candidates in order into ``desc[:size]``/``fit[:size]`` (which
    have room for all of them) and the sorted index; record each one's status
    and the row it was written to (-1 if rejected). Returns the new size."""
    crowded = (1.0 - eps) * l
    best_sq = np.empty(max(k, 2))
    best_row = np.empty(max(k, 2), dtype=np.int64)
    for c in range(cand_fit.shape[0]):
        statuses[c] = 0
        slots[c] = -1
        if not valid[c]:
            continue
        b = cand_desc[c]
        if size > 0:
            _knn(desc, keys, order, size, b, -1, 2, best_sq, best_row)
        if size == 0 or math.sqrt(best_sq[0]) > l:
            row = size
            keys[size] = b[0]
            order[size] = row
            where[row] = size
            size += 1
            _sift(keys, order, where, size, size - 1)
            statuses[c] = 1
        elif size == 1 or math.sqrt(best_sq[1]) < crowded:
            continue
        else:
            row = best_row[0]
            m = _knn(desc, keys, order, size, b, -1, k, best_sq, best_row)
            nov_c = _novelty(best_sq, m)
            m = _knn(desc, keys, order, size, desc[row], row, k, best_sq, best_row)
            nov_n = _novelty(best_sq, m)
            if not _dominates(cand_fit[c], fit[row], nov_c, nov_n, eps):
                continue
            keys[where[row]] = b[0]
            _sift(keys, order, where, size, where[row])
            statuses[c] = 2
        desc[row] = b
        fit[row] = cand_fit[c]
        slots[c] = row
    return size


def _last_writers(slots: np.ndarray) -> np.ndarray:
    """Candidates whose values end up in the archive: the last one written to
    each row (a row can be appended then replaced within one batch)."""
    written = np.flatnonzero(slots >= 0)[::-1]
    _, first = np.unique(slots[written], return_index=True)
    return written[first]


class UnstructuredArchive:
    """Growable unstructured archive; see the module docstring for the rule.

    ``extra`` maps a name to a width for per-entry float columns stored and
    moved with each entry (``{"disagreement": 1, "outcome": 3}``); they are
    read as ``archive.extra[name]`` of shape ``(N, width)``.

    The array properties are read-only views, valid until the next ``add``;
    copy them to keep them.

    Args:
        l: Novelty distance in descriptor units.
        eps: Tolerance of the crowding and epsilon-dominance tests, in [0, 1).
        k: Neighbours in the novelty score.
        descriptor_dim: Width of a descriptor.
        genotype_dim: Width of a genotype.
        extra: Name -> width of the per-entry extra columns.

    Raises:
        ConfigError: ``l`` is None (not yet filled in from the task), a parameter
            is out of range, or an extra column is reserved or has width < 1.
    """

    def __init__(self, l: float, eps: float, k: int, descriptor_dim: int, genotype_dim: int,
                 extra: Mapping[str, int] | None = None):
        require(l is not None, "the unstructured archive needs l (ArchiveConfig.for_task fills it in)")
        self.config = ArchiveConfig(l=l, eps=eps, k=k)
        require(descriptor_dim >= 1, f"descriptor_dim must be >= 1, got {descriptor_dim}")
        require(genotype_dim >= 1, f"genotype_dim must be >= 1, got {genotype_dim}")
        extra = dict(extra or {})
        for name, width in extra.items():
            require(name not in _CORE, f"extra column name {name!r} is reserved")
            require(int(width) >= 1, f"extra column {name!r} needs width >= 1, got {width}")
        self.descriptor_dim = int(descriptor_dim)
        self.genotype_dim = int(genotype_dim)
        self.extra_widths = {name: int(w) for name, w in extra.items()}
        self._size = 0
        self._allocate(0)

    @classmethod
    def from_config(cls, config: ArchiveConfig, descriptor_dim: int, genotype_dim: int,
                    extra: Mapping[str, int] | None = None) -> "UnstructuredArchive":
        """An empty archive with ``config``'s rule parameters (``l`` filled in:
        :meth:`ArchiveConfig.for_task`); the rest as the constructor's. Raises as
        the constructor."""
        return cls(config.l, config.eps, config.k, descriptor_dim, genotype_dim, extra)

    def _allocate(self, capacity: int):
        self._genotypes = np.empty((capacity, self.genotype_dim))
        self._descriptors = np.empty((capacity, self.descriptor_dim))
        self._fitness = np.empty(capacity)
        self._extra = {name: np.empty((capacity, w)) for name, w in self.extra_widths.items()}
        # the sorted index: keys[p] = descriptors[order[p], 0] ascending,
        # where[row] = p
        self._keys = np.empty(capacity)
        self._order = np.empty(capacity, dtype=np.int64)
        self._where = np.empty(capacity, dtype=np.int64)

    def _reserve(self, capacity: int):
        if capacity <= self._fitness.shape[0]:
            return
        # doubling keeps growth amortised O(1) per entry
        new_capacity = max(capacity, 2 * self._fitness.shape[0], 64)
        old = {attr: getattr(self, attr) for attr in _ROW_ARRAYS}
        old_extra = self._extra
        self._allocate(new_capacity)
        n = self._size
        for attr, arr in old.items():
            getattr(self, attr)[:n] = arr[:n]
        for name, arr in old_extra.items():
            self._extra[name][:n] = arr[:n]

    # -- read access ----------------------------------------------------------

    def __len__(self) -> int:
        return self._size

    @staticmethod
    def _view(arr: np.ndarray, n: int) -> np.ndarray:
        v = arr[:n]
        v.flags.writeable = False
        return v

    @property
    def genotypes(self) -> np.ndarray:
        return self._view(self._genotypes, self._size)

    @property
    def descriptors(self) -> np.ndarray:
        return self._view(self._descriptors, self._size)

    @property
    def fitness(self) -> np.ndarray:
        return self._view(self._fitness, self._size)

    @property
    def extra(self) -> dict[str, np.ndarray]:
        return {name: self._view(arr, self._size) for name, arr in self._extra.items()}

    # -- insertion --------------------------------------------------------------

    def _check_batch(self, genotypes, descriptors, fitness, extra):
        g = np.asarray(genotypes, dtype=float)
        d = np.ascontiguousarray(descriptors, dtype=float)
        f = np.ascontiguousarray(fitness, dtype=float)
        if f.ndim != 1:
            raise ValueError(f"fitness must have shape (B,), got {f.shape}")
        b = f.shape[0]
        if g.shape != (b, self.genotype_dim):
            raise ValueError(f"genotypes must have shape ({b}, {self.genotype_dim}), got {g.shape}")
        if d.shape != (b, self.descriptor_dim):
            raise ValueError(f"descriptors must have shape ({b}, {self.descriptor_dim}), got {d.shape}")
        extra = dict(extra or {})
        unknown = sorted(set(extra) - set(self.extra_widths))
        if unknown:
            raise ValueError(f"unknown extra columns {unknown}; known: {sorted(self.extra_widths)}")
        cols = {}
        for name, w in self.extra_widths.items():
            # a column the caller does not have (e.g. no model disagreement
            # for a real evaluation) is stored as NaN
            if name not in extra:
                cols[name] = np.full((b, w), np.nan)
                continue
            col = np.asarray(extra[name], dtype=float)
            col = col.reshape(b, 1) if (w == 1 and col.shape == (b,)) else col
            if col.shape != (b, w):
                raise ValueError(f"extra[{name!r}] must have shape ({b}, {w}), got {col.shape}")
            cols[name] = col
        return g, d, f, cols

    def add(self, genotypes, descriptors, fitness, extra: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """Insert a batch in order, exactly as if one candidate at a time.

        Args:
            genotypes: ``(B, genotype_dim)``.
            descriptors: ``(B, descriptor_dim)``; a non-finite one is rejected.
            fitness: ``(B,)``; a non-finite one is rejected.
            extra: Name -> ``(B, width)`` (``(B,)`` for width 1) for some of the
                archive's extra columns; a missing column is stored as NaN.

        Returns:
            int8 statuses ``(B,)``: 0 rejected, 1 added as novel, 2 replaced its
            nearest neighbour.

        Raises:
            ValueError: A shape does not match, or ``extra`` names an unknown column.
        """
        g, d, f, cols = self._check_batch(genotypes, descriptors, fitness, extra)
        b = f.shape[0]
        self._reserve(self._size + b)
        valid = np.isfinite(f) & np.isfinite(d).all(axis=1)
        statuses = np.empty(b, dtype=np.int8)
        slots = np.empty(b, dtype=np.int64)
        cfg = self.config
        self._size = _insert(self._descriptors, self._fitness, self._keys, self._order, self._where,
                             self._size, d, f, valid,
                             float(cfg.l), float(cfg.eps), int(cfg.k), statuses, slots)
        # genotypes and extras do not affect the rule, so they are written
        # after the kernel, once per row
        winners = _last_writers(slots)
        rows = slots[winners]
        self._genotypes[rows] = g[winners]
        for name, col in cols.items():
            self._extra[name][rows] = col[winners]
        return statuses

    # -- copies and checkpoints ---------------------------------------------------

    def copy(self) -> "UnstructuredArchive":
        """Independent deep copy (seeds the imagined archive each DA-QD iteration)."""
        new = copy.copy(self)
        new.extra_widths = dict(self.extra_widths)
        for attr in _ROW_ARRAYS:
            setattr(new, attr, getattr(self, attr).copy())
        new._extra = {name: arr.copy() for name, arr in self._extra.items()}
        return new

    def state(self) -> dict[str, np.ndarray]:
        """Entries as plain arrays: ``genotypes``, ``descriptors``, ``fitness``
        and one ``(N, width)`` array per extra column, under its own name
        (the run file's ``/archive`` group). The rule parameters live in the
        config, not here."""
        n = self._size
        out = {
            "genotypes": self._genotypes[:n].copy(),
            "descriptors": self._descriptors[:n].copy(),
            "fitness": self._fitness[:n].copy(),
        }
        out.update({name: arr[:n].copy() for name, arr in self._extra.items()})
        return out

    @classmethod
    def from_state(cls, state: Mapping[str, np.ndarray], l: float, eps: float, k: int) -> "UnstructuredArchive":
        """Rebuild an archive from :meth:`state` (row order preserved, so later
        insertions behave exactly as in the original).

        Args:
            state: ``genotypes``, ``descriptors``, ``fitness``; every other key is
                an extra column ``(N, width)``.
            l, eps, k: The rule parameters (the state does not hold them).

        Returns:
            The archive, its index rebuilt.

        Raises:
            ValueError: A core array is missing, or the arrays' shapes disagree.
            ConfigError: A rule parameter is out of range (as the constructor).
        """
        missing = [key for key in _CORE if key not in state]
        if missing:
            raise ValueError(f"archive state lacks {missing}")
        g = np.asarray(state["genotypes"], dtype=float)
        d = np.asarray(state["descriptors"], dtype=float)
        f = np.asarray(state["fitness"], dtype=float)
        if g.ndim != 2 or d.ndim != 2:
            raise ValueError(f"genotypes and descriptors must be 2-D, got {g.shape} and {d.shape}")
        n = f.shape[0]
        if g.shape[0] != n or d.shape[0] != n or f.ndim != 1:
            raise ValueError(f"inconsistent archive state: genotypes {g.shape}, descriptors {d.shape}, fitness {f.shape}")
        extra = {name: np.asarray(v, dtype=float) for name, v in state.items() if name not in _CORE}
        for name, col in extra.items():
            if col.ndim != 2 or col.shape[0] != n:
                raise ValueError(f"extra column {name!r} must have shape ({n}, width), got {col.shape}")
        archive = cls(l, eps, k, d.shape[1], g.shape[1], {name: col.shape[1] for name, col in extra.items()})
        archive._reserve(n)
        archive._genotypes[:n] = g
        archive._descriptors[:n] = d
        archive._fitness[:n] = f
        for name, col in extra.items():
            archive._extra[name][:n] = col
        archive._size = n
        archive._rebuild_index()
        return archive

    def restore(self, state: Mapping[str, np.ndarray]) -> "UnstructuredArchive":
        """A new archive with this one's rule parameters holding ``state``'s entries
        (the run file's ``/archive``); raises as :meth:`from_state`."""
        c = self.config
        return UnstructuredArchive.from_state(state, c.l, c.eps, c.k)

    def _rebuild_index(self):
        n = self._size
        order = np.argsort(self._descriptors[:n, 0], kind="stable")
        self._order[:n] = order
        self._keys[:n] = self._descriptors[order, 0]
        self._where[order] = np.arange(n)
