"""The checks a robot mapping's entries go through (:mod:`sim.robot`): names looked up
in the model, numbers, ranges, keys and lists, each failure a :class:`MappingError`
that names the entry at fault."""

from __future__ import annotations

import math

import mujoco

_OBJ = mujoco.mjtObj


class MappingError(ValueError):
    """A robot mapping that does not fit its model; the message names the entry."""


def lookup(model, kind, name, where: str) -> int:
    """The index of the model's ``kind`` object ``name``, else a MappingError naming
    ``where`` and listing the names the model has."""
    if not isinstance(name, str):
        raise MappingError(f"{where}: expected a name (string), got {name!r}")
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        what, count = {
            _OBJ.mjOBJ_JOINT: ("joint", model.njnt),
            _OBJ.mjOBJ_ACTUATOR: ("actuator", model.nu),
            _OBJ.mjOBJ_SENSOR: ("sensor", model.nsensor),
            _OBJ.mjOBJ_BODY: ("body", model.nbody),
            _OBJ.mjOBJ_KEY: ("keyframe", model.nkey),
            _OBJ.mjOBJ_GEOM: ("geom", model.ngeom),
        }[kind]
        have = [mujoco.mj_id2name(model, kind, k) for k in range(count)]
        raise MappingError(
            f"{where}: the model has no {what} named {name!r} (it has "
            f"{', '.join(repr(h) for h in have if h) or 'none'})"
        )
    return i


def number(value, where: str, positive: bool = False) -> float:
    """``value`` as a finite (``positive``: > 0) float, else a MappingError."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MappingError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value) or (positive and value <= 0):
        kind = "a positive finite" if positive else "a finite"
        raise MappingError(f"{where}: expected {kind} number, got {value!r}")
    return float(value)


def check_range(value, where: str) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise MappingError(f"{where}: expected [lo, hi], got {value!r}")
    lo, hi = (float(v) if isinstance(v, int | float) else None for v in value)
    if lo is None or hi is None or math.isnan(lo) or math.isnan(hi) or lo >= hi:
        raise MappingError(f"{where}: expected numbers lo < hi, got {value!r}")
    return lo, hi


def check_keys(entry, allowed, where: str) -> dict:
    if not isinstance(entry, dict):
        raise MappingError(f"{where}: expected an object, got {entry!r}")
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise MappingError(
            f"{where}: unknown key(s) {unknown} (allowed: {sorted(allowed)})"
        )
    return entry


def check_list(mapping, key: str, required: bool = True, empty: bool = False) -> list:
    if key not in mapping:
        if required:
            raise MappingError(f"mapping: '{key}' is missing")
        return []
    value = mapping[key]
    if not isinstance(value, list) or not (value or empty):
        kind = "a list" if empty else "a non-empty list"
        raise MappingError(f"mapping.{key}: expected {kind}, got {value!r}")
    return value


def component(entry, count: int, what: str, where: str) -> int:
    """``entry``'s ``component`` (default 0), checked against the ``count`` there
    are."""
    k = entry.get("component", 0)
    if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < count:
        raise MappingError(f"{where}.component: {what}, got {k!r}")
    return k
