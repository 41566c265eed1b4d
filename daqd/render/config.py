"""What ``daqd render`` draws and how: the ``render`` section of the workflow config."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from daqd.config import ConfigError, check_bounds, param


@dataclass(frozen=True)
class ReplayConfig:
    """How a navigation trial is replayed: one top view per action."""

    width: int = param(480, ge=64, le=1920, doc="frame width (px)")
    height: int | None = param(None, ge=64, le=1080,
                               doc="frame height (px); null: the maze's aspect, and room for the title")
    # one frame is one action, so the skills' rate (a frame per few control steps) does not apply
    fps: int = param(4, ge=1, le=100, doc="frames, i.e. actions, per second")

    def __post_init__(self):
        check_bounds(self, "render.replay")


@dataclass(frozen=True)
class RenderConfig:
    """How skills are drawn: image size, frame rate, camera, how many skills; and trial replays."""

    width: int = param(320, ge=64, le=1920, doc="frame width (px)")
    height: int = param(240, ge=64, le=1080, doc="frame height (px)")
    fps: int = param(20, ge=1, le=100, doc="frames per second (at most the 100 Hz control rate)")
    camera: Literal["follow", "fixed"] = param(
        "follow", doc="follow: a camera that follows the base; fixed: a top view of the whole path")
    count: int = param(4, ge=1, le=36, doc="skills drawn from a run file: the best, then the farthest-apart "
                                           "descriptors (ignored with explicit indices)")
    replay: ReplayConfig = field(default_factory=ReplayConfig)

    def __post_init__(self):
        check_bounds(self, "render")
        if self.camera not in ("follow", "fixed"):
            raise ConfigError(f"render.camera must be 'follow' or 'fixed', got {self.camera!r}")
