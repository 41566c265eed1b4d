"""Random streams: every source of randomness in a run comes from one seed.

``streams(seed)`` spawns independent children of ``numpy.random.SeedSequence(seed)``
(the loop's variation, the surrogate's bootstrap and holdout draws, the torch
weight initialisation), so no two consumers ever read the same bit stream, and
adding a consumer later does not shift the others (a new name takes a new
spawn key at the end of :data:`STREAMS`).

A generator's state is saved one way only, :func:`rng_state` (a fixed-size
uint64 array that HDF5 stores as is), and restored with :func:`rng_from_state`.
"""

from __future__ import annotations

import numpy as np

#: the named streams of a run, in spawn order (append only: reordering changes every result)
STREAMS = ("loop", "surrogate", "torch_init", "world_noise", "planner", "model_check")

_MASK64 = (1 << 64) - 1


def seed_sequence(seed: int, name: str) -> np.random.SeedSequence:
    """The SeedSequence of stream ``name`` of run ``seed``."""
    if name not in STREAMS:
        raise ValueError(f"unknown random stream {name!r}; known: {list(STREAMS)}")
    return np.random.SeedSequence(int(seed)).spawn(len(STREAMS))[STREAMS.index(name)]


def child_seed(seed: int, name: str, *keys: int) -> int:
    """A 63-bit integer from stream ``name``, further keyed by ``keys`` (e.g. the
    planner's step), for APIs that take an integer seed."""
    parent = seed_sequence(seed, name)
    sequence = np.random.SeedSequence(parent.entropy, spawn_key=parent.spawn_key + tuple(int(k) for k in keys))
    return int(sequence.generate_state(1, np.uint64)[0] >> np.uint64(1))


def seeds32(seed: int, name: str, *keys: int, count: int) -> list[int]:
    """``count`` 32-bit integers from stream ``name`` keyed by ``keys`` (as
    :func:`child_seed`), for generators seeded with a 32-bit integer: the planner's
    numba kernels, one integer per tree."""
    sequence = np.random.SeedSequence(child_seed(seed, name, *keys))
    return [int(s) for s in sequence.generate_state(count, np.uint32)]


def generator(seed: int, name: str) -> np.random.Generator:
    """A PCG64 generator on stream ``name`` of run ``seed``."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, name)))


def torch_seed(seed: int) -> int:
    """The integer for ``torch.Generator().manual_seed`` (weight initialisation)."""
    return child_seed(seed, "torch_init")


def rng_state(rng: np.random.Generator) -> np.ndarray:
    """PCG64 state as uint64 ``[state_hi, state_lo, inc_hi, inc_lo, has_uint32, uinteger]``."""
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise ValueError(f"only PCG64 generators are resumable, got {st['bit_generator']}")
    s, inc = st["state"]["state"], st["state"]["inc"]
    return np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64, st["has_uint32"], st["uinteger"]], dtype=np.uint64)


def rng_from_state(array) -> np.random.Generator:
    v = [int(x) for x in np.asarray(array, np.uint64)]
    if len(v) != 6:
        raise ValueError(f"a generator state has 6 uint64 values, got {len(v)}")
    bit_generator = np.random.PCG64()
    bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (v[0] << 64) | v[1], "inc": (v[2] << 64) | v[3]},
        "has_uint32": v[4],
        "uinteger": v[5],
    }
    return np.random.Generator(bit_generator)
