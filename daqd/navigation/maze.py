"""Navigation maps: RTE's character grid of circular obstacles, collision
geometry, and the grid shortest path the planner's action heuristic follows.

Map file format (``daqd/navigation/maps/*.txt``)
------------------------------------------------
Optional header lines ``key: value`` come first, then the grid::

    ; comment lines start with ';' (anywhere)
    name: default          # optional, defaults to the file name
    cell: 0.5              # cell size in metres (RTE: 0.5 in simulation)
    heading: -90           # start yaw in degrees, used with 'S'
    obstacle_radius: 0.25  # default cell/2, so neighbouring obstacles touch
    **********
    * S    G *
    **********

Grid characters: ``*`` or ``#`` an obstacle (a circle of ``obstacle_radius`` at
the cell centre; a vertical cylinder in the simulator), space or ``.`` free,
``S`` the start (yaw from ``heading``), or ``> ^ < v`` the start facing +x, +y,
-x, -y (RTE's glyphs), ``G`` the goal (the cell centre). Exactly one start and
one goal. Short rows are padded with free cells.

World frame: x grows to the right along a text row, y grows *up* the page (text
row 0 is the top), and the map's lower-left corner is the origin, so cell
(column c, row r) has its centre at ((c + 1/2)·cell, (n_rows − 1 − r + 1/2)·cell)
and the map is the rectangle [0, n_cols·cell] × [0, n_rows·cell].
Departure from RTE: its maps put row r, column c at (r·cell, c·cell) (rows
along x, transposed on the page); we keep the page's orientation so a map file
looks like the maze seen from above.

Collisions treat the robot as a disc of ``robot_radius`` (0.125 m, RTE): it
collides when the disc touches an obstacle disc (centre distance <= sum of
radii, touching counts) or touches the map boundary. A move is the swept disc
(a capsule) along the straight segment between two centres. Departure from
RTE: RTE's swept test is a rectangle whose half-width is r·|Δp| (an
un-normalised perpendicular, docs/rte.md §6.2); the capsule is the intended test.

Shortest path: Dijkstra from the goal over the free cell centres, 8-connected,
an edge blocked when the swept disc of 1.5·robot_radius along it collides (RTE's
A* inflation); it gives, for every cell, the next cell towards the goal and the
remaining path length (what A* from that cell would return).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from daqd.errors import DaqdError

ROBOT_RADIUS = 0.125
#: RTE inflates the robot by 1.5 for its A* edges
ASTAR_INFLATION = 1.5
OBSTACLE_CHARS = "*#"
FREE_CHARS = " ."
START_HEADINGS = {">": 0.0, "^": 90.0, "<": 180.0, "v": -90.0}
HEADER_KEYS = ("name", "cell", "heading", "obstacle_radius")


class MazeError(DaqdError, ValueError):
    """A map file or map text is malformed."""


# -- geometry kernels (numba; shared by the Maze methods and the planner) -----


@njit(cache=True)
def _seg_dist2(px, py, x0, y0, x1, y1):
    """Squared distance from point p to segment [(x0, y0), (x1, y1)]."""
    dx, dy = x1 - x0, y1 - y0
    l2 = dx * dx + dy * dy
    t = 0.0
    if l2 > 0.0:
        t = ((px - x0) * dx + (py - y0) * dy) / l2
        t = min(1.0, max(0.0, t))
    ex, ey = x0 + t * dx - px, y0 + t * dy - py
    return ex * ex + ey * ey


@njit(cache=True)
def out_of_bounds(x, y, radius, bounds):
    """The disc at (x, y) touches or crosses the map rectangle's edge."""
    return x - radius <= bounds[0] or x + radius >= bounds[1] or y - radius <= bounds[2] or y + radius >= bounds[3]


@njit(cache=True)
def segment_hits(x0, y0, x1, y1, radius, obstacles, bounds):
    """Swept disc vs every obstacle (brute force) and the boundary. The map is a
    convex rectangle, so testing both end discs covers the whole capsule."""
    if out_of_bounds(x0, y0, radius, bounds) or out_of_bounds(x1, y1, radius, bounds):
        return True
    for i in range(obstacles.shape[0]):
        rs = obstacles[i, 2] + radius
        if _seg_dist2(obstacles[i, 0], obstacles[i, 1], x0, y0, x1, y1) <= rs * rs:
            return True
    return False


@njit(cache=True)
def segment_hits_grid(x0, y0, x1, y1, radius, obstacles, obstacle_id, cell, max_obstacle_radius, bounds):
    """:func:`segment_hits` visiting only the obstacles in the cells around the
    segment's bounding box: the planner calls this ~10^5 times per action."""
    if out_of_bounds(x0, y0, radius, bounds) or out_of_bounds(x1, y1, radius, bounds):
        return True
    nx, ny = obstacle_id.shape
    # an obstacle sits at its cell centre, so one within reach of the segment is
    # at most ceil((r_obs + radius)/cell) cells outside its bounding box
    m = int(math.ceil((radius + max_obstacle_radius) / cell))
    ix0 = max(0, int(math.floor(min(x0, x1) / cell)) - m)
    ix1 = min(nx - 1, int(math.floor(max(x0, x1) / cell)) + m)
    iy0 = max(0, int(math.floor(min(y0, y1) / cell)) - m)
    iy1 = min(ny - 1, int(math.floor(max(y0, y1) / cell)) + m)
    for ix in range(ix0, ix1 + 1):
        for iy in range(iy0, iy1 + 1):
            k = obstacle_id[ix, iy]
            if k >= 0:
                rs = obstacles[k, 2] + radius
                if _seg_dist2(obstacles[k, 0], obstacles[k, 1], x0, y0, x1, y1) <= rs * rs:
                    return True
    return False


@njit(cache=True)
def heuristic_target(x, y, goal, cell, dist, next_cell, obstacles, obstacle_id, max_obstacle_radius, bounds, robot_radius):
    """RTE's A*-waypoint (docs/rte.md §2.3) for a robot at (x, y): the goal itself
    within one cell of it, else path[1] of the shortest path (path[2] when
    path[1] is under a cell away and the straight move to path[2] is free with
    the 1.5 inflation). Returns (tx, ty, ok); ok False when no reachable cell
    touches (x, y). RTE's push-away from obstacles never fires here: waypoints
    are free cell centres, >= one cell from any obstacle centre."""
    gx, gy = goal[0], goal[1]
    if (x - gx) ** 2 + (y - gy) ** 2 <= cell * cell:
        return gx, gy, True
    nx, ny = dist.shape
    cx, cy = int(math.floor(x / cell)), int(math.floor(y / cell))
    # the cell under the robot, else the nearest reachable 8-neighbour
    best, best_d2 = -1, np.inf
    for ddx in range(-1, 2):
        for ddy in range(-1, 2):
            ix, iy = cx + ddx, cy + ddy
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny or not np.isfinite(dist[ix, iy]):
                continue
            d2 = ((ix + 0.5) * cell - x) ** 2 + ((iy + 0.5) * cell - y) ** 2
            if ddx == 0 and ddy == 0:
                d2 = -1.0
            if d2 < best_d2:
                best, best_d2 = ix * ny + iy, d2
    if best < 0:
        return 0.0, 0.0, False
    p1 = next_cell[best // ny, best % ny]
    if p1 < 0:  # the robot's cell is the goal cell
        return gx, gy, True
    p1x, p1y = (p1 // ny + 0.5) * cell, (p1 % ny + 0.5) * cell
    p2 = next_cell[p1 // ny, p1 % ny]
    if p2 >= 0 and (p1x - x) ** 2 + (p1y - y) ** 2 < cell * cell:
        p2x, p2y = (p2 // ny + 0.5) * cell, (p2 % ny + 0.5) * cell
        if not segment_hits_grid(
            x, y, p2x, p2y, ASTAR_INFLATION * robot_radius, obstacles, obstacle_id, cell, max_obstacle_radius, bounds
        ):
            return p2x, p2y, True
    return p1x, p1y, True


# -- the map -------------------------------------------------------------------


class MazeArrays(NamedTuple):
    """Everything the numba planner needs, as plain arrays and floats."""

    obstacles: np.ndarray  # (N, 3) x, y, r
    obstacle_id: np.ndarray  # (n_cols, n_rows) index into obstacles or -1
    max_obstacle_radius: float
    bounds: np.ndarray  # (4,) xmin, xmax, ymin, ymax
    goal: np.ndarray  # (2,)
    cell: float
    dist: np.ndarray  # (n_cols, n_rows) path length to the goal, inf if unreachable
    next_cell: np.ndarray  # (n_cols, n_rows) flat index ix*n_rows+iy of the next cell, -1 at the goal/unreachable
    robot_radius: float
    goal_tolerance: float


@dataclass(frozen=True, eq=False)
class Maze:
    """A grid map: ``occupied[ix, iy]`` (ix along x, iy along y from the bottom)."""

    occupied: np.ndarray
    start: tuple[float, float, float]
    goal: tuple[float, float]
    cell: float = 0.5
    obstacle_radius: float = 0.25
    robot_radius: float = ROBOT_RADIUS
    #: RTE: ||p - g|| < cell/2
    goal_tolerance: float = 0.25
    name: str = "maze"
    obstacles: np.ndarray = field(init=False, repr=False)
    obstacle_id: np.ndarray = field(init=False, repr=False)
    dist: np.ndarray = field(init=False, repr=False)
    next_cell: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        occ = np.ascontiguousarray(self.occupied, dtype=bool)
        ix, iy = np.nonzero(occ)
        obstacles = np.stack([(ix + 0.5) * self.cell, (iy + 0.5) * self.cell, np.full(len(ix), self.obstacle_radius)], 1)
        oid = np.full(occ.shape, -1, dtype=np.int64)
        oid[ix, iy] = np.arange(len(ix))
        for k, v in (("occupied", occ), ("obstacles", obstacles.reshape(-1, 3)), ("obstacle_id", oid)):
            object.__setattr__(self, k, v)
        object.__setattr__(self, "start", tuple(float(v) for v in self.start))
        object.__setattr__(self, "goal", tuple(float(v) for v in self.goal))
        if self.collides_point(*self.start[:2]):
            raise MazeError(f"map {self.name!r}: the start {self.start[:2]} collides with an obstacle or the boundary")
        dist, nxt = self._shortest_paths()
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "next_cell", nxt)
        if not np.isfinite(self.distance_to_goal(*self.start[:2])):
            raise MazeError(f"map {self.name!r}: the goal cannot be reached from the start")

    # -- geometry ------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """(n_cols, n_rows)."""
        return self.occupied.shape

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the map rectangle."""
        return (0.0, self.shape[0] * self.cell, 0.0, self.shape[1] * self.cell)

    def collides_point(self, x: float, y: float, radius: float | None = None) -> bool:
        """The robot disc at (x, y) touches an obstacle or the boundary."""
        return self.collides_segment(x, y, x, y, radius)

    def collides_segment(self, x0: float, y0: float, x1: float, y1: float, radius: float | None = None) -> bool:
        """The robot disc swept from (x0, y0) to (x1, y1) touches an obstacle or the boundary."""
        r = self.robot_radius if radius is None else float(radius)
        return bool(segment_hits(float(x0), float(y0), float(x1), float(y1), r, self.obstacles, np.array(self.bounds)))

    def at_goal(self, x: float, y: float) -> bool:
        return math.hypot(x - self.goal[0], y - self.goal[1]) < self.goal_tolerance

    # -- shortest path -------------------------------------------------------

    def _cell_of(self, x, y) -> tuple[int, int]:
        return int(math.floor(x / self.cell)), int(math.floor(y / self.cell))

    def _centre(self, ix, iy) -> tuple[float, float]:
        return (ix + 0.5) * self.cell, (iy + 0.5) * self.cell

    def _shortest_paths(self):
        nx, ny = self.shape
        r = ASTAR_INFLATION * self.robot_radius
        free = np.zeros((nx, ny), bool)
        for ix in range(nx):
            for iy in range(ny):
                free[ix, iy] = not self.occupied[ix, iy] and not self.collides_point(*self._centre(ix, iy), radius=r)
        gx, gy = self._cell_of(*self.goal)
        if not (0 <= gx < nx and 0 <= gy < ny) or not free[gx, gy]:
            raise MazeError(f"map {self.name!r}: the goal {self.goal} is within {self.obstacle_radius + r:g} m of an obstacle or off the map")
        dist = np.full((nx, ny), np.inf)
        nxt = np.full((nx, ny), -1, dtype=np.int64)
        dist[gx, gy] = 0.0
        heap = [(0.0, gx, gy)]
        while heap:
            d, ix, iy = heapq.heappop(heap)
            if d > dist[ix, iy]:
                continue
            for ddx in (-1, 0, 1):
                for ddy in (-1, 0, 1):
                    jx, jy = ix + ddx, iy + ddy
                    if (ddx or ddy) and 0 <= jx < nx and 0 <= jy < ny and free[jx, jy]:
                        nd = d + self.cell * math.hypot(ddx, ddy)
                        if nd < dist[jx, jy] - 1e-12 and not self.collides_segment(*self._centre(ix, iy), *self._centre(jx, jy), radius=r):
                            dist[jx, jy] = nd
                            nxt[jx, jy] = ix * ny + iy
                            heapq.heappush(heap, (nd, jx, jy))
        return dist, nxt

    def _entry_cell(self, x, y):
        """The cell under (x, y) if the goal is reachable from it, else the
        nearest such 8-neighbour (RTE's A* start rule); None if there is none."""
        cx, cy = self._cell_of(x, y)
        nx, ny = self.shape
        best = None
        for ddx in (-1, 0, 1):
            for ddy in (-1, 0, 1):
                ix, iy = cx + ddx, cy + ddy
                if 0 <= ix < nx and 0 <= iy < ny and np.isfinite(self.dist[ix, iy]):
                    d = -1.0 if (ddx, ddy) == (0, 0) else math.dist((x, y), self._centre(ix, iy))
                    if best is None or d < best[0]:
                        best = (d, ix, iy)
        return None if best is None else best[1:]

    def waypoints(self, x: float, y: float) -> np.ndarray:
        """Shortest grid path (k, 2) from the cell under (x, y) to the goal, in world coordinates."""
        entry = self._entry_cell(x, y)
        if entry is None:
            return np.zeros((0, 2))
        ny = self.shape[1]
        ix, iy = entry
        path = [self._centre(ix, iy)]
        while self.next_cell[ix, iy] >= 0:
            k = self.next_cell[ix, iy]
            ix, iy = k // ny, k % ny
            path.append(self._centre(ix, iy))
        path[-1] = self.goal
        return np.array(path)

    def distance_to_goal(self, x: float, y: float) -> float:
        """Straight line to the entry cell's centre plus its path length (inf if unreachable)."""
        entry = self._entry_cell(x, y)
        if entry is None:
            return math.inf
        return math.dist((x, y), self._centre(*entry)) + float(self.dist[entry])

    def arrays(self) -> MazeArrays:
        return MazeArrays(
            obstacles=np.ascontiguousarray(self.obstacles, dtype=np.float64),
            obstacle_id=self.obstacle_id,
            max_obstacle_radius=float(self.obstacle_radius),
            bounds=np.array(self.bounds, dtype=np.float64),
            goal=np.array(self.goal, dtype=np.float64),
            cell=float(self.cell),
            dist=self.dist,
            next_cell=self.next_cell,
            robot_radius=float(self.robot_radius),
            goal_tolerance=float(self.goal_tolerance),
        )

    def render(self) -> str:
        """The grid as text (obstacles '*', start 'S', goal 'G'), top row first."""
        nx, ny = self.shape
        rows = [[("*" if self.occupied[ix, iy] else " ") for ix in range(nx)] for iy in range(ny)]
        for ch, (x, y) in (("S", self.start[:2]), ("G", self.goal)):
            ix, iy = self._cell_of(x, y)
            rows[iy][ix] = ch
        return "\n".join("".join(r) for r in reversed(rows))


# -- parsing -------------------------------------------------------------------


def parse_maze(text: str, name: str = "maze", robot_radius: float = ROBOT_RADIUS) -> Maze:
    """Build a :class:`Maze` from map text (format in the module docstring)."""
    header: dict[str, str] = {}
    rows: list[tuple[int, str]] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.rstrip("\r\n")
        if line.lstrip().startswith(";"):
            continue
        if not rows:
            if not line.strip():
                continue
            key, sep, value = line.partition(":")
            if sep and key.strip().isidentifier():
                key = key.strip()
                if key not in HEADER_KEYS:
                    raise MazeError(f"{name}:{lineno}: unknown header key {key!r}; known: {list(HEADER_KEYS)}")
                header[key] = value.split("#", 1)[0].strip()
                continue
        rows.append((lineno, line))
    while rows and not rows[-1][1].strip():
        rows.pop()
    if not rows:
        raise MazeError(f"{name}: no grid lines")

    def number(key, default):
        if key not in header:
            return default
        try:
            return float(header[key])
        except ValueError:
            raise MazeError(f"{name}: header {key!r} must be a number, got {header[key]!r}") from None

    cell = number("cell", 0.5)
    if cell <= 0:
        raise MazeError(f"{name}: cell must be positive, got {cell}")
    obstacle_radius = number("obstacle_radius", cell / 2)
    if not 0 < obstacle_radius <= cell / 2 * math.sqrt(2):
        raise MazeError(f"{name}: obstacle_radius must be in (0, {cell / 2 * math.sqrt(2):.3g}], got {obstacle_radius}")
    heading = number("heading", 0.0)
    name = header.get("name", name)

    n_rows, n_cols = len(rows), max(len(line) for _, line in rows)
    occupied = np.zeros((n_cols, n_rows), bool)
    starts, goals = [], []
    for r, (lineno, line) in enumerate(rows):
        iy = n_rows - 1 - r
        for c, ch in enumerate(line):
            centre = ((c + 0.5) * cell, (iy + 0.5) * cell)
            if ch in OBSTACLE_CHARS:
                occupied[c, iy] = True
            elif ch in FREE_CHARS:
                pass
            elif ch == "S":
                starts.append((*centre, math.radians(heading), lineno, c + 1))
            elif ch in START_HEADINGS:
                starts.append((*centre, math.radians(START_HEADINGS[ch]), lineno, c + 1))
            elif ch == "G":
                goals.append((*centre, lineno, c + 1))
            else:
                raise MazeError(
                    f"{name}:{lineno}:{c + 1}: unknown map character {ch!r}; use '*'/'#' obstacle, ' '/'.' free, "
                    f"'S' or one of '><^v' start, 'G' goal"
                )
    for what, found in (("start ('S' or '><^v')", starts), ("goal ('G')", goals)):
        if len(found) != 1:
            where = ", ".join(f"line {f[-2]} col {f[-1]}" for f in found)
            raise MazeError(f"{name}: the map needs exactly one {what}, found {len(found)}" + (f" ({where})" if where else ""))
    x, y, yaw = starts[0][:3]
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    return Maze(
        occupied=occupied,
        start=(x, y, yaw),
        goal=goals[0][:2],
        cell=cell,
        obstacle_radius=obstacle_radius,
        robot_radius=robot_radius,
        goal_tolerance=cell / 2,
        name=name,
    )


def available_maps() -> list[str]:
    return sorted(p.name[:-4] for p in resources.files("daqd.navigation").joinpath("maps").iterdir() if p.name.endswith(".txt"))


def load_maze(name_or_path: str | Path, robot_radius: float = ROBOT_RADIUS) -> Maze:
    """A shipped map by name (``"default"``, ``"open"``) or a map file by path."""
    s = str(name_or_path)
    if s.endswith(".txt") or "/" in s or Path(s).is_file():
        path = Path(s)
        if not path.is_file():
            raise MazeError(f"map file {s!r} not found")
        return parse_maze(path.read_text(), name=path.stem, robot_radius=robot_radius)
    res = resources.files("daqd.navigation").joinpath("maps").joinpath(f"{s}.txt")
    if not res.is_file():
        raise MazeError(f"unknown map {s!r}; shipped maps: {available_maps()} (or give a path to a .txt map file)")
    return parse_maze(res.read_text(), name=s, robot_radius=robot_radius)
