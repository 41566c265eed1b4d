"""Typed configuration: frozen dataclasses built from plain dicts with clear errors.

Every stage's hyperparameters live in a dataclass next to the code that uses
them (``SimConfig`` in ``hexapod/sim.py``, ``ArchiveConfig`` in ``qd/archive.py``
...). :func:`from_dict` builds one from a config subtree (YAML, JSON, Snakemake
``params:``), rejecting unknown keys and wrong types by their dotted path, so a
typo never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from typing import Any, TypeVar

from daqd.errors import DaqdError

C = TypeVar("C")


class ConfigError(DaqdError, ValueError):
    """A configuration value is unknown, of the wrong type or out of range."""


def _check(value, tp, path: str):
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__}")
        return from_dict(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _check(value, a, path)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{path}: invalid value {value!r}")
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{path}: {value!r} is not one of {list(typing.get_args(tp))}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {type(value).__name__}")
        args = typing.get_args(tp)
        item = args[0] if args else Any
        return tuple(_check(v, item, f"{path}[{i}]") for i, v in enumerate(value))
    if tp is Any:
        return value
    if tp is dict or origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__} {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        if not math.isfinite(value):  # JSON's Infinity and NaN, YAML's .inf and .nan
            raise ConfigError(f"{path}: expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    return value


def from_dict(cls: type[C], data: dict | None, path: str = "") -> C:
    """Build dataclass ``cls`` from ``data``; unknown keys and bad types raise
    :class:`ConfigError` naming the dotted key."""
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f" in {path}" if path else ""
        raise ConfigError(f"unknown config key{'s' if len(unknown) > 1 else ''} {unknown}{where}; known: {sorted(fields)}")
    kwargs = {k: _check(v, hints[k], f"{path}.{k}" if path else k) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{path or cls.__name__}: {e}") from None


def to_dict(obj) -> dict:
    return dataclasses.asdict(obj)


def canonical_json(obj) -> str:
    """Stable JSON of a config (sorted keys) for HDF5 attributes and hashes."""
    if dataclasses.is_dataclass(obj):
        obj = dataclasses.asdict(obj)
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def require(condition: bool, message: str):
    """Range checks in ``__post_init__``: raise ConfigError(message) unless condition."""
    if not condition:
        raise ConfigError(message)


# --- bounds written once: checked here and exported to the workflow's JSON schema --------


def param(default, *, ge=None, gt=None, le=None, lt=None, divides=None, item_ge=None, item_gt=None,
          min_items=None, doc: str = ""):
    """A config field with its range: ``ge``/``gt``/``le``/``lt`` bound a number,
    ``divides`` asks an integer to divide that one (the schema lists the divisors),
    ``item_ge``/``item_gt``/``min_items`` a tuple of numbers; ``doc`` says what it is.

    :func:`check_bounds` enforces the range in ``__post_init__`` and
    :func:`dataclass_schema` writes the same range into the JSON schema, so the
    package and ``workflow/schemas/config.schema.yaml`` cannot disagree.
    """
    bounds = {k: v for k, v in dict(ge=ge, gt=gt, le=le, lt=lt, divides=divides, item_ge=item_ge, item_gt=item_gt,
                                    min_items=min_items).items() if v is not None}
    return dataclasses.field(default=default, metadata={"bounds": bounds, "doc": doc})


def _range_text(b: dict) -> str:
    lo = ("[", b["ge"]) if "ge" in b else ("(", b["gt"]) if "gt" in b else None
    hi = (b["le"], "]") if "le" in b else (b["lt"], ")") if "lt" in b else None
    if lo and hi:
        text = f"in {lo[0]}{lo[1]}, {hi[0]}{hi[1]}"
    elif lo:
        text = f"{'>=' if lo[0] == '[' else '>'} {lo[1]}"
    elif hi:
        text = f"{'<=' if hi[1] == ']' else '<'} {hi[0]}"
    else:
        text = ""
    # every rule the value breaks must be named, or the message sends the user round twice
    if "divides" in b:
        text = f"{text} and a divisor of {b['divides']}" if text else f"a divisor of {b['divides']}"
    return text


def divisors(n: int) -> list[int]:
    return [d for d in range(1, n + 1) if n % d == 0]


def _within(value, b: dict) -> bool:
    return not (
        ("ge" in b and not value >= b["ge"])
        or ("gt" in b and not value > b["gt"])
        or ("le" in b and not value <= b["le"])
        or ("lt" in b and not value < b["lt"])
        or ("divides" in b and value not in divisors(b["divides"]))
    )


def check_bounds(obj, section: str) -> None:
    """Raise :class:`ConfigError` naming ``section.field`` for every field of
    ``obj`` outside the range its :func:`param` declares."""
    for f in dataclasses.fields(obj):
        b = f.metadata.get("bounds")
        if not b:
            continue
        value = getattr(obj, f.name)
        name = f"{section}.{f.name}" if section else f.name
        if value is None:
            continue
        if isinstance(value, (tuple, list)):
            if "min_items" in b and len(value) < b["min_items"]:
                raise ConfigError(f"{name} needs at least {b['min_items']} value(s), got {list(value)}")
            items = {k.removeprefix("item_"): v for k, v in b.items() if k.startswith("item_")}
            bad = [v for v in value if not _within(v, items)]
            if bad:
                raise ConfigError(f"{name} values must be {_range_text(items)}, got {list(value)}")
        elif not _within(value, b):
            raise ConfigError(f"{name} must be {_range_text(b)}, got {value!r}")


_JSON_BOUNDS = {"ge": "minimum", "gt": "exclusiveMinimum", "le": "maximum", "lt": "exclusiveMaximum"}


def _type_schema(tp) -> dict:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return dataclass_schema(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = _type_schema(args[0]) if len(args) == 1 else {"anyOf": [_type_schema(a) for a in args]}
        return {"oneOf": [inner, {"type": "null"}]} if type(None) in typing.get_args(tp) else inner
    if origin is typing.Literal:
        return {"enum": list(typing.get_args(tp))}
    if origin in (tuple, list):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return {"type": "array", "items": _type_schema(args[0]) if args else {}}
    return {bool: {"type": "boolean"}, int: {"type": "integer"}, float: {"type": "number"},
            str: {"type": "string"}}.get(tp, {})


def dataclass_schema(cls, description: str | None = None) -> dict:
    """JSON schema of config dataclass ``cls``: closed mapping, one property per
    field with its type, range (from :func:`param`), default and doc."""
    hints = typing.get_type_hints(cls)
    props = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        prop = _type_schema(hints[f.name])
        b = f.metadata.get("bounds", {})
        target = prop
        if "oneOf" in prop and prop["oneOf"][-1] == {"type": "null"}:
            target = prop["oneOf"][0]
        for key, json_key in _JSON_BOUNDS.items():
            if key in b:
                target[json_key] = b[key]
        if "divides" in b:
            target["enum"] = divisors(b["divides"])
        if target.get("type") == "array":
            if "min_items" in b:
                target["minItems"] = b["min_items"]
            for key, json_key in _JSON_BOUNDS.items():
                if f"item_{key}" in b:
                    target["items"][json_key] = b[f"item_{key}"]
        if f.metadata.get("doc"):
            prop = {"description": f.metadata["doc"], **prop}
        if f.default is not dataclasses.MISSING and not dataclasses.is_dataclass(f.default):
            default = f.default
            prop["default"] = list(default) if isinstance(default, tuple) else default
        props[f.name] = prop
    doc = description if description is not None else (cls.__doc__ or "").strip().split("\n\n")[0]
    schema = {"type": "object", "additionalProperties": False}
    if doc:
        schema = {"description": " ".join(doc.split()), **schema}
    schema["properties"] = props
    return schema
