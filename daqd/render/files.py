"""Animation files: frames (F, H, W, 3) uint8 to a GIF or an MP4, written atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from daqd import atomic
from daqd.errors import InputError

FORMATS = (".gif", ".mp4")


def check_animation_path(out) -> Path:
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise InputError(f"{out}: unknown animation format {out.suffix!r}; use one of {', '.join(FORMATS)}")
    return out


def write_animation(frames: np.ndarray, out, fps: float) -> Path:
    """Write (F, H, W, 3) uint8 frames as a GIF (Pillow) or an MP4 (imageio-ffmpeg, if
    installed), atomically (``daqd.atomic``): a failure leaves no partial file behind."""
    out = check_animation_path(out)
    suffix = out.suffix.lower()
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or len(frames) == 0:
        raise ValueError(f"frames must be (F, H, W, 3) uint8 with F >= 1, got {frames.shape} {frames.dtype}")
    # the temporary keeps the suffix: Pillow and ffmpeg pick the format from the name
    with atomic.replacing(out, suffix) as tmp:
        if suffix == ".gif":
            from PIL import Image

            images = [Image.fromarray(f) for f in frames]
            # GIF durations are whole centiseconds
            duration = max(20, int(round(100.0 / fps)) * 10)
            images[0].save(tmp, save_all=True, append_images=images[1:], duration=duration, loop=0, optimize=False)
        else:
            try:
                import imageio_ffmpeg
            except ImportError:
                raise InputError(f"{out}: MP4 needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                                 "or write a .gif") from None
            h, w = frames.shape[1:3]
            # H.264 wants even sizes
            frames = frames[:, : h - h % 2, : w - w % 2]
            writer = imageio_ffmpeg.write_frames(str(tmp), (frames.shape[2], frames.shape[1]), fps=fps,
                                                 macro_block_size=1, ffmpeg_log_level="error")
            writer.send(None)
            for f in frames:
                writer.send(np.ascontiguousarray(f))
            writer.close()
    return out


def read_gif(path) -> np.ndarray:
    """Frames (F, H, W, 3) uint8 of a GIF (tests, and a reader's own checks)."""
    from PIL import Image, ImageSequence

    with Image.open(path) as img:
        return np.stack([np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(img)])
