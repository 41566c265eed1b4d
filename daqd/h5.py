"""The only module that reads or writes HDF5.

Every file carries root attributes ``format`` (``daqd.run``, ``daqd.dynamics_model``,
``daqd.transfer``, ``daqd.navigation_trial``, ``daqd.checkpoint``), ``format_version``,
``daqd_version``, ``config_json`` and ``seed``. Readers check format and version
and fail with a message naming the file.

Files are pure functions of (code, config, seed): no timestamps are stored
(``track_times=False`` on every object), nothing host-dependent, attributes in a
fixed order. A re-run that changes nothing therefore writes identical bytes.
Writes go to a temporary name beside the target and are moved into place with
``os.replace``, so an interrupted write never leaves a half file under the real
name and never destroys the previous one.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from daqd import __version__

FORMAT_VERSIONS = {
    # 2: random streams spawned from SeedSequence(seed); /predictions; metrics column `source`
    "daqd.run": 2,
    # 2: weights initialised from the run's own torch stream
    "daqd.dynamics_model": 2,
    "daqd.transfer": 1,
    "daqd.navigation_trial": 1,
    "daqd.checkpoint": 2,
}


class FormatError(ValueError):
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


def _write_tree(group: h5py.Group, tree: dict):
    for key in sorted(tree):
        value = tree[key]
        if isinstance(value, dict):
            _write_tree(_create_group(group, key), value)
        else:
            arr = np.asarray(value)
            if arr.dtype.kind == "U":
                arr = arr.astype(h5py.string_dtype())
            kwargs = {}
            # Compress large float arrays; gzip output is deterministic for a
            # given library version and level.
            if arr.size >= 4096 and arr.dtype.kind in "fiu":
                kwargs = dict(compression="gzip", compression_opts=4, shuffle=True, chunks=True)
            group.create_dataset(key, data=arr, track_times=False, **kwargs)


def write_file(
    path,
    fmt: str,
    arrays: dict,
    *,
    attrs: dict | None = None,
    config: dict | None = None,
    seed: int | None = None,
) -> Path:
    """Write an HDF5 file atomically.

    ``arrays`` is a nested dict: dicts become groups, everything else a dataset.
    ``attrs`` become root attributes (dicts and lists as JSON strings).
    """
    if fmt not in FORMAT_VERSIONS:
        raise ValueError(f"unknown daqd format {fmt!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with h5py.File(tmp, "w", libver=("earliest", "v110"), track_order=False) as f:
            root = {
                "format": fmt,
                "format_version": FORMAT_VERSIONS[fmt],
                "daqd_version": __version__,
                "config_json": json.dumps(config or {}, sort_keys=True),
                "seed": -1 if seed is None else int(seed),
            }
            for key, value in {**root, **(attrs or {})}.items():
                f.attrs[key] = _encode_attr(value)
            _write_tree(f, arrays)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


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
    path: Path
    format: str
    attrs: dict
    config: dict
    seed: int
    data: dict = field(repr=False)


def open_check(path, expected: str | tuple[str, ...] | None = None) -> h5py.File:
    """Open ``path`` read-only after checking it is a daqd file of ``expected`` format."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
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
    if version != FORMAT_VERSIONS[fmt]:
        f.close()
        raise FormatError(
            f"{path}: {fmt} format version {version}, this daqd reads version {FORMAT_VERSIONS[fmt]}"
        )
    return f


def read_file(path, expected: str | tuple[str, ...] | None = None) -> H5Contents:
    with open_check(path, expected) as f:
        attrs = {k: _decode_attr(v) for k, v in f.attrs.items()}
        data = _read_tree(f)
    return H5Contents(
        path=Path(path),
        format=attrs["format"],
        attrs=attrs,
        config=json.loads(attrs.get("config_json", "{}")),
        seed=int(attrs.get("seed", -1)),
        data=data,
    )


def attr_json(attrs: dict, key: str, default: Any = None):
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
    snapshots: tuple[int, ...] = ()


def _parse_spec(spec) -> tuple[Path, int | None]:
    """``"run.h5:50000"`` -> (run.h5, 50000); a plain path -> (path, None)."""
    spec = str(spec)
    head, sep, tail = spec.rpartition(":")
    if sep and tail.isdigit():
        return Path(head), int(tail)
    return Path(spec), None


def read_run(path, snapshot: int | None = None) -> RunData:
    """Read the final archive of a run file, or the snapshot at ``snapshot``
    evaluations. ``path`` may also be ``FILE:SNAPSHOT``."""
    path, spec_snapshot = _parse_spec(path)
    snapshot = snapshot if snapshot is not None else spec_snapshot
    content = read_file(path, "daqd.run")
    data, attrs = content.data, content.attrs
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
        snapshots=snapshots,
    )
