"""A task written in a robot's mapping: its ``reward`` entry, a tree of terms.

A term is one of::

    {"speed": {}, "target": v, "margin": m, "sigmoid": "linear", "value_at_margin": a}
    {"height": "torso", "bounds": [lo, hi], "margin": m, "sigmoid": "gaussian",
     "value_at_margin": a, "point": "frame" | "com"}
    {"upright": "torso"}                  (1 + R_zz(body)) / 2, in [0, 1]
    {"control": "squared"}                sum_j u_j^2, the step's controls
    {"power": "mechanical"}               sum_j |f_j v_j| (W), the mapped actuators'
    {"alive": true}                       1
    {"sum": [term, ...]}  or  {"product": [term, ...]}

and every term takes ``"weight"`` ``w`` (default 1) and ``"offset"`` ``b`` (default 0):
it contributes ``b + w value``. ``speed`` is the forward coordinate's velocity (the
mapping's ``forward`` joint; ``{"sensor": S, "axis": [x, y, z]}`` names a velocity
sensor instead, needed where ``forward`` is a position sensor); with ``target``, the
value is ``tolerance(v, [target, inf), margin, sigmoid, a)`` (dm_control's,
:func:`sim.tasks.tolerance`), else ``v`` in m/s. ``height`` is the body frame's (or
its centre of mass's, ``"point": "com"``) z, through ``tolerance`` over ``bounds``.
Costs are terms with a negative weight. The reward of a fallen rollout is not counted
(the mapping's ``fall`` conditions are the termination), so an ``alive`` term pays for
staying up.

The walker's ``walk`` of the control suite, written so::

    {"product": [
       {"sum": [{"height": "torso", "bounds": [1.2, Infinity], "margin": 0.6,
                 "sigmoid": "gaussian", "value_at_margin": 0.1, "weight": 0.75},
                {"upright": "torso", "weight": 0.25}]},
       {"speed": {"sensor": "torso_subtreelinvel", "axis": [1, 0, 0]}, "target": 1,
        "margin": 0.5, "sigmoid": "linear", "value_at_margin": 0.5,
        "weight": 0.8333333, "offset": 0.1666667}]}
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import mujoco
import numpy as np

from onn_jax._src.sim.robot import MappingError, RobotMap, load_model, lookup, number
from onn_jax._src.sim.rollout import actuator_power, output_coordinates
from onn_jax._src.sim.tasks import SIGMOIDS, TaskInputs, tolerance

_OBJ = mujoco.mjtObj
_KINDS = ("speed", "height", "upright", "control", "power", "alive", "sum", "product")
_COMMON = {"weight", "offset"}
_TOLERANCE = {"margin", "sigmoid", "value_at_margin"}
_KEYS = {
    "speed": {"target"} | _TOLERANCE,
    "height": {"bounds", "point"} | _TOLERANCE,
    "upright": set(),
    "control": set(),
    "power": set(),
    "alive": set(),
    "sum": set(),
    "product": set(),
}


@dataclasses.dataclass(frozen=True)
class MappedTask:
    """A mapping's ``reward`` (module docstring) as a hashable task: ``tree`` of
    nodes ``(kind, weight, offset, args)``, ``rmap`` for the actuators' power."""

    tree: tuple
    rmap: RobotMap

    def __call__(self, x: TaskInputs):
        return self._value(self.tree, x)

    def _value(self, node, x: TaskInputs):
        kind, weight, offset, args = node
        if kind in ("sum", "product"):
            values = [self._value(child, x) for child in args]
            total = values[0]
            for v in values[1:]:
                total = total + v if kind == "sum" else total * v
        elif kind == "speed":
            source, index, axis, tol = args
            data = x.qvel if source == "qvel" else x.sensordata
            total = sum(a * data[i] for i, a in zip(index, axis, strict=True))
            if tol is not None:
                total = tolerance(total, tol[0], math.inf, *tol[1:])
        elif kind == "height":
            body, com, lo, hi, tol = args
            z = (x.xipos if com else x.xpos)[body, 2]
            total = tolerance(z, lo, hi, *tol)
        elif kind == "upright":
            total = (1 + x.xmat[args, 2, 2]) / 2
        elif kind == "control":
            total = jnp.sum(jnp.square(x.ctrl))
        elif kind == "power":
            rmap = self.rmap
            u = x.ctrl[jnp.asarray(rmap.actuator)]
            q, qdot = output_coordinates(rmap, x.qpos, x.qvel)
            total = jnp.sum(actuator_power(rmap, u, q, qdot))
        else:  # alive
            total = jnp.ones(())
        return offset + weight * total


def mapped_task(model, mapping: dict, rmap: RobotMap) -> MappedTask:
    """The task of ``mapping["reward"]`` for ``model`` (module docstring); raises
    :class:`MappingError` naming the term at fault."""
    if "reward" not in mapping:
        raise MappingError(
            "mapping: 'reward' is missing: a task needs one (see onn_jax.sim.reward)"
        )
    model = load_model(model)
    tree = _node(model, mapping, rmap, mapping["reward"], "mapping.reward")
    return MappedTask(tree, rmap)


def _bound(value, where: str) -> float:
    """A tolerance bound: a finite number, or +-Infinity (an open side)."""
    if isinstance(value, float) and math.isinf(value):
        return value
    return number(value, where)


def _node(model, mapping, rmap, entry, where: str) -> tuple:
    if not isinstance(entry, dict):
        raise MappingError(f"{where}: expected a term (a JSON object), got {entry!r}")
    kinds = [k for k in _KINDS if k in entry]
    if len(kinds) != 1:
        raise MappingError(
            f"{where}: give exactly one of {', '.join(_KINDS)}; got keys "
            f"{sorted(entry)}"
        )
    kind = kinds[0]
    unknown = sorted(set(entry) - {kind} - _COMMON - _KEYS[kind])
    if unknown:
        raise MappingError(
            f"{where}: unknown key(s) {unknown} for a {kind!r} term (allowed: "
            f"{sorted(_COMMON | _KEYS[kind])})"
        )
    weight = number(entry.get("weight", 1.0), f"{where}.weight")
    offset = number(entry.get("offset", 0.0), f"{where}.offset")
    value = entry[kind]
    if kind in ("sum", "product"):
        if not isinstance(value, list) or not value:
            raise MappingError(f"{where}.{kind}: expected a non-empty list of terms")
        args = tuple(
            _node(model, mapping, rmap, e, f"{where}.{kind}[{i}]")
            for i, e in enumerate(value)
        )
    elif kind == "speed":
        source, index, axis = _speed(model, mapping, value, f"{where}.speed")
        tol = None
        if "target" in entry:
            target = number(entry["target"], f"{where}.target")
            tol = (target, *_tolerance(entry, where, "linear"))
        elif _TOLERANCE & set(entry):
            raise MappingError(f"{where}: margin and sigmoid need a 'target'")
        args = (source, index, axis, tol)
    elif kind == "height":
        body = lookup(model, _OBJ.mjOBJ_BODY, value, f"{where}.height")
        point = entry.get("point", "frame")
        if point not in ("frame", "com"):
            raise MappingError(f"{where}.point: 'frame' or 'com', got {point!r}")
        bounds = entry.get("bounds")
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise MappingError(f"{where}.bounds: expected [lo, hi], got {bounds!r}")
        lo, hi = (_bound(b, f"{where}.bounds") for b in bounds)
        if not lo <= hi:
            raise MappingError(f"{where}.bounds: lo must be <= hi, got {bounds}")
        args = (body, point == "com", lo, hi, _tolerance(entry, where, "gaussian"))
    elif kind == "upright":
        args = lookup(model, _OBJ.mjOBJ_BODY, value, f"{where}.upright")
    else:
        allowed = {"control": "squared", "power": "mechanical", "alive": True}[kind]
        if value != allowed:
            raise MappingError(f"{where}.{kind}: expected {allowed!r}, got {value!r}")
        args = None
    return (kind, weight, offset, args)


def _tolerance(entry, where: str, sigmoid: str) -> tuple:
    margin = number(entry.get("margin", 0.0), f"{where}.margin")
    if margin < 0:
        raise MappingError(f"{where}.margin: must be >= 0, got {margin}")
    sigmoid = entry.get("sigmoid", sigmoid)
    if sigmoid not in SIGMOIDS:
        raise MappingError(f"{where}.sigmoid: one of {SIGMOIDS}, got {sigmoid!r}")
    at = number(entry.get("value_at_margin", 0.1), f"{where}.value_at_margin")
    # A gaussian's or long tail's value never reaches 0 at a finite distance.
    if not 0 < at < 1 and not (at == 0 and sigmoid in ("linear", "quadratic")):
        raise MappingError(
            f"{where}.value_at_margin: in (0, 1) (0 allowed for linear and "
            f"quadratic), got {at}"
        )
    return (margin, sigmoid, at)


def _speed(model, mapping, value, where: str) -> tuple:
    """``(source, indices, axis)`` of the forward velocity (module docstring)."""
    if not isinstance(value, dict):
        raise MappingError(f"{where}: expected {{}} or {{'sensor', 'axis'}}")
    unknown = sorted(set(value) - {"sensor", "axis"})
    if unknown:
        raise MappingError(f"{where}: unknown key(s) {unknown} (allowed: axis, sensor)")
    if "sensor" in value:
        s = lookup(model, _OBJ.mjOBJ_SENSOR, value["sensor"], f"{where}.sensor")
        axis = value.get("axis", [1.0, 0.0, 0.0])
        dim = int(model.sensor_dim[s])
        if not isinstance(axis, list) or len(axis) != dim:
            raise MappingError(f"{where}.axis: expected {dim} numbers, got {axis!r}")
        start = int(model.sensor_adr[s])
        return ("sensor", tuple(range(start, start + dim)),
                tuple(number(a, f"{where}.axis") for a in axis))  # fmt: skip
    forward = mapping.get("forward")
    if not isinstance(forward, dict) or "joint" not in forward:
        raise MappingError(
            f"{where}: the mapping's forward is not a joint; name a velocity sensor: "
            '{"sensor": NAME, "axis": [1, 0, 0]}'
        )
    j = lookup(model, _OBJ.mjOBJ_JOINT, forward["joint"], "mapping.forward.joint")
    adr = int(model.jnt_dofadr[j])
    if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE):
        axis = tuple(float(a) for a in np.asarray(forward["axis"], float))
        return ("qvel", (adr, adr + 1, adr + 2), axis)
    return ("qvel", (adr,), (1.0,))
