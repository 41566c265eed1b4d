"""Skill sheets: skills of a run file replayed in pybullet (``daqd render RUN.h5``).

A skill is replayed in the same pybullet world as its evaluation (same :class:`SimConfig`,
same settled snapshot), so the picture shows the episode the archive scored; frames come
from pybullet's CPU renderer (``ER_TINY_RENDERER``: no display, no GPU) between physics
substeps. Floor marks (a 0.25 m grid, the omni descriptor's target) are drawn into the
image only where the segmentation mask says "floor", so the robot hides them as a real
mark on the ground would be hidden. Everything is a pure function of the run file and the
options: the same call writes the same frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daqd.render.config import RenderConfig
from daqd.render.files import write_animation
from daqd.repertoires import NOMINAL_WORLD, get_world
from daqd.errors import InputError

#: robot colours (RGBA): a red body the eye (and the tests) can find, dark legs
BODY_RGBA = (0.85, 0.15, 0.1, 1.0)
LEG_RGBA = (0.2, 0.2, 0.25, 1.0)
GRID_STEP = 0.25  # m between floor lines
GRID_RGB = (150, 150, 150)
TARGET_RGB = (30, 90, 220)
CAPTION_H = 13  # px per caption line
FOV = 50.0  # vertical field of view (degrees)


# --- which skills ---------------------------------------------------------------------


def pick_skills(descriptors, fitness, count: int) -> np.ndarray:
    """The best skill (highest fitness, lowest index on ties), then greedy
    farthest-point picks in descriptor space: a few skills spread over the repertoire."""
    d = np.asarray(descriptors, dtype=np.float64)
    f = np.asarray(fitness, dtype=np.float64)
    if len(d) == 0:
        raise InputError("the repertoire is empty: no skill to render")
    count = min(int(count), len(d))
    chosen = [int(np.argmax(f))]
    nearest = np.linalg.norm(d - d[chosen[0]], axis=1)
    while len(chosen) < count:
        nxt = int(np.argmax(nearest))  # argmax: the lowest index among equals
        chosen.append(nxt)
        nearest = np.minimum(nearest, np.linalg.norm(d - d[nxt], axis=1))
    return np.array(chosen, dtype=np.int64)


# --- cameras --------------------------------------------------------------------------


def _matrices(p, config: RenderConfig, target, eye=None, up=(0.0, 0.0, 1.0), distance=0.9):
    aspect = config.width / config.height
    proj = p.computeProjectionMatrixFOV(FOV, aspect, 0.02, 20.0)
    if eye is None:  # the follow camera: behind and to the side, looking down at the base
        view = p.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[float(target[0]), float(target[1]), 0.05], distance=distance,
            yaw=35.0, pitch=-30.0, roll=0.0, upAxisIndex=2)
    else:
        view = p.computeViewMatrix(list(map(float, eye)), list(map(float, target)), list(up))
    return view, proj


def fixed_view(start_xy, end_xy, config: RenderConfig):
    """Eye and target of the top view that holds the start, the end and a margin:
    image right is world +x, image up is world +y."""
    start, end = np.asarray(start_xy, float), np.asarray(end_xy, float)
    centre = (start + end) / 2
    span = np.abs(end - start) + 1.0  # the robot's 0.5 m legspan on both ends, and a margin
    half_v = max(span[1], span[0] * config.height / config.width) / 2
    height = half_v / math.tan(math.radians(FOV / 2))
    return (centre[0], centre[1], height), (centre[0], centre[1], 0.0)


def project(points, view, proj, width, height) -> np.ndarray:
    """World points (N, 3) to pixel coordinates (N, 2) through pybullet's column-major
    view and projection matrices; points behind the camera get NaN."""
    v = np.asarray(view, dtype=np.float64).reshape(4, 4).T
    pr = np.asarray(proj, dtype=np.float64).reshape(4, 4).T
    pts = np.c_[np.asarray(points, dtype=np.float64), np.ones(len(points))]
    clip = pts @ (pr @ v).T
    w = clip[:, 3:4]
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = np.where(w > 1e-9, clip[:, :2] / w, np.nan)
    return np.c_[(ndc[:, 0] + 1) / 2 * width, (1 - ndc[:, 1]) / 2 * height]


# --- drawing --------------------------------------------------------------------------


def _floor_overlay(view, proj, config: RenderConfig, centre, target_xy=None):
    """An RGBA image of the floor marks around ``centre``: grid lines, and a ring at
    the descriptor's target position."""
    from PIL import Image, ImageDraw

    img = Image.new("RGBA", (config.width, config.height), (0, 0, 0, 0))
    draw = ImageDraw.Draw(img)
    cx, cy = (math.floor(c / GRID_STEP) * GRID_STEP for c in centre[:2])
    reach = 3.0
    ticks = np.arange(-reach, reach + 1e-9, GRID_STEP)
    line = np.linspace(-reach, reach, 25)
    for t in ticks:
        for pts in (np.c_[cx + t + 0 * line, cy + line, 0 * line], np.c_[cx + line, cy + t + 0 * line, 0 * line]):
            px = project(pts, view, proj, config.width, config.height)
            px = px[np.all(np.isfinite(px), axis=1)]
            if len(px) > 1:
                draw.line([tuple(q) for q in px], fill=(*GRID_RGB, 255), width=1)
    if target_xy is not None:
        a = np.linspace(0, 2 * np.pi, 33)
        for radius, width in ((0.05, 3), (0.012, 4)):
            ring = np.c_[target_xy[0] + radius * np.cos(a), target_xy[1] + radius * np.sin(a), 0 * a]
            px = project(ring, view, proj, config.width, config.height)
            if np.all(np.isfinite(px)):
                draw.line([tuple(q) for q in px], fill=(*TARGET_RGB, 255), width=width)
    return np.asarray(img)


def _caption(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    draw.rectangle([0, 0, frame.shape[1], CAPTION_H * len(lines)], fill=(255, 255, 255))
    for i, text in enumerate(lines):
        draw.text((3, 1 + CAPTION_H * i), text, fill=(0, 0, 0))
    return np.asarray(img)


def _colour_robot(p, sim) -> None:
    robot, client = sim.bodies["robot"], sim.client
    p.changeVisualShape(robot, -1, rgbaColor=BODY_RGBA, physicsClientId=client)
    for link in range(p.getNumJoints(robot, physicsClientId=client)):
        p.changeVisualShape(robot, link, rgbaColor=LEG_RGBA, physicsClientId=client)


# --- skills ---------------------------------------------------------------------------


def frame_steps(config: RenderConfig, sim_config) -> int:
    """Control steps between frames: the nearest whole number to the asked frame rate
    (the animation's real rate is 1 / (this * control_dt))."""
    return max(1, round(1.0 / (config.fps * sim_config.control_dt)))


@dataclass(frozen=True)
class Skill:
    """What the caption and the target mark say about one skill of a run file."""

    index: int
    genotype: np.ndarray
    descriptor: np.ndarray
    fitness: float
    task: str
    #: where the archive says the skill ends, (x, y) from its start: what a fixed camera frames
    moved: tuple[float, float] = (0.0, 0.0)


def skill_frames(skill: Skill, sim_config=None, config: RenderConfig = RenderConfig(), damage=(),
                 world: str = NOMINAL_WORLD, caption: bool = True):
    """Frames (F, H, W, 3) uint8 of one episode of ``skill``, and the episode's states."""
    from daqd.hexapod.sim import HexapodSim, SimConfig
    from daqd.hexapod.sim import p  # pybullet, imported quietly
    from daqd.navigation.rte import damage_label
    from daqd.tasks import OMNI_HALF_RANGE

    sim_config = sim_config or SimConfig()
    every = frame_steps(config, sim_config)
    perturbation = get_world(world).perturbation()
    frames, seg_masks, views = [], [], []
    with HexapodSim(sim_config, removed_legs=damage, perturbation=perturbation) as sim:
        _colour_robot(p, sim)
        robot, floor, client = sim.bodies["robot"], sim.bodies["floor"], sim.client
        start = sim.settled_position()
        target_xy = None
        if skill.task == "omni":
            target_xy = start[:2] + np.asarray(skill.descriptor[:2]) * 2 * OMNI_HALF_RANGE - OMNI_HALF_RANGE
        fixed = None
        if config.camera == "fixed":
            eye, target = fixed_view(start[:2], start[:2] + np.asarray(skill.moved), config)
            fixed = _matrices(p, config, target, eye=eye, up=(0.0, 1.0, 0.0))
        substeps = [0]

        def grab():
            if fixed is None:
                base = p.getBasePositionAndOrientation(robot, physicsClientId=client)[0]
                view, proj = _matrices(p, config, base)
            else:
                view, proj = fixed
            _, _, rgb, _, seg = p.getCameraImage(config.width, config.height, view, proj,
                                                 renderer=p.ER_TINY_RENDERER, physicsClientId=client)
            frames.append(np.asarray(rgb, dtype=np.uint8).reshape(config.height, config.width, 4)[..., :3])
            seg_masks.append(np.asarray(seg).reshape(config.height, config.width) == floor)
            views.append((view, proj))

        def on_substep():
            substeps[0] += 1
            if substeps[0] % (every * sim_config.substeps) == 0:
                grab()

        sim.restore()
        grab()  # frame 0: the settled robot, where the episode starts
        states, _ = sim.episode(skill.genotype, on_substep=on_substep)
    out = []
    final = states[-1, 3:5]
    # short lines: a sheet's cells may be 160 px wide
    lines = [f"skill {skill.index}, fitness {skill.fitness:.3f}",
             "descriptor (" + ", ".join(f"{v:.2f}" for v in skill.descriptor) + ")",
             f"moved ({final[0]:+.2f}, {final[1]:+.2f}) m"]
    if damage or world != NOMINAL_WORLD:
        lines.append(f"damage: {damage_label(tuple(damage))}, world: {world}")
    overlay = None
    for frame, floor_mask, (view, proj) in zip(frames, seg_masks, views):
        if overlay is None or fixed is None:  # a fixed camera sees the same floor marks throughout
            overlay = _floor_overlay(view, proj, config, view_centre(view), target_xy)
        alpha = (overlay[..., 3:4] / 255.0) * floor_mask[..., None]
        frame = (frame * (1 - alpha) + overlay[..., :3] * alpha).round().astype(np.uint8)
        out.append(_caption(frame, lines) if caption else frame)
    return np.stack(out), states


def view_centre(view) -> np.ndarray:
    """Where a view matrix's camera stands (world x, y, z): the grid is drawn around it."""
    v = np.asarray(view, dtype=np.float64).reshape(4, 4).T
    return -v[:3, :3].T @ v[:3, 3]


def sheet(animations: list[np.ndarray], columns: int | None = None) -> np.ndarray:
    """Tile animations (each (F, H, W, 3), same shape) into one (F, rows*H, cols*W, 3),
    row by row; empty cells are white."""
    if not animations:
        raise ValueError("no animation to tile")
    shape = animations[0].shape
    if any(a.shape != shape for a in animations):
        raise ValueError(f"animations differ in shape: {sorted({a.shape for a in animations})}")
    cols = columns or math.ceil(math.sqrt(len(animations)))
    rows = math.ceil(len(animations) / cols)
    blank = np.full(shape, 255, dtype=np.uint8)
    cells = list(animations) + [blank] * (rows * cols - len(animations))
    return np.concatenate([np.concatenate(cells[r * cols:(r + 1) * cols], axis=2) for r in range(rows)], axis=1)


# --- the command ----------------------------------------------------------------------


def render_skills(path, out, config: RenderConfig = RenderConfig(), indices=None, damage=None,
                  world: str = NOMINAL_WORLD, progress: bool = True) -> dict:
    """Skills of a run file (``RUN.h5[:EVALS]``): one animation, or a sheet of several
    (``indices``, else ``config.count`` by :func:`pick_skills`), at ``config``'s size and
    frame rate. Returns what was drawn (for the log)."""
    from tqdm import tqdm

    from daqd import h5
    from daqd.config import from_dict
    from daqd.hexapod.sim import SimConfig
    from daqd.navigation.rte import parse_damage

    header = h5.read_file(h5.parse_spec(path)[0], datasets=False)
    run = h5.read_run(path)
    sim_config = from_dict(SimConfig, header.config.get("sim") or {}, "sim")
    legs = parse_damage(damage)
    if indices is None:
        indices = pick_skills(run.descriptors, run.fitness, config.count)
    bad = [i for i in indices if not 0 <= i < len(run.genotypes)]
    if bad:
        raise InputError(f"{path}: skill indices {bad} out of range: the repertoire has {len(run.genotypes)} skills")
    animations = []
    for i in tqdm(indices, desc="render", unit="skill", disable=not progress, leave=False):
        skill = Skill(int(i), run.genotypes[i], run.descriptors[i], float(run.fitness[i]), run.task,
                      tuple(run.outcome[i, :2]))
        animations.append(skill_frames(skill, sim_config, config, legs, world)[0])
    frames = animations[0] if len(animations) == 1 else sheet(animations)
    write_animation(frames, out, fps=1.0 / (frame_steps(config, sim_config) * sim_config.control_dt))
    return {"kind": "skills", "indices": [int(i) for i in indices], "frames": len(frames)}
