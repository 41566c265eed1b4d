"""Checkpoints of a discovery run: incremental, and keyed on the arguments and the code.

A checkpoint of run file ``OUT`` is two files beside it, both format ``daqd.checkpoint``:

``OUT.stem + ".ckpt.h5"`` (the *main file*)
    the run's state without the replay ring: archive, counters, random streams,
    metrics, snapshots, predictions, the emitter's state, model and optimiser
    weights, surrogate counters (the surrogate's ``episode_buffer`` taken *by
    reference*: its counters only), the model snapshots taken so far (for
    ``--model-out``), and which rows of the store are committed, with the SHA-256
    of each batch's row checksums and the transitions the ring held. No pickle: the state
    is stored as data (:func:`encode_state`), every array a dataset under
    ``/state`` at its path in the state (``/state/run/archive/fitness``), and
    ``/state_spec``, a JSON description of every node (type; the value of each
    scalar; dtype and shape of each array; the order of containers' items), so
    loading can build nothing but None, bool, int, float, str, numpy values,
    tensors, lists, tuples and dicts. The root attribute ``state_sha256`` is the
    SHA-256 of the state's canonical serialization (:func:`state_digest`), checked
    on load: a damaged or altered state is refused. Rewritten in full at every
    checkpoint, atomically (``h5.write_file``: a temporary, then ``os.replace``),
    without gzip: at paper scale ~20 MB, mostly the ensemble and its Adam moments.
    Its root attributes key the checkpoint (resolved config, daqd version, hash of
    the sources the run executes: :func:`source_hash`) and repeat the store's
    counters for readers.
``OUT.stem + ".ckpt.episodes.h5"`` (the *store*, an ``h5.RowFile``)
    every real episode once, in evaluation order: ``/episodes/genotypes`` (N, 36)
    float64, ``/episodes/states`` (N, T+1, 48) float32 (as the ring holds them),
    ``/episodes/action_row`` (N,) int64: -1 where the actions are those the
    surrogate derives from the genotype (``Surrogate.episode_actions``: for the
    hexapod the controller's joint targets, bit for bit in float32, checked when
    written), else a row of ``/episodes/actions`` (M, T, 18);
    ``/episodes/crc32`` (N,) uint32, of each row's genotype, states and actions.
    Created at the first checkpoint with room for ``budget`` episodes, allocated but
    never filled (a sparse file: ~58 KB on disk per episode written), then written
    in place by positioned writes, outside the HDF5 library.

Writing a checkpoint: (1) write the episodes the replay journal holds since the
last checkpoint into the store's next rows; (2) replace the main file. The
``os.replace`` of (2) commits: a crash before it leaves the previous main file,
which names only rows written before; the rows beyond are ignored on load and
overwritten by the next checkpoint, and the store's HDF5 structure is never
written after its creation, so no crash can damage it. A write that fails (a full
disk: an ``OSError`` naming the file, from Python, never from inside HDF5) commits
nothing either: the previous checkpoint stays whole, the episodes not stored stay in
the journal, and the next save retries them. A checkpoint costs the new episodes plus
the main file, whatever the run's length.

Loading reads the main file, checks its keys, reads the newest committed episodes
that refill the ring (``ceil(size / T)`` rows), checks their checksums (genotype,
states and the actions as the ring held them, derived ones included: a machine
that cannot reproduce them refuses instead of diverging; the checksums in turn
against the main file's digests), and hands them to the run's ``load_state``, whose
surrogate rebuilds the ring (``ReplayBuffer.from_state``): the same transitions in
the same order, so the resumed run draws the same samples. Whatever cannot be
loaded is ignored with a warning, and the run starts afresh. The checkpoint knows
the run only through the loop's ``state``/``load_state`` and the surrogate's
``episode_buffer``/``episode_actions`` (``daqd.qd.protocols.Surrogate``).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import math
import os
import re
import secrets
import sys
import time
import zlib
from pathlib import Path

import numpy as np

from daqd import __version__, h5, stages
from daqd.errors import DaqdError

log = logging.getLogger(__name__)

FORMAT = "daqd.checkpoint"
STORE_SUFFIX = ".ckpt.episodes.h5"
#: episodes read or derived at a time when loading
_READ_ROWS = 256


# -- keys ----------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def source_hash(algo: str | None = None, stage: str = "discover") -> str:
    """SHA-256 of the files stage ``stage`` executes (``daqd.stages``): a discovery run
    of algorithm ``algo`` (the loop and the algorithm's registry parts; None: the loop
    alone), or a transfer. Not of the whole package: an edit to what the run never
    executes (plots, the CLI) must not throw away a day-long checkpoint."""
    return stages.source_hash(stage, algo)


def _differences(a, b, prefix: str = "") -> list[str]:
    """Dotted paths where two JSON-like values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            out += _differences(a.get(k, ...), b.get(k, ...), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".") or "(everything)"]


def store_path(path) -> Path:
    """The episode store of main checkpoint file ``path`` (``run.ckpt.h5`` -> ``run.ckpt.episodes.h5``)."""
    path = Path(path)
    stem = path.name[: -len(".ckpt.h5")] if path.name.endswith(".ckpt.h5") else path.stem
    return path.with_name(stem + STORE_SUFFIX)


# -- stale temporaries ------------------------------------------------------------

_TMP = re.compile(r"^\.?(?P<name>.+)\.(?P<pid>\d+)\.tmp$")


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    except OverflowError:
        return False
    return True


def remove_stale_temporaries(targets) -> list[Path]:
    """Remove ``.NAME.PID.tmp`` and ``NAME.PID.tmp`` beside each target ``NAME``
    (left by a process killed while writing) whose PID is not a running process."""
    removed = []
    for target in {Path(t) for t in targets if t is not None}:
        if not target.parent.is_dir():
            continue
        for candidate in sorted(target.parent.iterdir()):
            m = _TMP.match(candidate.name)
            if m is None or m["name"] != target.name:
                continue
            pid = int(m["pid"])
            if pid == os.getpid() or _running(pid):
                continue
            with contextlib.suppress(FileNotFoundError):
                candidate.unlink()
                removed.append(candidate)
                log.info("removed %s: a temporary left by process %d, which is no longer running", candidate, pid)
    return removed


# -- the state, as datasets and a typed spec (no pickle) ------------------------------

#: dtype kinds a state array or numpy scalar may have: bool, integers, floats, complex, text
_KINDS = "biufcU"
#: a dict key stored under its own name; any other key is stored as ``~{position}``
_PLAIN_KEY = re.compile(r"^[A-Za-z0-9_+-][A-Za-z0-9_.+-]*$")


def encode_state(value) -> tuple[dict, object]:
    """``(spec, data)`` of a state: ``spec`` a JSON-ready description of every node
    (its type; scalars' values; arrays' dtype and shape; containers' items, in order),
    ``data`` the nested dict of arrays ``h5.write_file`` stores as groups and datasets
    (None for a node without arrays). Types: None, bool, int, float, str, numpy
    scalars and arrays, torch tensors (as arrays, dtype recorded), lists, tuples and
    dicts with str, int, float, bool or None keys. Anything else is an error: a
    checkpoint holds data, never objects that code rebuilds."""
    if value is None:
        return {"t": "none"}, None
    if isinstance(value, (bool, int, float, str)) and not isinstance(value, np.generic):
        return _plain_spec(value), None
    if isinstance(value, np.generic):
        dt = _checked_dtype(value.dtype)
        return {"t": "scalar", "dtype": dt.str, "hex": value.tobytes().hex()}, None
    torch = sys.modules.get("torch")  # never imported here: a QD run stays without torch
    if torch is not None and isinstance(value, torch.Tensor):
        arr = value.detach().cpu().numpy()
        return {"t": "tensor", "dtype": str(value.dtype).removeprefix("torch."), "shape": list(arr.shape)}, \
            _array_data(arr)
    if isinstance(value, np.ndarray):
        dt = _checked_dtype(value.dtype)
        return {"t": "array", "dtype": dt.str, "shape": list(value.shape)}, _array_data(value)
    if isinstance(value, (list, tuple)):
        specs, data = [], {}
        for i, item in enumerate(value):
            spec, d = encode_state(item)
            specs.append(spec)
            if d is not None:
                data[str(i)] = d
        return {"t": type(value).__name__, "items": specs}, data
    if isinstance(value, dict):
        items, data = [], {}
        for i, (key, item) in enumerate(value.items()):
            if key is not None and not isinstance(key, (bool, int, float, str)) or isinstance(key, np.generic):
                raise TypeError(f"checkpoint state: a dict key of type {type(key).__name__} ({key!r})")
            name = key if isinstance(key, str) and _PLAIN_KEY.match(key) else f"~{i}"
            spec, d = encode_state(item)
            items.append([encode_state(key)[0], name, spec])
            if d is not None:
                data[name] = d
        return {"t": "dict", "items": items}, data
    raise TypeError(f"checkpoint state: cannot store a {type(value).__module__}.{type(value).__name__}")


def _plain_spec(value) -> dict:
    if isinstance(value, bool):
        return {"t": "bool", "v": value}
    if isinstance(value, int):
        return {"t": "int", "v": str(value)}  # exact at any size, whatever reads the JSON
    if isinstance(value, float):
        return {"t": "float", "v": value.hex()}  # exact, NaN and infinities included
    return {"t": "str", "v": value}


def _checked_dtype(dt) -> np.dtype:
    dt = np.dtype(dt)
    if dt.kind not in _KINDS or dt.hasobject or dt.fields is not None or dt.subdtype is not None:
        raise TypeError(f"checkpoint state: arrays of dtype {dt} are not stored")
    if dt.itemsize == 0:
        raise TypeError(f"checkpoint state: dtype {dt} has no size")
    return dt


def _array_data(arr: np.ndarray) -> np.ndarray:
    """What the file stores for an array: itself; text as its UTF-32 code units, one
    more axis (HDF5's strings would lose trailing NULs and the width)."""
    arr = np.require(arr, requirements="C")  # (not ascontiguousarray: it makes a 0-d array 1-d)
    if arr.dtype.kind == "U":
        # flat first: numpy will not reinterpret a 0-d array (a config's string) as code units
        return arr.reshape(-1).view(np.uint32).reshape(*arr.shape, arr.dtype.itemsize // 4)
    return arr


def decode_state(spec, data):
    """The state that :func:`encode_state` described, from its spec and the datasets
    read back; anything the spec does not allow, or datasets it does not name, raise
    :class:`CheckpointError`."""
    if not isinstance(spec, dict) or not isinstance(spec.get("t"), str):
        raise CheckpointError(f"not a state node: {str(spec)[:80]}")
    t = spec["t"]
    if t in ("none", "bool", "int", "float", "str"):
        _expect_no_data(t, data)
        return _plain_value(spec)
    if t == "scalar":
        _expect_no_data(t, data)
        dt = _spec_dtype(spec)
        raw = bytes.fromhex(_field(spec, "hex", str))
        if len(raw) != dt.itemsize:
            raise CheckpointError(f"a {dt} scalar of {len(raw)} bytes")
        return np.frombuffer(raw, dt)[0]
    if t in ("array", "tensor"):
        arr = _array_value(spec, data, torch_dtype=t == "tensor")
        if t == "array":
            return arr
        import torch

        return torch.from_numpy(arr.copy())
    if t in ("list", "tuple"):
        items = _field(spec, "items", list)
        data = _expect_children(data, [str(i) for i in range(len(items))])
        out = [decode_state(item, data.get(str(i))) for i, item in enumerate(items)]
        return out if t == "list" else tuple(out)
    if t == "dict":
        items = _field(spec, "items", list)
        if not all(isinstance(item, list) and len(item) == 3 and isinstance(item[1], str) for item in items):
            raise CheckpointError("a dict node whose items are not [key, name, value]")
        data = _expect_children(data, [item[1] for item in items])
        out = {}
        for key_spec, name, item in items:
            key = decode_state(key_spec, None)
            if isinstance(key, (list, tuple, dict, np.ndarray, np.generic)) or key in out:
                raise CheckpointError(f"a dict key {key!r} that is not a plain value, or repeated")
            out[key] = decode_state(item, data.get(name))
        return out
    raise CheckpointError(f"unknown state node type {t!r}")


def _field(spec: dict, name: str, kind):
    value = spec.get(name)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise CheckpointError(f"a {spec.get('t')} node whose {name!r} is {type(value).__name__}")
    return value


def _plain_value(spec: dict):
    t = spec["t"]
    try:
        if t == "none":
            return None
        if t == "bool":
            return _field(spec, "v", bool)
        if t == "int":
            return int(_field(spec, "v", str))
        if t == "float":
            return float.fromhex(_field(spec, "v", str))
        return _field(spec, "v", str)
    except ValueError as e:
        raise CheckpointError(f"a {t} node: {e}") from None


def _spec_dtype(spec: dict) -> np.dtype:
    try:
        return _checked_dtype(_field(spec, "dtype", str))
    except TypeError as e:
        raise CheckpointError(str(e)) from None


def _array_value(spec: dict, data, torch_dtype: bool) -> np.ndarray:
    shape = _field(spec, "shape", list)
    if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape):
        raise CheckpointError(f"an array node of shape {shape}")
    if not isinstance(data, (np.ndarray, np.generic)):
        raise CheckpointError(f"an array node without its dataset ({type(data).__name__})")
    stored = np.asarray(data)
    if torch_dtype:
        import torch

        name = _field(spec, "dtype", str)
        if not isinstance(getattr(torch, name, None), torch.dtype):
            raise CheckpointError(f"a tensor node of dtype {name!r}")
        dt = _checked_dtype(torch.empty(0, dtype=getattr(torch, name)).numpy().dtype)
    else:
        dt = _spec_dtype(spec)
    want = (*shape, dt.itemsize // 4) if dt.kind == "U" else tuple(shape)
    if stored.dtype != (np.dtype(np.uint32) if dt.kind == "U" else dt) or stored.shape != want:
        raise CheckpointError(f"a {dt} array of shape {tuple(shape)} stored as {stored.dtype} {stored.shape}")
    return np.ascontiguousarray(stored).view(dt).reshape(shape) if dt.kind == "U" else stored


def _expect_no_data(t: str, data) -> None:
    if data is not None:
        raise CheckpointError(f"a {t} node with a dataset")


def _expect_children(data, names: list[str]) -> dict:
    data = {} if data is None else data
    if not isinstance(data, dict) or not set(data) <= set(names):
        extra = sorted(set(data) - set(names)) if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f"datasets the state does not describe: {extra}")
    return data


def state_digest(spec: dict, data) -> str:
    """SHA-256 of a state's canonical serialization: its spec as canonical JSON, then
    every array's bytes in the spec's order."""
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":")).encode())

    def arrays(spec, data):
        if spec["t"] in ("array", "tensor"):
            digest.update(np.require(data, requirements="C").reshape(-1).view(np.uint8))
        elif spec["t"] in ("list", "tuple"):
            for i, item in enumerate(spec["items"]):
                arrays(item, (data or {}).get(str(i)))
        elif spec["t"] == "dict":
            for _, name, item in spec["items"]:
                arrays(item, (data or {}).get(name))

    arrays(spec, data)
    return digest.hexdigest()


# -- episodes ---------------------------------------------------------------------


def _derived_actions(surrogate, genotypes: np.ndarray, steps: int) -> np.ndarray | None:
    """The actions the surrogate derives for real episodes of ``genotypes`` (as its
    episode buffer holds them), or None."""
    derive = getattr(surrogate, "episode_actions", None)
    return None if derive is None else derive(genotypes, steps)


def _bitwise_equal_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    n = len(x)
    return (np.ascontiguousarray(x).view(np.uint8).reshape(n, -1)
            == np.ascontiguousarray(y).view(np.uint8).reshape(n, -1)).all(axis=1)


def row_crc32(genotypes, states, actions) -> np.ndarray:
    """CRC-32 of each episode row: its genotype, states and actions (as the ring
    holds them) in turn. (SHA-256 runs at ~0.1 GB/s on a busy core, CRC-32 at ~1.)"""
    g, s, a = (np.ascontiguousarray(x) for x in (genotypes, states, actions))
    return np.array([zlib.crc32(a[i], zlib.crc32(s[i], zlib.crc32(g[i]))) for i in range(len(g))], np.uint32)


def _batch_digest(crc: np.ndarray) -> bytes:
    return hashlib.sha256(np.ascontiguousarray(crc, "<u4")).digest()


def replay_buffer(run):
    """The episode buffer the run's surrogate learns from (``Surrogate.episode_buffer``), if any."""
    episodes = getattr(run.surrogate, "episode_buffer", None)
    return None if episodes is None else episodes()


class CheckpointError(DaqdError, ValueError):
    """A checkpoint that cannot be loaded (a missing store, a digest that differs, ...)."""


# -- the checkpoint -----------------------------------------------------------------


class Checkpoint:
    """The checkpoint at ``path`` of a run of resolved configuration ``config``
    (key: ``key``, default its canonical JSON), written by this code: the sources a
    run of algorithm ``algo`` of stage ``stage`` executes (:func:`source_hash`)."""

    def __init__(self, path, config: dict, key: str | None = None, algo: str | None = None,
                 stage: str = "discover"):
        from daqd.config import canonical_json

        self.path = Path(path)
        self.store_path = store_path(self.path)
        self.config = config
        self.key = canonical_json(config) if key is None else key
        self.code = {"daqd_version": __version__, "source_hash": source_hash(algo, stage)}
        #: seconds and bytes of the last save (logs, benchmark)
        self.last_save: dict = {}
        self._forget()

    def _forget(self) -> None:
        self.rows = 0  # committed rows of /episodes/*
        self.action_rows = 0  # committed rows of /episodes/actions
        self.steps = None  # T of the stored episodes
        self.batches: list[tuple[int, int, bytes]] = []  # (start, stop, sha256 of the rows' crc32) per batch
        self.store_id = None  # None: create the store at the next write

    # -- writing --------------------------------------------------------------------

    def attach(self, run) -> None:
        """Keep, from now on, the episodes the run's replay buffer receives until a
        checkpoint stores them (after a load: the buffer was rebuilt)."""
        buffer = replay_buffer(run)
        if buffer is not None:
            buffer.keep_journal()

    def save(self, run, model_snapshots: dict | None = None) -> None:
        """Write a checkpoint of ``run`` and of the model snapshots taken so far."""
        t0 = time.perf_counter()
        buffer = replay_buffer(run)
        if buffer is not None and not buffer.journaling:
            raise ValueError("attach(run) before the run observes anything: its replay buffer keeps no journal")
        journal = buffer.journal() if buffer is not None else []
        rows, action_rows, steps, store_id = self.rows, self.action_rows, self.steps, self.store_id
        batches = list(self.batches)
        if journal:
            if store_id is None:
                store_id, rows, action_rows, batches = secrets.token_hex(8), 0, 0, []
                steps = journal[0]["actions"].shape[1]
                store = self._create_store(run, journal[0], store_id)
            else:
                store = h5.RowFile(self.store_path, FORMAT, writable=True)
            with store:
                if store.attrs.get("store_id") != store_id:
                    raise CheckpointError(f"{self.store_path} is not the episode store of {self.path}")
                start, crcs = rows, []
                for batch in journal:
                    rows, action_rows = self._append(store, batch, rows, action_rows, steps, crcs, run.surrogate)
            batches.append((start, rows, _batch_digest(np.concatenate(crcs))))
        with buffer.by_reference() if buffer is not None else contextlib.nullcontext():
            state = run.state()
        b = np.asarray([x[:2] for x in batches], np.int64).reshape(-1, 2)
        saved = {
            "run": state,
            "model_snapshots": dict(model_snapshots or {}),
            # what load() trusts: inside the checksum (the attributes below are for readers)
            "episodes": {
                "rows": rows, "action_rows": action_rows, "steps": steps, "store_id": store_id,
                # the transitions the ring held: the newest stored episodes that refill it
                "ring": 0 if buffer is None else len(buffer),
                "batch_start": b[:, 0].copy(),
                "batch_stop": b[:, 1].copy(),
                "batch_sha256": np.frombuffer(b"".join(x[2] for x in batches), np.uint8).reshape(-1, 32),
            },
        }
        spec, data = encode_state(saved)
        arrays = {"state": data, "state_spec": json.dumps(spec, separators=(",", ":"))}
        attrs = {
            "state_sha256": state_digest(spec, data),
            "key": self.key,
            "source_hash": self.code["source_hash"],
            "n_evals": int(run.n_evals),
            "store_id": store_id or "",
            "episode_rows": rows,
            "action_rows": action_rows,
            "episode_steps": -1 if steps is None else steps,
            "model_snapshots": sorted(int(n) for n in (model_snapshots or {})),
        }
        h5.write_file(self.path, FORMAT, arrays, attrs=attrs, config=self.config, seed=run.seed, compress=False)
        # committed
        self.rows, self.action_rows, self.steps, self.store_id, self.batches = rows, action_rows, steps, store_id, batches
        if buffer is not None:
            buffer.clear_journal(len(journal))
        self.last_save = {
            "seconds": time.perf_counter() - t0,
            "episodes": sum(len(x["genotypes"]) for x in journal),
            "main_bytes": self.path.stat().st_size,
            "store_bytes": disk_bytes(self.store_path),
        }

    def _create_store(self, run, batch: dict, store_id: str) -> h5.RowFile:
        g, s, a = batch["genotypes"], batch["states"], batch["actions"]
        datasets = {
            "episodes/genotypes": (g.shape[1:], np.float64),
            "episodes/states": (s.shape[1:], np.float32),
            "episodes/action_row": ((), np.int64),
            "episodes/actions": (a.shape[1:], np.float32),
            "episodes/crc32": ((), np.uint32),
        }
        # every real evaluation is one episode: the budget bounds the rows
        attrs = {"part": "episodes", "store_id": store_id, "key": self.key, **self.code}
        return h5.RowFile.create(self.store_path, FORMAT, datasets, int(run.budget), attrs=attrs,
                                 config=self.config, seed=run.seed)

    @staticmethod
    def _append(store: h5.RowFile, batch: dict, rows: int, action_rows: int, steps: int, crcs: list, surrogate):
        g, s, a = batch["genotypes"], batch["states"], batch["actions"]
        n, t = a.shape[:2]
        if t != steps:
            raise ValueError(f"episodes of {t} steps cannot join a store of {steps}-step episodes")
        if rows + n > store.capacity("episodes/states"):
            raise ValueError(f"{store.path} holds {store.capacity('episodes/states')} episodes (the budget), "
                             f"not {rows + n}")
        derived = _derived_actions(surrogate, g, t)
        if derived is None or derived.shape != a.shape:
            same = np.zeros(n, bool)
        else:
            same = _bitwise_equal_rows(derived, a)
        stored = np.flatnonzero(~same)
        action_row = np.full(n, -1, np.int64)
        action_row[stored] = action_rows + np.arange(len(stored))
        crcs.append(row_crc32(g, s, a))
        store.write_rows("episodes/genotypes", rows, g)
        store.write_rows("episodes/states", rows, s)
        store.write_rows("episodes/action_row", rows, action_row)
        store.write_rows("episodes/crc32", rows, crcs[-1])
        if len(stored):
            store.write_rows("episodes/actions", action_rows, a[stored])
        return rows + n, action_rows + len(stored)

    def discard(self) -> None:
        """Remove both files (a run that starts afresh, or that has finished)."""
        for path in (self.path, self.store_path):
            path.unlink(missing_ok=True)
        self._forget()

    # -- loading --------------------------------------------------------------------

    def restore(self, run) -> bool:
        """Continue ``run`` (a new run of these arguments) from the checkpoint, model
        snapshots included; False (logged) when there is none to continue from."""
        loaded = self.load(run.surrogate)
        if loaded is None:
            return False
        state, run.model_snapshots, episodes = loaded
        run.load_state(state, episodes=episodes)
        return True

    def load(self, surrogate=None) -> tuple[dict, dict, dict | None] | None:
        """``(run state, model snapshots, episodes)`` of the checkpoint, or None (logged)
        when there is none, or it is unreadable, or it belongs to other arguments or
        code. ``episodes`` ({states, actions}, or None without a ring) refill the
        episode buffer of ``surrogate``, which derives the actions not stored."""
        if not self.path.exists():
            return None
        try:
            content = h5.read_file(self.path, FORMAT)
        except (h5.FormatError, OSError) as e:
            log.warning("ignoring unreadable checkpoint %s: %s; starting afresh", self.path, e)
            return None
        why = self._mismatch(content)
        if why:
            log.warning("checkpoint %s %s; starting afresh", self.path, why)
            return None
        try:
            return self._load(content, surrogate)
        except Exception as e:  # noqa: BLE001 - any failure: start afresh, say why
            log.warning("ignoring unreadable checkpoint %s: %s: %s; starting afresh", self.path, type(e).__name__, e)
            self._forget()
            return None

    def _mismatch(self, content) -> str | None:
        attrs = content.attrs
        reasons = []
        if attrs.get("key") != self.key:
            try:
                diff = _differences(json.loads(attrs.get("key") or "{}"), json.loads(self.key))
            except (TypeError, ValueError):
                diff = []
            more = ", ..." if len(diff) > 8 else ""
            reasons.append("belongs to other arguments/config"
                           + (f" (differs in {', '.join(diff[:8])}{more})" if diff else ""))
        theirs = (attrs.get("daqd_version"), attrs.get("source_hash"))
        if theirs != (self.code["daqd_version"], self.code["source_hash"]):
            reasons.append(
                f"was written by other code (daqd {theirs[0]}, sources {str(theirs[1])[:12]}; "
                f"this is daqd {self.code['daqd_version']}, sources {self.code['source_hash'][:12]})")
        return " and ".join(reasons) or None

    def _load(self, content, surrogate) -> tuple[dict, dict, dict | None]:
        saved = _verified_state(content)
        state, model_snapshots, meta = saved["run"], saved["model_snapshots"], saved["episodes"]
        rows, action_rows, steps, store_id, ring = (meta[k] for k in ("rows", "action_rows", "steps", "store_id", "ring"))
        batches = [(int(a), int(b), bytes(d)) for a, b, d in
                   zip(meta["batch_start"], meta["batch_stop"], np.asarray(meta["batch_sha256"], np.uint8))]
        episodes = None
        if ring:
            with h5.RowFile(self.store_path, FORMAT) as store:
                if store.attrs.get("store_id") != store_id:
                    raise CheckpointError(f"{self.store_path} is not the episode store of {self.path}")
                episodes = _read_episodes(store, rows, int(ring), steps, batches, surrogate)
        self.rows, self.action_rows, self.steps, self.batches = rows, action_rows, steps, batches
        self.store_id = store_id
        return state, model_snapshots, episodes


def _verified_state(content) -> dict:
    """The state a main checkpoint file holds, once its datasets match its spec and
    the state its checksum; else :class:`CheckpointError` saying which."""
    data, attrs = content.data, content.attrs
    if not isinstance(data.get("state_spec"), str) or not isinstance(attrs.get("state_sha256"), str):
        raise CheckpointError("no typed state (/state_spec) or no checksum (state_sha256)")
    try:
        spec = json.loads(data["state_spec"])
    except (ValueError, RecursionError) as e:
        raise CheckpointError(f"/state_spec is not valid JSON: {e}") from None
    saved = decode_state(spec, data.get("state"))
    # the canonical serialization of what was decoded: a damaged or altered value, a
    # dataset read back otherwise than written, all differ from the checksum
    if state_digest(*encode_state(saved)) != attrs["state_sha256"]:
        raise CheckpointError("the state differs from its checksum (a damaged or altered file)")
    if not isinstance(saved, dict) or set(saved) != {"run", "model_snapshots", "episodes"}:
        raise CheckpointError("the state is not a checkpoint's (run, model_snapshots, episodes)")
    return saved


def disk_bytes(path) -> int:
    """Bytes ``path`` occupies on disk (a sparse file: less than its size); 0 if absent."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return 0
    return st.st_blocks * 512 if hasattr(st, "st_blocks") else st.st_size


def _read_episodes(store: h5.RowFile, rows: int, need: int, steps, batches, surrogate) -> dict:
    """States and actions of the newest committed episodes holding ``need``
    transitions: each row's CRC-32 checked against the store's, whose every batch
    touched is checked against the digest in the main file."""
    if steps is None:
        raise CheckpointError("the replay ring is not empty but no episodes were stored")
    k = math.ceil(need / steps)
    first = rows - k
    if first < 0:
        raise CheckpointError(f"the ring holds {need} transitions, the store only {rows} committed episodes")
    touched = [b for b in batches if b[1] > first]
    if not touched or touched[0][0] > first or touched[-1][1] != rows:
        raise CheckpointError("the committed episode batches do not cover the replay ring")
    base = touched[0][0]
    crc = store.read_rows("episodes/crc32", base, rows)
    for start, stop, expected in touched:
        if _batch_digest(crc[start - base : stop - base]) != expected:
            raise CheckpointError(f"the checksums of episodes {start}:{stop} of {store.path} differ from "
                                  "their digest (a damaged store)")
    crc = crc[first - base :]
    states = actions = None
    for lo in range(first, rows, _READ_ROWS):
        hi = min(rows, lo + _READ_ROWS)
        g = store.read_rows("episodes/genotypes", lo, hi)
        s = store.read_rows("episodes/states", lo, hi)
        a = _actions(store, g, store.read_rows("episodes/action_row", lo, hi), steps, surrogate)
        bad = np.flatnonzero(row_crc32(g, s, a) != crc[lo - first : hi - first])
        if len(bad):
            raise CheckpointError(
                f"episodes {(lo + bad[:5]).tolist()} of {store.path} differ from their checksums (a damaged "
                "store, or actions this machine does not reproduce bit for bit)")
        if states is None:
            states = np.empty((k, *s.shape[1:]), np.float32)
            actions = np.empty((k, *a.shape[1:]), np.float32)
        states[lo - first : hi - first] = s
        actions[lo - first : hi - first] = a
    return {"states": states, "actions": actions}


def _actions(store: h5.RowFile, genotypes, action_row, steps, surrogate) -> np.ndarray:
    """Actions of stored episodes: derived from the genotype, or read where stored."""
    stored = action_row >= 0
    n = len(genotypes)
    out = None
    if stored.any():
        idx = action_row[stored]
        block = store.read_rows("episodes/actions", int(idx.min()), int(idx.max()) + 1)[idx - idx.min()]
        out = np.empty((n, *block.shape[1:]), np.float32)
        out[stored] = block
    if not stored.all():
        derived = _derived_actions(surrogate, genotypes[~stored], steps)
        if derived is None:
            raise CheckpointError("actions were not stored, yet the run's surrogate does not derive them")
        if out is None:
            out = np.empty((n, *derived.shape[1:]), np.float32)
        out[~stored] = derived
    return out
