"""Comparing files in tests: byte for byte, and where two HDF5 files differ."""

from __future__ import annotations

import hashlib
from pathlib import Path

import h5py
import numpy as np


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def h5_differences(a, b) -> list[str]:
    """Datasets and root attributes (by path; attributes as ``@name``) where two HDF5
    files differ: what a failed byte-identity check reports, so that a rare mismatch
    says where it lies."""

    def flat(path):
        out = {}
        with h5py.File(path, "r") as f:
            out.update({f"@{k}": str(v) for k, v in f.attrs.items()})
            f.visititems(lambda name, obj: out.__setitem__(name, np.asarray(obj[()]).tobytes())
                         if isinstance(obj, h5py.Dataset) else None)
        return out

    x, y = flat(a), flat(b)
    return sorted(k for k in set(x) | set(y) if x.get(k) != y.get(k))
