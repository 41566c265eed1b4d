"""The only module that reads or writes HDF5.

Every file carries root attributes ``format`` (``daqd.run``, ``daqd.dynamics_model``,
``daqd.transfer``, ``daqd.navigation_trial``, ``daqd.checkpoint``), ``format_version``,
``daqd_version``, ``config_json`` and ``seed``. Readers check format and version
and fail with a message naming the file.

Files are pure functions of (code, config, seed): no timestamps are stored
(``track_times=False`` on every object), nothing host-dependent, attributes in a
fixed order. A re-run that changes nothing therefore writes identical bytes.
Files are built in memory, then written to a temporary name beside the target,
flushed to disk and moved into place with ``os.replace`` (``daqd.atomic``), so an
interrupted or failed write (a full disk) never leaves a half file under the real
name and never destroys the previous one.

One exception: the episode store of an incremental checkpoint (:class:`RowFile`,
used by ``daqd.checkpoint``) is created once, with preallocated contiguous datasets
(still without timestamps), then written row by row in place, outside the HDF5
library. It is never trusted alone: the checkpoint's atomically replaced main file
says how many of its rows are committed, and their digests. Its creation, too, is
HDF5 writing into memory (only what it writes: the metadata, a few KB, whatever the
capacity) and Python writing the disk, atomically.
"""

from __future__ import annotations

import errno
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from daqd import __version__, atomic
from daqd.errors import DaqdError

FORMAT_VERSIONS = {
    # 2: random streams spawned from SeedSequence(seed); /predictions; metrics column `source`
    # 3: /curve (the repertoire after every real evaluation); snapshots taken inside a batch
    #    instead of cutting it (a run with snapshots is the run without them)
    "daqd.run": 3,
    # 2: weights initialised from the run's own torch stream
    # 3: states with body-frame base velocities (DART's); the config's state and disagreement
    "daqd.dynamics_model": 3,
    # M-QD's direct model (genotype -> fitness, descriptor), for the model check
    "daqd.direct_model": 1,
    "daqd.transfer": 1,
    "daqd.navigation_trial": 1,
    # 3: incremental: a main file (the state without the replay ring) + an episode store (RowFile)
    # 4: the state as datasets and a typed spec with a checksum, no pickle
    "daqd.checkpoint": 4,
}

#: the formats of a run's model file (``discover --model-out``: a DA-QD's dynamics model,
#: M-QD's direct model)
MODEL_FORMATS = ("daqd.dynamics_model", "daqd.direct_model")


#: what an older version lacks, for the refusal (the file is rerun, not converted: a
#: version-2 run with snapshots cut its batches there, so it is another run)
OLDER_VERSIONS = {
    ("daqd.run", 2): "it has no per-evaluation /curve and its snapshots cut their batches; "
                     "rerun the discovery stage that wrote it",
    ("daqd.dynamics_model", 2): "it was learnt on states with world-frame base velocities; "
                                "rerun the DA-QD stage that wrote it",
}


class FormatError(DaqdError, ValueError):
    """A file is not HDF5, not a daqd file, or of another format or version."""


def _gcpl():
    # Group creation property list without timestamps (h5py tracks times on
    # groups by default, which would make every file unique).
    plist = h5py.h5p.create(h5py.h5p.GROUP_CREATE)
    plist.set_obj_track_times(False)
    return plist


def _create_group(parent: h5py.Group, name: str) -> h5py.Group:
    gid = h5py.h5g.create(parent.id, name.encode(), gcpl=_gcpl())
    return h5py.Group(gid)


def _encode_attr(value):
    if isinstance(value, (dict, list, tuple)) and not isinstance(value, np.ndarray):
        return json.dumps(value, sort_keys=True)
    if value is None:
        return "null"
    return value


def _write_tree(group: h5py.Group, tree: dict, compress: bool = True):
    for key in sorted(tree):
        value = tree[key]
        if isinstance(value, dict):
            _write_tree(_create_group(group, key), value, compress)
        else:
            arr = np.asarray(value)
            if arr.dtype.kind == "U":
                arr = arr.astype(h5py.string_dtype())
            kwargs = {}
            # Compress large float arrays; gzip output is deterministic for a
            # given library version and level.
            if compress and arr.size >= 4096 and arr.dtype.kind in "fiu":
                kwargs = dict(compression="gzip", compression_opts=4, shuffle=True, chunks=True)
            group.create_dataset(key, data=arr, track_times=False, **kwargs)


def _write_root_attrs(f: h5py.File, fmt: str, attrs: dict | None, config: dict | None, seed: int | None):
    """The root attributes every daqd file carries, then the caller's, in a fixed order."""
    root = {
        "format": fmt,
        "format_version": FORMAT_VERSIONS[fmt],
        "daqd_version": __version__,
        "config_json": json.dumps(config or {}, sort_keys=True),
        "seed": -1 if seed is None else int(seed),
    }
    for key, value in {**root, **(attrs or {})}.items():
        f.attrs[key] = _encode_attr(value)


def write_file(
    path,
    fmt: str,
    arrays: dict,
    *,
    attrs: dict | None = None,
    config: dict | None = None,
    seed: int | None = None,
    compress: bool = True,
) -> Path:
    """Write a daqd file atomically, byte-identical for identical inputs.

    Args:
        path: The target; replaced only once the whole file is on disk.
        fmt: One of :data:`FORMAT_VERSIONS` (its version is written with it).
        arrays: A nested dict: dicts become groups, everything else a dataset.
        attrs: Extra root attributes (dicts and lists as JSON strings).
        config: The config, stored as the ``config_json`` attribute.
        seed: The run's seed, stored as the ``seed`` attribute.
        compress: False skips gzip (a checkpoint trades bytes for seconds).

    Returns:
        The path written.

    Raises:
        ValueError: ``fmt`` is no daqd format (a bug, not bad input).
        OSError: The file cannot be written (``daqd.atomic`` names the path).
    """
    if fmt not in FORMAT_VERSIONS:
        raise ValueError(f"unknown daqd format {fmt!r}")
    image = _file_image(fmt, arrays, attrs, config, seed, compress)
    return atomic.write_bytes(path, image)


def _file_image(fmt: str, arrays: dict, attrs, config, seed, compress: bool) -> bytes:
    """The bytes of the file, built in memory (HDF5's core driver): the disk is then
    written by Python alone, where a full disk is an ordinary OSError (HDF5 writing
    to a full disk fails in its close, where h5py ignores the error and leaves a
    truncated file, or crashes). The bytes are those HDF5 writes to a file."""
    with h5py.File(f"daqd-{os.getpid()}-image.h5", "w", driver="core", backing_store=False,
                   libver=("earliest", "v110"), track_order=False) as f:
        _write_root_attrs(f, fmt, attrs, config, seed)
        _write_tree(f, arrays, compress)
        f.flush()
        return f.id.get_file_image()


class RowFile:
    """An HDF5 file of fixed-capacity row datasets written in place, row by row.

    ``RowFile.create`` makes it once: each dataset ``(capacity, *row_shape)``,
    contiguous, its space allocated at creation and never filled (a sparse file:
    only written rows take disk space), no timestamps, root attributes as
    :func:`write_file`'s; HDF5 builds it in memory and Python writes it, atomically
    (a full disk: an ``OSError`` naming the file, nothing left behind). After that
    the HDF5 library never writes to it:
    rows are written with positioned writes (``os.pwrite``) at the datasets'
    offsets, so an interrupted write can only leave undefined the bytes of the rows
    it was writing, never the file's structure nor other rows. Nothing says which
    rows are valid: the caller records that elsewhere, atomically (``daqd.checkpoint``).
    The file stays an ordinary HDF5 file (h5py, h5dump read it).
    """

    def __init__(self, path, fmt: str, writable: bool = False):
        self.path = Path(path)
        with open_check(self.path, fmt) as f:
            self.attrs = {k: _decode_attr(v) for k, v in f.attrs.items()}
            self.layout = {}
            f.visititems(lambda name, item: self._describe(name, item))
        self._fd = os.open(self.path, os.O_RDWR if writable else os.O_RDONLY)

    def _describe(self, name, item):
        if isinstance(item, h5py.Dataset):
            offset = item.id.get_offset()
            if item.chunks is not None or offset is None or item.shape == ():
                raise FormatError(f"{self.path}:/{name} is not a contiguous, allocated row dataset")
            self.layout[name] = (int(offset), item.shape, item.dtype)

    @classmethod
    def create(cls, path, fmt: str, datasets: dict, capacity: int, *, attrs: dict | None = None,
               config: dict | None = None, seed: int | None = None) -> "RowFile":
        """A new file (replacing ``path``) with ``datasets`` = {name: (row_shape, dtype)},
        ``capacity`` rows each, open for writing."""
        if fmt not in FORMAT_VERSIONS:
            raise ValueError(f"unknown daqd format {fmt!r}")
        path = Path(path)
        image = _SparseImage()
        with h5py.File(image, "w", libver=("earliest", "v110"), track_order=False) as f:
            _write_root_attrs(f, fmt, attrs, config, seed)
            for name in sorted(datasets):
                row_shape, dtype = datasets[name]
                dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
                dcpl.set_layout(h5py.h5d.CONTIGUOUS)
                dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
                dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)
                dcpl.set_obj_track_times(False)
                parent = f
                for part in name.split("/")[:-1]:
                    parent = parent[part] if part in parent else _create_group(parent, part)
                space = h5py.h5s.create_simple((int(capacity), *row_shape))
                h5py.h5d.create(parent.id, name.split("/")[-1].encode(), h5py.h5t.py_create(np.dtype(dtype)),
                                space, dcpl=dcpl)
        image.write_to(path)
        return cls(path, fmt, writable=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def capacity(self, name: str) -> int:
        return self.layout[name][1][0]

    def _span(self, name: str, start: int, stop: int):
        if name not in self.layout:
            raise FormatError(f"{self.path}: no row dataset /{name}")
        offset, shape, dtype = self.layout[name]
        if not 0 <= start <= stop <= shape[0]:
            raise ValueError(f"{self.path}:/{name} holds {shape[0]} rows, not rows {start}:{stop}")
        row_bytes = int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize
        return offset + start * row_bytes, (stop - start) * row_bytes, shape, dtype

    def write_rows(self, name: str, start: int, rows) -> None:
        """Write ``rows`` (of the dataset's row shape and dtype) at rows ``start``...

        Raises:
            FormatError: No such row dataset.
            ValueError: The rows overrun the capacity or differ in shape or dtype.
            OSError: The write failed (a full disk), naming the file.
        """
        rows = np.asarray(rows)
        offset, size, shape, dtype = self._span(name, start, start + len(rows))
        if rows.shape[1:] != shape[1:] or rows.dtype != dtype:
            raise ValueError(f"{self.path}:/{name} holds {dtype} rows {shape[1:]}, "
                             f"not {rows.dtype} rows {rows.shape[1:]}")
        view = memoryview(np.ascontiguousarray(rows)).cast("B")
        done = 0
        try:
            while done < size:
                done += os.pwrite(self._fd, view[done:], offset + done)
        except OSError as e:  # a full disk: say which file, as every other write does
            raise atomic.cannot_write(e, self.path) from e

    def read_rows(self, name: str, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` of dataset ``name``, whether or not they were written
        (the caller knows which are committed).

        Returns:
            An array ``(stop - start, *row_shape)`` of the dataset's dtype.

        Raises:
            FormatError: No such row dataset, or the file ends within the rows.
            ValueError: ``start:stop`` is outside the capacity (a caller's bug).
        """
        offset, size, shape, dtype = self._span(name, start, stop)
        out = bytearray(size)
        view, done = memoryview(out), 0
        while done < size:
            got = os.preadv(self._fd, [view[done:]], offset + done)
            if got == 0:
                raise FormatError(f"{self.path}: truncated within /{name}")
            done += got
        return np.frombuffer(out, dtype).reshape(stop - start, *shape[1:])


class _SparseImage(io.RawIOBase):
    """A file object (h5py's ``fileobj`` driver) that keeps what HDF5 writes, in
    order, and the size it gives the file, never the space it allocates but does not
    write: a row file's image is its metadata, a few KB, at any capacity. HDF5
    creating the file on disk itself could crash on a full disk; :meth:`write_to`
    writes it with Python, where a full disk is an ordinary ``OSError``."""

    def __init__(self):
        super().__init__()
        self._writes: list[tuple[int, bytes]] = []
        self._pos = self._size = 0

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self._pos, os.SEEK_END: self._size}[whence]
        self._pos = base + offset
        return self._pos

    def tell(self) -> int:
        return self._pos

    def write(self, data) -> int:
        data = bytes(data)
        self._writes.append((self._pos, data))
        self._pos += len(data)
        self._size = max(self._size, self._pos)
        return len(data)

    def readinto(self, buffer) -> int:
        view = memoryview(buffer).cast("B")
        n = max(0, min(len(view), self._size - self._pos))
        view[:n] = bytes(n)
        for offset, data in self._writes:  # in order: a later write wins
            lo, hi = max(offset, self._pos), min(offset + len(data), self._pos + n)
            if lo < hi:
                view[lo - self._pos : hi - self._pos] = data[lo - offset : hi - offset]
        self._pos += n
        return n

    def truncate(self, size=None) -> int:
        self._size = self._pos if size is None else int(size)
        self._writes = [(o, d[: max(0, self._size - o)]) for o, d in self._writes if o < self._size]
        return self._size

    def flush(self) -> None:
        pass

    def write_to(self, path: Path) -> None:
        """The file, atomically: sized (unwritten space stays a hole), then the writes."""
        with atomic.replacing(path) as tmp:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            try:
                os.ftruncate(fd, self._size)
                for offset, data in self._writes:
                    done = 0
                    while done < len(data):
                        done += os.pwrite(fd, data[done:], offset + done)
            finally:
                os.close(fd)


def _read_tree(group: h5py.Group) -> dict:
    out = {}
    for key, item in group.items():
        if isinstance(item, h5py.Group):
            out[key] = _read_tree(item)
        else:
            value = item[()]
            if isinstance(value, bytes):
                value = value.decode()
            elif isinstance(value, np.ndarray) and value.dtype.kind == "O":
                value = np.array([v.decode() if isinstance(v, bytes) else v for v in value.ravel()]).reshape(value.shape)
            out[key] = value
    return out


def _decode_attr(value):
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, np.generic):
        value = value.item()
    return value


@dataclass
class H5Contents:
    """A daqd file as :func:`read_file` returns it: the root attributes, the config
    decoded from ``config_json`` ({} if none), the seed (-1 if none) and the datasets."""

    path: Path
    format: str
    attrs: dict
    config: dict
    seed: int
    data: dict = field(repr=False)


def open_check(path, expected: str | tuple[str, ...] | None = None) -> h5py.File:
    """Open ``path`` read-only after checking it is a daqd file of ``expected`` format.

    Args:
        path: The file.
        expected: The format (or formats) accepted; None accepts any daqd format.

    Returns:
        The open ``h5py.File``; the caller closes it.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        FormatError: It is not HDF5, not a daqd file, of another format than
            ``expected``, or of another format version than this daqd reads.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(errno.ENOENT, "no such file", str(path))
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise FormatError(f"{path}: not an HDF5 file ({e})") from None
    fmt = _decode_attr(f.attrs.get("format"))
    version = _decode_attr(f.attrs.get("format_version"))
    if fmt not in FORMAT_VERSIONS:
        f.close()
        raise FormatError(f"{path}: not a daqd file (format attribute {fmt!r})")
    if isinstance(expected, str):
        expected = (expected,)
    if expected is not None and fmt not in expected:
        f.close()
        raise FormatError(f"{path}: is a {fmt!r} file, expected {' or '.join(map(repr, expected))}")
    if not isinstance(version, int) or isinstance(version, bool):
        f.close()
        raise FormatError(
            f"{path}: {fmt} format_version attribute is {type(version).__name__} {version!r}, "
            f"not an integer (this daqd reads version {FORMAT_VERSIONS[fmt]})"
        )
    if version != FORMAT_VERSIONS[fmt]:
        f.close()
        hint = OLDER_VERSIONS.get((fmt, version))
        raise FormatError(
            f"{path}: {fmt} format version {version}, this daqd reads version {FORMAT_VERSIONS[fmt]}"
            + (f" ({hint})" if hint else "")
        )
    return f


def read_file(path, expected: str | tuple[str, ...] | None = None, datasets: bool = True) -> H5Contents:
    """A daqd file's attributes, config and datasets.

    Args:
        path: The file.
        expected: The format (or formats) accepted; None accepts any daqd format.
        datasets: False reads the header alone (attributes and config).

    Returns:
        :class:`H5Contents`: ``data`` is the nested dict of datasets (strings decoded).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        FormatError: As :func:`open_check`.
    """
    with open_check(path, expected) as f:
        attrs = {k: _decode_attr(v) for k, v in f.attrs.items()}
        data = _read_tree(f) if datasets else {}
    return H5Contents(
        path=Path(path),
        format=attrs["format"],
        attrs=attrs,
        config=json.loads(attrs.get("config_json", "{}")),
        seed=int(attrs.get("seed", -1)),
        data=data,
    )


def attr_json(attrs: dict, key: str, default: Any = None):
    """Root attribute ``key`` decoded from JSON (as :func:`write_file` stores dicts
    and lists); a non-string value as it is; ``default`` when absent."""
    value = attrs.get(key)
    if value is None:
        return default
    return json.loads(value) if isinstance(value, str) else value


# --- run files ------------------------------------------------------------------


@dataclass
class RunData:
    """One repertoire: the final archive of a run, or one of its snapshots."""

    path: Path
    task: str
    algo: str
    n_evals: int
    genotypes: np.ndarray
    descriptors: np.ndarray
    fitness: np.ndarray
    #: each skill's final (x, y, yaw) from the discovery simulator
    outcome: np.ndarray
    disagreement: np.ndarray
    config: dict
    seed: int
    metrics: dict = field(repr=False, default_factory=dict)
    #: the repertoire after every real evaluation (``/curve``: n_evals, size, qd_score, ...)
    curve: dict = field(repr=False, default_factory=dict)
    snapshots: tuple[int, ...] = ()


def parse_spec(spec) -> tuple[Path, int | None]:
    """Split a repertoire spec: ``"run.h5:50000"`` -> (run.h5, 50000); a plain path
    -> (path, None). Only an all-digit tail is a snapshot, so other colons stay in
    the path."""
    spec = str(spec)
    head, sep, tail = spec.rpartition(":")
    if sep and tail.isdigit():
        return Path(head), int(tail)
    return Path(spec), None


def read_run(path, snapshot: int | None = None) -> RunData:
    """Read the final archive of a run file, or one of its snapshots.

    Args:
        path: A ``daqd.run`` file, or ``FILE:SNAPSHOT`` (see :func:`parse_spec`).
        snapshot: The snapshot's evaluation count; overrides one in ``path``.
            None (and none in ``path``): the final archive.

    Returns:
        :class:`RunData` of that repertoire, with the run's metrics and curve.

    Raises:
        FileNotFoundError: The file does not exist.
        FormatError: It is no ``daqd.run`` file of this version, lacks the archive,
            metrics or their columns, or has no snapshot at ``snapshot``.
    """
    path, spec_snapshot = parse_spec(path)
    snapshot = snapshot if snapshot is not None else spec_snapshot
    content = read_file(path, "daqd.run")
    data, attrs = content.data, content.attrs
    missing = [g for g in ("archive", "metrics") if g not in data] + [a for a in ("task", "algo", "n_evals") if a not in attrs]
    if missing:
        raise FormatError(f"{path}: daqd.run file without {', '.join(missing)} (truncated or not written by daqd?)")
    lacking = [k for k in ("genotypes", "descriptors", "fitness", "outcome", "disagreement") if k not in data["archive"]]
    if lacking:
        raise FormatError(f"{path}: /archive lacks {lacking}")
    snapshots = tuple(sorted(int(k.split("_")[1]) for k in data.get("snapshots", {})))
    if snapshot is None:
        archive, n_evals = data["archive"], int(attrs["n_evals"])
    else:
        key = f"eval_{snapshot}"
        if key not in data.get("snapshots", {}):
            raise FormatError(f"{path}: no snapshot at {snapshot} evaluations; it has {list(snapshots)}")
        archive, n_evals = data["snapshots"][key], snapshot
    return RunData(
        path=path,
        task=attrs["task"],
        algo=attrs["algo"],
        n_evals=n_evals,
        genotypes=archive["genotypes"],
        descriptors=archive["descriptors"],
        fitness=archive["fitness"],
        outcome=archive["outcome"],
        disagreement=archive["disagreement"],
        config=content.config,
        seed=content.seed,
        metrics=data.get("metrics", {}),
        curve=data.get("curve", {}),
        snapshots=snapshots,
    )
