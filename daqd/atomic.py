"""Atomic file writes: every file daqd writes appears under its name whole, or not at all.

A writer writes to a temporary name beside the target (``.NAME.PID.tmp``, in the same
directory so that the rename cannot cross file systems), the temporary is flushed to
disk (``fsync``), then moved onto the target (``os.replace``, atomic on POSIX) and the
directory entry flushed. A failure at any step (a full disk, an I/O error, a read-only
file system, or the writer's own error) removes the temporary and leaves the previous
file, if any, as it was; an ``OSError`` is raised again naming the target, so that the
command's one-line error says which file could not be written.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


def temporary(path: Path, suffix: str = "") -> Path:
    """The temporary name of ``path`` for this process (``daqd.checkpoint`` removes
    those of processes that died); ``suffix`` for writers that pick the format from
    the name (ffmpeg)."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp{suffix}")


def cannot_write(e: OSError, path) -> OSError:
    """``e`` as an error naming ``path`` (the target, not a temporary or a library's
    internals), of the same errno class (ENOSPC, EIO, EROFS...)."""
    reason = e.strerror or str(e) or type(e).__name__
    return OSError(e.errno, f"cannot write the file: {reason}", str(path))


@contextlib.contextmanager
def replacing(path, suffix: str = ""):
    """Yield a temporary path to write ``path``'s new content to; when the block ends
    without error, flush it to disk and move it onto ``path`` (its parent directories
    created first). On any error the temporary is removed; an ``OSError`` is raised
    again as :func:`cannot_write`."""
    path = Path(path)
    tmp = temporary(path, suffix)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
        _fsync_directory(path.parent)
    except OSError as e:
        raise cannot_write(e, path) from e
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_directory(directory: Path) -> None:
    # makes the rename durable; some file systems cannot fsync a directory (EINVAL),
    # and the file itself is already on disk: not worth failing the write for
    with contextlib.suppress(OSError):
        _fsync(directory)


def write_bytes(path, data: bytes) -> Path:
    with replacing(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path, text: str) -> Path:
    with replacing(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_csv(frame, path, **kwargs) -> Path:
    """A pandas DataFrame as CSV (``kwargs`` for ``DataFrame.to_csv``)."""
    with replacing(path) as tmp:
        frame.to_csv(tmp, **kwargs)
    return Path(path)


def copy_file(source, path) -> Path:
    import shutil

    with replacing(path) as tmp:
        shutil.copyfile(source, tmp)
    return Path(path)
