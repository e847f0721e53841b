"""A mapping's signals (:mod:`sim.robot`): its entries resolved into the model's
arrays, and read from a state.

A signal ``s`` is one of

    s = scale qpos[i]                     a joint's coordinate
    s = scale f(qpos[i]), f = sin, cos    of a hinge that turns all the way round
    s = scale qvel[i]                     a joint's velocity
    s = scale sensordata[i]               a sensor's component
    s = scale (p - r) . e                 where a point is, seen from another, along
                                          an axis
    s = scale (p - r) . e / |p - r|       the direction to it ("unit": true), a
                                          bearing that does not grow with distance

the last from three 3-vector sensors (``p``, ``r`` positions, ``e`` a unit axis, e.g.
``framepos`` and ``framexaxis``): ``{"sensor": "target_pos", "from": "nose_pos",
"along": "head_xaxis"}`` is the target's place ahead of the nose in the head's frame,
the egocentric view a goal needs, read from the model's own sensors so that any
engine that fills ``sensordata`` (dm_control's included) reads the same value. A
controller steering by the view turns as much towards a far goal as it can; with
``"unit": true`` it turns by the goal's bearing, the same at any distance (the norm
floored at ``1e-6`` so that a goal reached reads 0, not a NaN).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import mujoco
from jax import Array

from onn_jax._src.sim.checks import (
    MappingError,
    check_keys,
    component,
    lookup,
    number,
)

_OBJ = mujoco.mjtObj
_JNT = mujoco.mjtJoint
# Coordinates a joint has in qpos and in qvel.
_QPOS_WIDTH = {int(_JNT.mjJNT_FREE): 7, int(_JNT.mjJNT_BALL): 4,
               int(_JNT.mjJNT_SLIDE): 1, int(_JNT.mjJNT_HINGE): 1}  # fmt: skip
_QVEL_WIDTH = {int(_JNT.mjJNT_FREE): 6, int(_JNT.mjJNT_BALL): 3,
               int(_JNT.mjJNT_SLIDE): 1, int(_JNT.mjJNT_HINGE): 1}  # fmt: skip
_SENSOR_KEYS = {"sensor", "joint", "component", "velocity", "scale", "function",
               "from", "along", "unit"}  # fmt: skip
_FUNCTIONS = ("sin", "cos")
_VIEW = ("from", "along")
_NORM_FLOOR = 1e-6


class Signals(NamedTuple):
    """The resolved ``sensors`` entries: per signal its name, ``(source, index)``
    (``"qpos"``, ``"qvel"`` or ``"sensor"`` and an address; ``"view"`` or, with
    ``unit``, ``"direction"`` and the three sensors' first addresses ``(p, r, e)``),
    scale and function (``""``, ``"sin"``, ``"cos"``)."""

    names: tuple[str, ...]
    sources: tuple[tuple[str, int | tuple[int, int, int]], ...]
    scales: tuple[float, ...]
    functions: tuple[str, ...]


def joint_coordinate(model, entry, where: str, velocity: bool = False) -> int:
    """The qpos (or, with ``velocity``, qvel) address of a joint's ``component``."""
    j = lookup(model, _OBJ.mjOBJ_JOINT, entry["joint"], f"{where}.joint")
    kind, name = int(model.jnt_type[j]), entry["joint"]
    if velocity:
        count, start = _QVEL_WIDTH[kind], model.jnt_dofadr
        what = f"joint {name!r} has {count} velocity coordinate(s)"
    else:
        count, start = _QPOS_WIDTH[kind], model.jnt_qposadr
        what = f"joint {name!r} has {count} coordinate(s)"
    return int(start[j]) + component(entry, count, what, where)


def _sensor_component(model, entry, where: str) -> int:
    s = lookup(model, _OBJ.mjOBJ_SENSOR, entry["sensor"], f"{where}.sensor")
    dim = int(model.sensor_dim[s])
    what = f"sensor {entry['sensor']!r} has {dim} value(s)"
    return int(model.sensor_adr[s]) + component(entry, dim, what, where)


def vector_address(model, name, where: str) -> int:
    """The first address of the 3-vector sensor ``name``."""
    s = lookup(model, _OBJ.mjOBJ_SENSOR, name, where)
    if int(model.sensor_dim[s]) != 3:
        raise MappingError(
            f"{where}: sensor {name!r} has {int(model.sensor_dim[s])} value(s), "
            "expected a 3-vector"
        )
    return int(model.sensor_adr[s])


def entry_source(model, entry, where: str) -> tuple[str, int]:
    """``(source, address)`` of a joint's coordinate or velocity or a sensor's
    component (module docstring)."""
    if ("joint" in entry) == ("sensor" in entry):
        raise MappingError(f"{where}: give exactly one of 'joint' and 'sensor'")
    velocity = entry.get("velocity", False)
    if not isinstance(velocity, bool):
        raise MappingError(f"{where}.velocity: true or false, got {velocity!r}")
    if velocity and "joint" not in entry:
        raise MappingError(f"{where}.velocity: only for a joint")
    if velocity:
        return "qvel", joint_coordinate(model, entry, where, velocity=True)
    if "joint" in entry:
        return "qpos", joint_coordinate(model, entry, where)
    return "sensor", _sensor_component(model, entry, where)


def _view(model, entry, where: str) -> tuple[str, tuple[int, int, int]]:
    missing = [k for k in ("sensor", *_VIEW) if k not in entry]
    if missing:
        raise MappingError(
            f"{where}: a view needs 'sensor', 'from' and 'along'; "
            f"{', '.join(map(repr, missing))} missing"
        )
    extra = sorted({"joint", "component", "velocity", "function"} & set(entry))
    if extra:
        raise MappingError(f"{where}: a view takes no {', '.join(map(repr, extra))}")
    unit = entry.get("unit", False)
    if not isinstance(unit, bool):
        raise MappingError(f"{where}.unit: true or false, got {unit!r}")
    return "direction" if unit else "view", tuple(
        vector_address(model, entry[k], f"{where}.{k}") for k in ("sensor", *_VIEW)
    )


def parse_sensors(model, entries: list, weight: float) -> Signals:
    """Resolve a mapping's ``sensors`` (module docstring); ``weight`` (N) is what a
    ``"1/weight"`` scale divides by."""
    names, sources, scales, functions = [], [], [], []
    for i, e in enumerate(entries):
        where = f"mapping.sensors[{i}]"
        e = check_keys(e, _SENSOR_KEYS, where)
        viewed = any(k in e for k in (*_VIEW, "unit"))
        read = _view if viewed else entry_source
        sources.append(read(model, e, where))
        s = e.get("scale", 1.0)
        scales.append(1.0 / weight if s == "1/weight" else number(s, where))
        function = e.get("function", "")
        if function and (function not in _FUNCTIONS or sources[-1][0] != "qpos"):
            on = {"qvel": " on a velocity", "sensor": " on a sensor"}
            raise MappingError(
                f"{where}.function: 'sin' or 'cos' of a joint's coordinate, got "
                f"{function!r}{on.get(sources[-1][0], '')}"
            )
        functions.append(function)
        if viewed:
            what = f"{e['sensor']} from {e['from']} along {e['along']}"
            what = f"direction to {what}" if e.get("unit") else what
            names.append(what)
            continue
        what = e.get("sensor") or e["joint"] + (
            " velocity" if e.get("velocity") else ""
        )
        what = f"{function}({what})" if function else what
        names.append(f"{what}[{e.get('component', 0)}]")
    return Signals(tuple(names), tuple(sources), tuple(scales), tuple(functions))


def sensor_signals(rmap, qpos, qvel, sensordata) -> Array:
    """``(..., S)``: the mapped signals of a :class:`sim.robot.RobotMap` (module
    docstring) of ``qpos (..., nq)``, ``qvel (..., nv)`` and ``sensordata (...,
    ns)``, times their scales."""
    arrays = {"qpos": qpos, "qvel": qvel, "sensor": sensordata}
    if not rmap.sensor_source:
        return jnp.zeros(qpos.shape[:-1] + (0,), qpos.dtype)
    apply = {"": lambda x: x, "sin": jnp.sin, "cos": jnp.cos}

    def one(s, i, f):
        if s in ("view", "direction"):
            p, r, e = (sensordata[..., k : k + 3] for k in i)
            v = jnp.sum((p - r) * e, axis=-1)
            if s == "view":
                return v
            # Floored under the root, so that its gradient stays finite at 0 too.
            norm = jnp.sqrt(jnp.maximum(jnp.sum((p - r) ** 2, axis=-1), _NORM_FLOOR**2))
            return v / norm
        return apply[f](arrays[s][..., i])

    values = jnp.stack([
        one(s, i, f)
        for (s, i), f in zip(rmap.sensor_source, rmap.sensor_function, strict=True)
    ], axis=-1)  # fmt: skip
    return values * jnp.asarray(rmap.sensor_scale, values.dtype)
