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
    """``daqd render``: the animation a file calls for, by its format.

    Args:
        path: A run file (``RUN.h5[:EVALS]``): an animation of chosen skills (one, or
            a sheet of several); or a navigation trial file: its replay.
        out: The animation (its suffix picks the format: ``daqd.render.files.FORMATS``).
        config: Camera, size and frame rate (``replay`` for a trial's replay).
        indices: Run files only: the skills to draw; None picks them.
        damage: Run files only: legs removed while the skills are replayed.
        world: Run files only: the world the skills are replayed in.
        repertoire: Trial files only: the repertoire the trial walked with, to
            draw its GP's predictions.
        progress: Show a progress bar (skills).
        size: ``(width, height)`` overriding the config's, for either renderer.
        fps: Frames per second overriding the config's, for either renderer.

    Returns:
        What was drawn (for the log).

    Raises:
        InputError: An unknown animation format, an option of the other kind of
            file, an empty repertoire, skill indices out of range, a repertoire
            that is not the trial's, or MP4 without imageio-ffmpeg.
        FormatError: ``path`` is no daqd file, or one of another format.
        FileNotFoundError: ``path`` does not exist.
    """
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
