"""2-D pose composition: where a move given in a robot's frame ends in the world.

One definition for the planner's numba kernels (which inline it), the replays and the
planning benchmark, so that the GP's predictions drawn in a replay are the end points
the planner searched over.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def wrap(angle):
    """``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def compose(x, y, th, dx, dy, dth):
    """The world pose (x, y, yaw in [-pi, pi)) after moving by (dx, dy, dth), given in
    the frame of world pose (x, y, th)."""
    c, s = math.cos(th), math.sin(th)
    return x + c * dx - s * dy, y + s * dx + c * dy, wrap(th + dth)
