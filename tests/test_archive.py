"""UnstructuredArchive: the sferes2 rule on hand-built cases, and batch
insertion equal to a plain one-at-a-time reference on random streams."""

import math

import numpy as np
import pytest

from daqd.config import ConfigError, from_dict
from daqd.qd.archive import ArchiveConfig, UnstructuredArchive


# -- a deliberately plain reference: one candidate at a time, brute force -------
# It shares only the documented conventions with the package (squared
# distances accumulated dimension by dimension, ties to the lowest row, novelty
# summed in ascending order), which is what exact equality needs.


def _sq(desc, b):
    s = np.zeros(len(desc))
    for j in range(desc.shape[1]):
        t = desc[:, j] - b[j]
        s += t * t
    return s


def _ascending(sq, rows):
    return rows[np.lexsort((rows, sq[rows]))]


def _novelty(sq, rows, k):
    total = 0.0
    nearest = _ascending(sq, rows)[:k]
    for r in nearest:
        total += math.sqrt(sq[r])
    return total / len(nearest)


def _sgn(x):
    return 1.0 if x >= 0 else -1.0


class Reference:
    def __init__(self, l, eps, k, dim):
        self.l, self.eps, self.k = l, eps, k
        self.desc = np.empty((0, dim))
        self.fit = np.empty(0)
        self.rows = []  # index of the candidate stored in each row

    def add_one(self, i, b, f):
        n_members = len(self.fit)
        if not (np.isfinite(f) and np.isfinite(b).all()):
            return 0
        if n_members == 0:
            return self._append(i, b, f)
        sq = _sq(self.desc, b)
        order = _ascending(sq, np.arange(n_members))
        if math.sqrt(sq[order[0]]) > self.l:
            return self._append(i, b, f)
        if n_members == 1 or math.sqrt(sq[order[1]]) < (1.0 - self.eps) * self.l:
            return 0
        n = order[0]
        nov_c = _novelty(sq, np.arange(n_members), self.k)
        others = np.array([r for r in range(n_members) if r != n])
        nov_n = _novelty(_sq(self.desc, self.desc[n]), others, self.k)
        f_n, eps = self.fit[n], self.eps
        if (f >= (1.0 - _sgn(f_n) * eps) * f_n
                and nov_c >= (1.0 - _sgn(nov_n) * eps) * nov_n
                and (f - f_n) * abs(nov_n) > -(nov_c - nov_n) * abs(f_n)):
            self.desc[n], self.fit[n], self.rows[n] = b, f, i
            return 2
        return 0

    def _append(self, i, b, f):
        self.desc = np.vstack([self.desc, b])
        self.fit = np.append(self.fit, f)
        self.rows.append(i)
        return 1


def _stream(seed, n, dim, kind):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        desc = rng.random((n, dim))
        fit = rng.normal(size=n)
    elif kind == "clustered":
        desc = 0.5 + 0.08 * rng.standard_normal((n, dim))
        fit = -np.abs(rng.normal(size=n))
    else:  # lattice: exact duplicates and equal distances, tied and zero fitness
        q = 32 if dim == 2 else 8
        desc = np.round(rng.random((n, dim)) * q) / q
        fit = rng.integers(-2, 3, size=n).astype(float)
    desc[rng.random(n) < 0.005] = np.nan
    return desc, fit


STREAMS = [
    # (seed, n, dim, kind, l, eps, k)
    (0, 3000, 2, "uniform", 0.05, 0.1, 15),
    (1, 4000, 2, "clustered", 0.015, 0.1, 15),
    (2, 2500, 6, "uniform", 0.35, 0.1, 15),
    (3, 2000, 2, "lattice", 0.07, 0.5, 3),
    (4, 2000, 6, "lattice", 0.3, 0.5, 5),
]


@pytest.mark.parametrize("seed,n,dim,kind,l,eps,k", STREAMS)
def test_batches_equal_one_at_a_time(seed, n, dim, kind, l, eps, k):
    desc, fit = _stream(seed, n, dim, kind)
    ids = np.arange(n, dtype=float)[:, None]
    ref = Reference(l, eps, k, dim)
    expected = np.array([ref.add_one(i, desc[i], fit[i]) for i in range(n)], dtype=np.int8)

    archive = UnstructuredArchive(l, eps, k, dim, 1)
    rng = np.random.default_rng(100 + seed)
    cuts = np.unique(np.concatenate([[0, n], rng.integers(0, n, size=n // 150)]))
    statuses = np.concatenate([archive.add(ids[a:b], desc[a:b], fit[a:b]) for a, b in zip(cuts[:-1], cuts[1:])])

    assert statuses.dtype == np.int8
    np.testing.assert_array_equal(statuses, expected)
    assert (expected == 2).sum() >= 30, "the stream should exercise replacements"
    np.testing.assert_array_equal(archive.genotypes[:, 0], ref.rows)
    np.testing.assert_array_equal(archive.descriptors, ref.desc)
    np.testing.assert_array_equal(archive.fitness, ref.fit)


def test_whole_stream_in_one_batch_equals_singletons():
    desc, fit = _stream(5, 1500, 2, "uniform")
    g = np.arange(1500, dtype=float)[:, None]
    one = UnstructuredArchive(0.04, 0.1, 15, 2, 1)
    singles = np.concatenate([one.add(g[i:i + 1], desc[i:i + 1], fit[i:i + 1]) for i in range(1500)])
    batch = UnstructuredArchive(0.04, 0.1, 15, 2, 1)
    np.testing.assert_array_equal(batch.add(g, desc, fit), singles)
    for key, value in one.state().items():
        np.testing.assert_array_equal(batch.state()[key], value)


# -- hand-built cases -------------------------------------------------------------


def _archive(points, fitness, l, eps, k):
    points = np.asarray(points, dtype=float)
    state = {"genotypes": np.zeros((len(points), 1)), "descriptors": points,
             "fitness": np.asarray(fitness, dtype=float)}
    return UnstructuredArchive.from_state(state, l, eps, k)


def _add(archive, point, f):
    return int(archive.add([[1.0]], [point], [f])[0])


def test_empty_archive_adds():
    a = UnstructuredArchive(0.1, 0.1, 15, 2, 1)
    assert _add(a, [0.5, 0.5], -3.0) == 1
    assert len(a) == 1


def test_novel_only_when_strictly_farther_than_l():
    # l = 0.5 and these coordinates make distances exact in binary
    a = _archive([[0.0, 0.0], [2.0, 0.0]], [0.0, 0.0], l=0.5, eps=0.5, k=1)
    assert _add(a, [-0.5, 0.0], 100.0) == 0  # d1 == l: not novel, and not novel enough to replace
    assert _add(a, [-0.5 - 1e-9, 0.0], -100.0) == 1
    assert len(a) == 3


def test_archive_of_one_member_rejects_non_novel():
    a = _archive([[0.5, 0.5]], [0.0], l=0.1, eps=0.1, k=15)
    assert _add(a, [0.55, 0.5], 100.0) == 0
    assert _add(a, [0.61, 0.5], -100.0) == 1


def test_crowded_reject_and_its_strict_boundary():
    # crowding threshold (1 - eps) * l = 0.25 exactly
    crowded = _archive([[0.0, 0.0], [0.45, 0.0]], [1.0, 1.0], l=0.5, eps=0.5, k=1)
    assert _add(crowded, [0.22, 0.0], 1e6) == 0  # d2 = 0.23 < 0.25

    # d1 == d2 == 0.25: not crowded (strict), the tie goes to row 0, and
    # nov_c = 0.25 >= (1 - 0.5) * nov_n = 0.25 holds with equality
    a = _archive([[0.0, 0.0], [0.5, 0.0]], [1.0, 1.0], l=0.5, eps=0.5, k=1)
    assert _add(a, [0.25, 0.0], 2.0) == 2
    np.testing.assert_array_equal(a.descriptors, [[0.25, 0.0], [0.5, 0.0]])
    np.testing.assert_array_equal(a.fitness, [2.0, 1.0])


# n = (0.5, 0.5) with neighbours 0.1 above and below (nov_n = 0.1 for k = 2);
# c = (0.59, 0.5): d1 = 0.09 <= l, d2 = 0.1345 >= 0.09, nov_c = 0.1123 (12 % more novel)
OPEN_SIDE = dict(points=[[0.5, 0.5], [0.5, 0.6], [0.5, 0.4]], c=[0.59, 0.5], l=0.1, eps=0.1, k=2)
# n = (0.5, 0.5) with neighbours 0.2 away (nov_n = 0.2); c = (0.5, 0.59): nov_c = 0.1
CROWDED_SIDE = dict(points=[[0.5, 0.5], [0.5, 0.7], [0.5, 0.3]], c=[0.5, 0.59], l=0.1, eps=0.1, k=2)


def _case(geometry, f_n, f_c):
    g = geometry
    a = _archive(g["points"], [f_n, 0.0, 0.0], g["l"], g["eps"], g["k"])
    status = _add(a, g["c"], f_c)
    if status == 2:
        np.testing.assert_array_equal(a.descriptors[0], g["c"])
        assert a.fitness[0] == f_c and len(a) == 3
    return status


def test_replacement_when_fitter_and_as_novel():
    assert _case(OPEN_SIDE, 1.0, 1.5) == 2


def test_fitter_but_much_less_novel_is_rejected():
    assert _case(CROWDED_SIDE, 1.0, 10.0) == 0


def test_epsilon_dominance_trades_fitness_for_novelty():
    # 5 % less fit, 12 % more novel: (-0.05)(0.1) > -(0.0123)(1)
    assert _case(OPEN_SIDE, 1.0, 0.95) == 2
    assert _case(OPEN_SIDE, 1.0, 0.89) == 0  # below (1 - eps) * f_n


def test_negative_fitness_tolerance():
    # f_n = -1: (1 - sgn(f_n) eps) f_n = (1 + 0.1)(-1) = -1.1
    assert _case(OPEN_SIDE, -1.0, -1.05) == 2
    assert _case(OPEN_SIDE, -1.0, -1.12) == 0


def test_zero_fitness_neighbour():
    # sgn(0) = +1: f_c >= 0 is required, and with f_n = 0 the third test
    # reduces to (f_c - 0) * nov_n > 0, so an equally fit c never replaces
    assert _case(OPEN_SIDE, 0.0, 0.001) == 2
    assert _case(OPEN_SIDE, 0.0, 0.0) == 0
    assert _case(OPEN_SIDE, 0.0, -0.001) == 0


def test_equality_edges_of_the_dominance_test():
    # k = 1, n = (0, 0), m = (0.25, 0), c = (-0.25, 0): nov_c = nov_n = 0.25 exactly
    def tie(f_c):
        a = _archive([[0.0, 0.0], [0.25, 0.0]], [1.0, 0.0], l=0.5, eps=0.5, k=1)
        return _add(a, [-0.25, 0.0], f_c)

    assert tie(1.0) == 0  # third inequality holds with equality: strict, so no
    assert tie(1.0 + 1e-9) == 2

    # m = (0.125, 0): nov_n = 0.125, nov_c = 0.25; f_c = (1 - eps) f_n exactly passes
    def edge(f_c):
        a = _archive([[0.0, 0.0], [0.125, 0.0]], [1.0, 0.0], l=0.5, eps=0.5, k=1)
        return _add(a, [-0.25, 0.0], f_c)

    assert edge(0.5) == 2
    assert edge(0.5 - 1e-9) == 0


def test_novelty_uses_fewer_than_k_members_when_the_archive_is_small():
    # k = 15 but 3 members: nov_c = mean of 3 distances, nov_n of its 2 others
    a = _archive(OPEN_SIDE["points"], [1.0, 0.0, 0.0], l=0.1, eps=0.1, k=15)
    # nov_c = (0.09 + 2 * 0.1345) / 3 = 0.1197 > nov_n = 0.1
    assert _add(a, OPEN_SIDE["c"], 1.0 + 1e-9) == 2


def test_non_finite_candidates_are_rejected():
    a = _archive([[0.0, 0.0]], [0.0], l=0.1, eps=0.1, k=15)
    s = a.add(np.zeros((3, 1)), [[np.nan, 0.5], [0.5, np.inf], [0.7, 0.7]], [1.0, 1.0, np.nan])
    np.testing.assert_array_equal(s, [0, 0, 0])
    assert len(a) == 1


# -- storage --------------------------------------------------------------------------


def test_a_row_appended_then_replaced_in_one_batch_keeps_the_last_writer():
    a = _archive([[0.0, 0.0]], [0.0], l=0.5, eps=0.5, k=2)
    a = UnstructuredArchive.from_state({**a.state(), "tag": np.zeros((1, 2))}, 0.5, 0.5, 2)
    s = a.add([[1.0], [2.0]], [[0.6, 0.0], [0.85, 0.0]], [1.0, 2.0], extra={"tag": [[1, 1], [2, 2]]})
    np.testing.assert_array_equal(s, [1, 2])
    np.testing.assert_array_equal(a.genotypes[:, 0], [0.0, 2.0])
    np.testing.assert_array_equal(a.extra["tag"], [[0, 0], [2, 2]])


def test_extra_columns_move_with_their_entries():
    desc, fit = _stream(7, 3000, 2, "uniform")
    ids = np.arange(3000, dtype=float)
    a = UnstructuredArchive(0.05, 0.1, 15, 2, 2, extra={"disagreement": 1, "outcome": 3})
    statuses = []
    for s in range(0, 3000, 200):
        sl = slice(s, s + 200)
        extra = {"disagreement": 2 * ids[sl], "outcome": np.stack([ids[sl], fit[sl], -ids[sl]], axis=1)}
        statuses.append(a.add(np.stack([ids[sl], ids[sl]], axis=1), desc[sl], fit[sl], extra=extra))
    assert (np.concatenate(statuses) == 2).sum() > 50
    stored = a.genotypes[:, 0].astype(int)
    assert a.extra["disagreement"].shape == (len(a), 1)
    np.testing.assert_array_equal(a.extra["disagreement"][:, 0], 2 * stored)
    np.testing.assert_array_equal(a.extra["outcome"], np.stack([stored, fit[stored], -stored], axis=1))
    np.testing.assert_array_equal(a.descriptors, desc[stored])
    np.testing.assert_array_equal(a.fitness, fit[stored])


def test_missing_extra_is_nan_and_unknown_extra_raises():
    a = UnstructuredArchive(0.1, 0.1, 15, 2, 1, extra={"disagreement": 1})
    a.add([[0.0]], [[0.5, 0.5]], [1.0])
    assert np.isnan(a.extra["disagreement"]).all()
    with pytest.raises(ValueError, match="unknown extra"):
        a.add([[0.0]], [[0.9, 0.9]], [1.0], extra={"outcome": [[1.0]]})
    with pytest.raises(ValueError, match="shape"):
        a.add([[0.0]], [[0.9, 0.9]], [1.0], extra={"disagreement": [[1.0, 2.0]]})


def test_shape_errors_are_clear():
    a = UnstructuredArchive(0.1, 0.1, 15, 2, 3)
    with pytest.raises(ValueError, match="descriptors"):
        a.add(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2))
    with pytest.raises(ValueError, match="genotypes"):
        a.add(np.zeros((2, 4)), np.zeros((2, 2)), np.zeros(2))


def test_views_are_read_only():
    a = UnstructuredArchive(0.1, 0.1, 15, 2, 1)
    a.add([[0.0]], [[0.5, 0.5]], [1.0])
    with pytest.raises(ValueError):
        a.fitness[0] = 5.0


def _filled(seed=8, n=2000, extra=None):
    desc, fit = _stream(seed, n, 2, "uniform")
    a = UnstructuredArchive(0.04, 0.1, 15, 2, 1, extra=extra)
    cols = {name: np.full((n, w), float(seed)) for name, w in (extra or {}).items()}
    a.add(np.arange(n, dtype=float)[:, None], desc, fit, extra=cols)
    return a


def _assert_same(state_a, state_b):
    assert state_a.keys() == state_b.keys()
    for key in state_a:
        assert state_a[key].dtype == state_b[key].dtype
        np.testing.assert_array_equal(state_a[key], state_b[key])


def test_copy_is_independent_and_behaves_identically():
    a = _filled(extra={"outcome": 3})
    before = a.state()
    b = a.copy()
    desc, fit = _stream(9, 1000, 2, "uniform")
    g = np.zeros((1000, 1))
    sb = b.add(g, desc, fit, extra={"outcome": np.ones((1000, 3))})
    assert (sb > 0).any()
    _assert_same(a.state(), before)
    sa = a.add(g, desc, fit, extra={"outcome": np.ones((1000, 3))})
    np.testing.assert_array_equal(sa, sb)
    _assert_same(a.state(), b.state())


def test_state_round_trip_is_exact_and_continues_identically():
    a = _filled(extra={"disagreement": 1, "outcome": 3})
    state = a.state()
    assert set(state) == {"genotypes", "descriptors", "fitness", "disagreement", "outcome"}
    b = UnstructuredArchive.from_state(state, 0.04, 0.1, 15)
    _assert_same(b.state(), state)
    assert b.extra_widths == a.extra_widths
    desc, fit = _stream(10, 1000, 2, "lattice")
    g = np.zeros((1000, 1))
    np.testing.assert_array_equal(a.add(g, desc, fit), b.add(g, desc, fit))
    _assert_same(a.state(), b.state())


def test_grows_past_its_initial_capacity():
    a = UnstructuredArchive(0.001, 0.1, 15, 2, 1)
    rng = np.random.default_rng(11)
    for _ in range(10):
        a.add(np.zeros((500, 1)), rng.random((500, 2)), np.zeros(500))
    assert len(a) > 4000
    assert a.descriptors.shape == (len(a), 2)


def test_config_validation():
    from daqd.tasks import get_task

    # l's one source is the task (the authors' per-task values)
    assert ArchiveConfig().l is None
    assert ArchiveConfig().for_task(get_task("omni")) == ArchiveConfig(l=0.015, eps=0.1, k=15)
    assert ArchiveConfig().for_task(get_task("forward")).l == 0.2
    assert ArchiveConfig(l=0.05).for_task(get_task("forward")).l == 0.05
    assert from_dict(ArchiveConfig, {"l": 0.2, "k": 10}).k == 10
    for bad in ({"l": 0.0}, {"eps": 1.0}, {"eps": -0.1}, {"k": 0}, {"nov_l": 0.1}):
        with pytest.raises(ConfigError):
            from_dict(ArchiveConfig, bad)
    with pytest.raises(ConfigError):
        UnstructuredArchive(-1.0, 0.1, 15, 2, 1)
    with pytest.raises(ConfigError, match="reserved"):
        UnstructuredArchive(0.1, 0.1, 15, 2, 1, extra={"fitness": 1})
    a = UnstructuredArchive.from_config(ArchiveConfig(l=0.2), 6, 36)
    assert a.config.l == 0.2 and a.descriptor_dim == 6 and len(a) == 0


# -- the grid archive (MAP-Elites) --------------------------------------------------


def test_grid_archive_keeps_the_best_per_cell_in_batch_order():
    from daqd.qd.grid import GridArchive

    g = GridArchive(0.0, 1.0, 4, 2, 1, extra={"disagreement": 1})
    d = [[0.1, 0.1], [0.15, 0.2], [0.12, 0.05], [0.9, 0.9], [1.7, -3.0], [np.nan, 0.5]]
    f = [1.0, 0.5, 2.0, 0.0, 0.3, 9.0]
    status = g.add(np.arange(6.0)[:, None], d, f, extra={"disagreement": np.arange(6.0)})
    # cell (0,0): added, rejected (worse), replaced (better); (3,3) added; out of bounds
    # -> edge cell (3,0); non-finite rejected
    assert status.tolist() == [1, 0, 2, 1, 1, 0]
    assert len(g) == 3
    assert g.fitness.tolist() == [2.0, 0.0, 0.3]
    assert g.genotypes[:, 0].tolist() == [2.0, 3.0, 4.0]
    assert g.extra["disagreement"][:, 0].tolist() == [2.0, 3.0, 4.0]
    # equal fitness does not replace (strictly better only)
    assert g.add([[9.0]], [[0.1, 0.1]], [2.0]).tolist() == [0]
    # a brute-force reference: best fitness per cell over everything offered
    rng = np.random.default_rng(3)
    ref = GridArchive(0.0, 1.0, 5, 2, 3)
    best = {}
    for _ in range(5):
        dd, ff = rng.random((50, 2)), rng.normal(size=50)
        ref.add(rng.random((50, 3)), dd, ff)
        for c, v in zip(ref.cell_of(dd), ff):
            best[int(c)] = max(best.get(int(c), -np.inf), v)
    assert sorted(best) == sorted(ref.cell_of(ref.descriptors).tolist())
    np.testing.assert_array_equal(np.sort(ref.fitness), np.sort(list(best.values())))


def test_grid_archive_state_copy_and_restore():
    from daqd.qd.grid import GridArchive

    rng = np.random.default_rng(0)
    g = GridArchive(0.0, 1.0, 6, 2, 3, extra={"outcome": 3})
    g.add(rng.random((80, 3)), rng.random((80, 2)), rng.normal(size=80), extra={"outcome": rng.random((80, 3))})
    copy = g.copy()
    copy.add(rng.random((10, 3)), rng.random((10, 2)), rng.normal(size=10) + 5)
    assert len(copy) >= len(g) and not np.array_equal(copy.fitness[: len(g)], g.fitness)
    restored = g.restore(g.state())
    batch = (rng.random((40, 3)), rng.random((40, 2)), rng.normal(size=40))
    np.testing.assert_array_equal(g.add(*batch), restored.add(*batch))
    for key, value in g.state().items():
        np.testing.assert_array_equal(value, restored.state()[key])
    with pytest.raises(ValueError, match="two elites"):
        GridArchive.from_state({**g.state(), "descriptors": np.full_like(g.descriptors, 0.5)}, 0.0, 1.0, 6)


def test_grid_cells_default_to_the_archive_resolution():
    from daqd.qd.grid import GridConfig
    from daqd.tasks import get_task

    assert GridConfig().for_task(get_task("omni")).cells == 67  # ceil(1 / 0.015)
    assert GridConfig().for_task(get_task("forward")).cells == 5
    assert GridConfig(cells=10).for_task(get_task("omni")).cells == 10
    with pytest.raises(ConfigError, match="grid.cells"):
        from_dict(GridConfig, {"cells": 0})
