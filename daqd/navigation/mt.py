"""The planner's random numbers: numba's NumPy generator, with a state the caller owns.

Inside numba code, ``np.random`` draws from one generator per thread, shared by every
jitted function of the process: seeding it for a tree reseeded it for all of them. This
module computes the same numbers (MT19937 seeded with a 32-bit integer; ``random``,
``normal`` and ``randint`` as numba implements ``np.random.random``, ``np.random.normal``
and ``np.random.randint``) from a state array made by :func:`new_state`, so a tree's
numbers depend on its seed alone and the trials of earlier versions are reproduced bit
for bit (tests/test_navigation.py compares the two generators).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_N, _M = 624, 397
_MASK32 = 0xFFFFFFFF
# one array: the 624 words, then the next word's index, whether a deviate is kept, and
# the kept deviate's bits (three arrays made the planner ~1.6x slower than with numba's
# own generator; this layout ~1.1x)
_INDEX, _HAS_GAUSS, _GAUSS = _N, _N + 1, _N + 2


@njit(cache=True)
def new_state(seed):
    """The (627,) int64 state of MT19937 seeded with the 32-bit integer ``seed``
    (Knuth's initialisation, as numba's ``np.random.seed``)."""
    state = np.zeros(_N + 3, np.int64)
    s = np.int64(seed) & _MASK32
    for pos in range(_N):
        state[pos] = s
        s = (1812433253 * (s ^ (s >> 30)) + pos + 1) & _MASK32
    state[_INDEX] = _N
    return state


@njit(cache=True)
def _mix(state, i, j, k):
    y = (state[i] & 0x80000000) | (state[j] & 0x7FFFFFFF)
    v = state[k] ^ (y >> 1)
    if y & 1:
        v ^= 0x9908B0DF
    state[i] = v


@njit(cache=True)
def _twist(state):
    for i in range(_N - _M):
        _mix(state, i, i + 1, i + _M)
    for i in range(_N - _M, _N - 1):
        _mix(state, i, i + 1, i + _M - _N)
    _mix(state, _N - 1, 0, _M - 1)


# inlined: the planner's innermost loops draw one word at a time
@njit(cache=True, inline="always")
def next_u32(state):
    i = state[_INDEX]
    if i >= _N:
        _twist(state)
        i = 0
    state[_INDEX] = i + 1
    y = state[i]
    y ^= y >> 11
    y ^= (y << 7) & 0x9D2C5680
    y ^= (y << 15) & 0xEFC60000
    y ^= y >> 18
    return y


@njit(cache=True)
def random(state):
    """A double in [0, 1) with 53 random bits."""
    a = next_u32(state) >> 5
    b = next_u32(state) >> 6
    return (b + a * 67108864.0) / 9007199254740992.0


@njit(cache=True)
def normal(state):
    """A standard normal deviate (polar Box-Muller; the pair's second is kept for the next call)."""
    if state[_HAS_GAUSS]:
        state[_HAS_GAUSS] = 0
        value = state[_GAUSS:].view(np.float64)[0]
    else:
        while True:
            x1 = 2.0 * random(state) - 1.0
            x2 = 2.0 * random(state) - 1.0
            r2 = x1 * x1 + x2 * x2
            if r2 < 1.0 and r2 != 0.0:
                break
        f = math.sqrt(-2.0 * math.log(r2) / r2)
        state[_GAUSS:].view(np.float64)[0] = f * x1
        state[_HAS_GAUSS] = 1
        value = f * x2
    return 0.0 + 1.0 * value  # numba's normal(loc=0, scale=1): the sign of a zero as there


@njit(cache=True)
def _bit_length(v):
    """Bits of ``v`` >= 0, by halving (the planner calls randint in its innermost loops)."""
    bits = 0
    if v >> 32:
        bits, v = bits + 32, v >> 32
    if v >> 16:
        bits, v = bits + 16, v >> 16
    if v >> 8:
        bits, v = bits + 8, v >> 8
    if v >> 4:
        bits, v = bits + 4, v >> 4
    if v >> 2:
        bits, v = bits + 2, v >> 2
    if v >> 1:
        bits, v = bits + 1, v >> 1
    return bits + v


@njit(cache=True)
def randint(state, n):
    """An integer in [0, n), n >= 1: the lowest bit_length(n - 1) bits of each draw,
    rejected until below n."""
    if n == 1:
        return 0
    bits = _bit_length(n - 1)
    while True:
        if bits <= 32:
            r = next_u32(state) & (_MASK32 >> (32 - bits))
        else:
            high = next_u32(state) & (_MASK32 >> (64 - bits))
            r = next_u32(state) + (high << 32)
        if r < n:
            return r
