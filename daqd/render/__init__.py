"""Animations (``daqd render``): skill sheets and trial replays.

Two renderers behind one command: :mod:`daqd.render.skills` replays skills of a run file
in pybullet, :mod:`daqd.render.replays` draws a navigation trial from its trial file with
matplotlib. Both take a :class:`RenderConfig` (the workflow's ``render`` section): the
skills its size and frame rate, the replays its ``replay`` section's. Frames are written
by :mod:`daqd.render.files`.
"""

from __future__ import annotations

from dataclasses import replace

from daqd.render.config import RenderConfig, ReplayConfig
from daqd.repertoires import NOMINAL_WORLD
from daqd.errors import InputError

__all__ = ["RenderConfig", "ReplayConfig", "render"]


def render(path, out, config: RenderConfig = RenderConfig(), indices=None, damage=None, world: str = NOMINAL_WORLD,
           repertoire=None, progress: bool = True, size: tuple[int, int] | None = None,
           fps: int | None = None) -> dict:
    """``daqd render``: a run file (``RUN.h5[:EVALS]``) gives an animation of chosen
    skills (one, or a sheet of several); a trial file gives its navigation replay.
    ``size`` (width, height) and ``fps`` override those of whichever the file gives.
    Returns what was drawn (for the log)."""
    from daqd import h5
    from daqd.render.files import check_animation_path
    from daqd.render.replays import render_replay
    from daqd.render.skills import render_skills

    check_animation_path(out)
    file_path, _ = h5.parse_spec(path)
    fmt = h5.read_file(file_path, datasets=False).format
    options = {**({"width": size[0], "height": size[1]} if size is not None else {}),
               **({"fps": fps} if fps is not None else {})}
    if fmt == "daqd.navigation_trial":
        if indices is not None or damage is not None or world != NOMINAL_WORLD:
            raise InputError(f"{file_path} is a navigation trial: --index, --damage and --world apply to run files")
        return render_replay(file_path, out, replace(config, replay=replace(config.replay, **options)), repertoire)
    if fmt != "daqd.run":
        raise h5.FormatError(f"{file_path}: a {fmt} file; daqd render draws run files and navigation trials")
    if repertoire is not None:
        raise InputError("--repertoire goes with a navigation trial file, not with a run file")
    return render_skills(path, out, replace(config, **options), indices, damage, world, progress)
