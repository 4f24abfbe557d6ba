"""TOML configuration: loading, strict validation against a schema, hashing.

Every part of softkoop that reads a config (dataset generation, sweeps, the main job) declares a
*schema*: a nested mapping of key -> :class:`Field` (or -> a nested schema for a TOML table).
:func:`resolve` checks a raw mapping against it and returns a new, fully populated dict:

* an unknown key fails, naming it, its value and the keys allowed at that level (with a
  "did you mean" hint), so a typo never silently falls back to a default;
* a wrong type or an out-of-range / not-allowed value fails naming the key, the value and what is
  allowed;
* missing optional keys get their defaults; missing required keys fail.

All failures raise :class:`ConfigError`, a ``ValueError``.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python < 3.11
    import tomli as tomllib

__all__ = [
    "REQUIRED",
    "ConfigError",
    "Field",
    "load_toml",
    "resolve",
    "merge",
    "set_dotted",
    "get_dotted",
    "canonical_json",
    "config_hash",
    "describe",
]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""Sentinel default: the key must be given."""


class ConfigError(ValueError):
    """A configuration is invalid; the message names the key, the value and what is allowed."""


_TYPE_NAMES = {
    bool: "a boolean",
    int: "an integer",
    float: "a number",
    str: "a string",
    list: "an array",
    dict: "a table",
}


@dataclass(frozen=True)
class Field:
    """One configuration value.

    Parameters
    ----------
    type
        ``bool``, ``int``, ``float`` (ints are accepted and converted), ``str``, ``list`` or
        ``dict`` (a free-form table whose content is validated by its consumer).
    default
        Value used when the key is absent; :data:`REQUIRED` makes the key mandatory. ``None``
        means "optional, no value".
    choices
        Allowed values (for ``str``/``int``).
    minimum, maximum
        Inclusive bounds for numbers (for lists: bounds on every item).
    exclusive_minimum
        Make ``minimum`` strict (value must be > minimum).
    item_type
        For ``list`` fields: the type every item must have (``float`` accepts ints).
    doc
        One line shown by :func:`describe`.
    """

    type: type
    default: Any = REQUIRED
    choices: tuple | None = None
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    item_type: type | None = None
    doc: str = ""


def load_toml(path) -> dict:
    """Read a TOML file into a dict.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ConfigError
        On a TOML syntax error (the message names the file and the parser's position).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"config file {str(p)!r} does not exist (or is not a file)")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None


def _fmt(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _check_scalar(value: Any, typ: type, key: str, what: str = "value") -> Any:
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key {key!r}: {what} {_fmt(value)} must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"config key {key!r}: {what} {_fmt(value)} must be finite")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key {key!r}: {what} {_fmt(value)} must be an integer")
        return value
    if not isinstance(value, typ) or (typ is not bool and isinstance(value, bool)):
        raise ConfigError(
            f"config key {key!r}: {what} {_fmt(value)} must be {_TYPE_NAMES.get(typ, typ.__name__)}"
        )
    return value


def _check_bounds(value: Any, field: Field, key: str, what: str = "value") -> None:
    if field.minimum is not None:
        bad = value <= field.minimum if field.exclusive_minimum else value < field.minimum
        if bad:
            op = ">" if field.exclusive_minimum else ">="
            raise ConfigError(
                f"config key {key!r}: {what} {_fmt(value)} is not allowed; must be {op} {field.minimum}"
            )
    if field.maximum is not None and value > field.maximum:
        raise ConfigError(
            f"config key {key!r}: {what} {_fmt(value)} is not allowed; must be <= {field.maximum}"
        )


def _check_field(value: Any, field: Field, key: str) -> Any:
    if value is None and field.default is None:
        return None
    value = _check_scalar(value, field.type, key)
    if field.type is list:
        if field.item_type is not None:
            value = [
                _check_scalar(v, field.item_type, key, what=f"item {i}")
                for i, v in enumerate(value)
            ]
            if field.item_type in (int, float):
                for i, v in enumerate(value):
                    _check_bounds(v, field, key, what=f"item {i}")
        return copy.deepcopy(value)
    if field.type is dict:
        return copy.deepcopy(value)
    if field.choices is not None and value not in field.choices:
        allowed = ", ".join(_fmt(c) for c in field.choices)
        raise ConfigError(
            f"config key {key!r}: value {_fmt(value)} is not allowed; allowed: {allowed}"
        )
    if field.type in (int, float):
        _check_bounds(value, field, key)
    return value


def resolve(raw: Mapping | None, schema: Mapping, *, prefix: str = "") -> dict:
    """Validate ``raw`` against ``schema`` and return a new dict with defaults filled in.

    Parameters
    ----------
    raw
        The parsed config (e.g. from :func:`load_toml`); ``None`` means empty.
    schema
        Mapping key -> :class:`Field` or -> nested schema (a TOML table).
    prefix
        Dotted path of ``raw`` inside a larger config, used in messages.

    Raises
    ------
    ConfigError
        Unknown key, wrong type, value not allowed, or missing required key. The message names
        the dotted key, the offending value and what is allowed.
    """
    raw = {} if raw is None else raw
    where = prefix.rstrip(".") or "the top level"
    if not isinstance(raw, Mapping):
        raise ConfigError(f"config key {where!r}: value {_fmt(raw)} must be a table")
    unknown = [k for k in raw if k not in schema]
    if unknown:
        k = unknown[0]
        allowed = ", ".join(sorted(schema))
        hint = difflib.get_close_matches(k, list(schema), n=1)
        hint_text = f" (did you mean {hint[0]!r}?)" if hint else ""
        section = f"[{prefix.rstrip('.')}]" if prefix else "the top level"
        raise ConfigError(
            f"config key {prefix + k!r} is unknown (value {_fmt(raw[k])}){hint_text}; "
            f"allowed keys in {section}: {allowed}"
        )
    out: dict = {}
    for name, spec in schema.items():
        key = prefix + name
        if isinstance(spec, Mapping):
            out[name] = resolve(raw.get(name), spec, prefix=key + ".")
            continue
        if name not in raw:
            if spec.default is REQUIRED:
                raise ConfigError(
                    f"config key {key!r} is required ({spec.doc or spec.type.__name__})"
                )
            out[name] = copy.deepcopy(spec.default)
            continue
        out[name] = _check_field(raw[name], spec, key)
    return out


def merge(base: Mapping, overrides: Mapping) -> dict:
    """Deep-merge ``overrides`` into a copy of ``base`` (tables merge, other values replace)."""
    out = copy.deepcopy(dict(base))
    for k, v in overrides.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def set_dotted(cfg: dict, dotted: str, value: Any) -> dict:
    """Set ``cfg['a']['b'] = value`` for ``dotted = 'a.b'`` (creating tables); returns ``cfg``."""
    parts = dotted.split(".")
    node = cfg
    for p in parts[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"config key {dotted!r}: {p!r} is a value, not a table")
        node = nxt
    node[parts[-1]] = value
    return cfg


def get_dotted(cfg: Mapping, dotted: str, default: Any = REQUIRED) -> Any:
    """Read ``cfg['a']['b']`` for ``dotted = 'a.b'``."""
    node: Any = cfg
    for p in dotted.split("."):
        if not isinstance(node, Mapping) or p not in node:
            if default is REQUIRED:
                raise KeyError(dotted)
            return default
        node = node[p]
    return node


def canonical_json(cfg: Any) -> str:
    """JSON text with sorted keys and no whitespace variation (the input of :func:`config_hash`)."""
    return json.dumps(cfg, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_hash(cfg: Any) -> str:
    """SHA-256 (hex) of :func:`canonical_json`; equal configs give equal hashes."""
    return hashlib.sha256(canonical_json(cfg).encode()).hexdigest()


def describe(schema: Mapping, *, prefix: str = "") -> str:
    """A plain-text listing of every key, its type, default and doc (for ``--help`` and docs)."""
    lines = []
    for name, spec in schema.items():
        key = prefix + name
        if isinstance(spec, Mapping):
            lines.append(f"[{key}]")
            lines.append(describe(spec, prefix=key + "."))
            continue
        default = "required" if spec.default is REQUIRED else f"default {spec.default!r}"
        extra = f"; one of {', '.join(map(repr, spec.choices))}" if spec.choices else ""
        lines.append(f"  {key} ({spec.type.__name__}, {default}{extra}): {spec.doc}")
    return "\n".join(lines)
