"""Any robot from an MJCF and a mapping: what the network drives and what it feels.

A mapping (a dict, or a JSON file of one) names, in the model's own terms:

``outputs``, one entry per network output (joint ``j`` of the controller), in order::

    {"joint": "left_hip", "actuator": "left_hip",          (either name, or both)
     "mode": "position" | "torque",
     "kp": 40, "kd": 0.8, "ki": 0,                         (torque: kp, kd required)
     "setpoint_range": [lo, hi],                           (optional, rad or m)
     "scale": 1, "offset": 0}                               (optional)

  The joint's set point is ``q*_j = offset + scale y_j`` for the network's output
  ``y_j`` (``scale = -1`` where the model's joint turns the other way).
  ``position``: the actuator is the model's own servo (a ``<position>`` actuator) and
  its control is the set point, ``u_j = q*_j + (ki / kp_servo) I_j`` with the
  servo's own stiffness ``kp_servo`` (``ki`` makes the PD servo a PID).
  ``torque``: the actuator is a motor and the PD law is computed here,
  ``u_j = kp (q*_j - q_j) - kd qdot_j + ki I_j``, in the actuator's control units.
  Either way ``u`` is clipped to the actuator's ``ctrlrange`` where it is limited, as
  MuJoCo does, and ``I_j = clip(I_j + (q*_j - q_j) dt, +-integral_limit)``.
  ``q_j`` is the length the actuator drives: its joint's coordinate, or a fixed
  tendon's ``sum_i c_i q_i`` (an actuator named without its joint, as the control
  suite's quadruped drives its legs). A position servo may have activation dynamics
  (a ``filter`` on its control); its effort below then reads the control for the
  activation it is filtered into.

``sensors`` (may be empty: the open loop), the signals ``s`` the feedback gains weigh
(``P_x = sum_s K_x[s] s``)::

    {"sensor": "gyro", "component": 1, "scale": 1.0 | "1/weight"}
    {"joint": "root_pitch", "component": 0, "velocity": false, "scale": 1.0}
    {"joint": "root_pitch", "function": "sin" | "cos"}
    {"sensor": "target_pos", "from": "nose_pos", "along": "head_xaxis", "unit": false}

  a sensor's value, or a joint's coordinate (its velocity with ``"velocity": true``);
  ``"1/weight"`` divides by the robot's weight ``m g`` (for touch sensors). A hinge
  that turns all the way round is better read as the sine and cosine of its angle: the
  raw angle of one orientation differs by ``2 pi`` from turn to turn. The last is a
  view, ``(p - r) . e`` of three 3-vector sensors: where a target is, seen from the
  nose, along the head's x axis (:mod:`sim.signals`); with ``"unit": true`` that
  divided by the distance, the target's bearing.

``fall``, the conditions of being up (may be empty); a rollout has fallen once any
fails or its state is not finite::

    {"joint": "root_z", "component": 0, "range": [0.22, 0.45]}
    {"sensor": "torso_height", "range": [0.5, Infinity]}

``forward``, the distance walked: ``{"joint": "root_x"}`` (a slide joint),
``{"joint": "root", "axis": [1, 0, 0]}`` (a free joint's position along ``axis``) or
``{"sensor": "torso_pos", "axis": [1, 0, 0]}`` (a 3-vector sensor).

Optional: ``push`` ``{"body": "torso", "direction": [1, 0, 0]}`` (default: the
forward joint's body, along x), ``substeps`` (physics steps a control step, default
1), ``integral_limit`` (default 0.2), ``keyframe`` (the initial state's keyframe name),
``stand_on`` ``{"geom": "floor", "joint": "root_z"}``: at the start, move that
coordinate so that the robot's nearest geom that can collide with ``geom`` touches
it (MuJoCo's ``mj_geomDistance``), after the outputs are set to their first set
points. ``reward``: the robot's task, a tree of terms (:mod:`sim.reward`).

Effort is the actuators' mechanical power, ``sum_j |f_j v_j| dt`` with MuJoCo's
affine actuator force ``f = clip(g u + b0 + b1 L + b2 v, forcerange)``, length ``L =
gear q`` and velocity ``v = gear qdot`` of a joint transmission. The project's biped
is one such robot: :func:`biped_mapping`.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
from typing import NamedTuple

import mujoco
import numpy as np

from onn_jax._src.sim.checks import (
    MappingError,
    check_keys,
    check_list,
    check_range,
    lookup,
    number,
)
from onn_jax._src.sim.signals import (
    entry_source,
    joint_coordinate,
    parse_sensors,
    vector_address,
)

_OBJ = mujoco.mjtObj
_TRN_JOINT = int(mujoco.mjtTrn.mjTRN_JOINT)
_JNT = mujoco.mjtJoint
_FREE, _SLIDE, _HINGE = (
    int(getattr(_JNT, f"mjJNT_{k}")) for k in ("FREE", "SLIDE", "HINGE")
)
G = 9.81  # m/s^2, for the "1/weight" sensor scale and the cost of transport
_OUTPUT_KEYS = {
    "joint", "actuator", "mode", "kp", "kd", "ki", "setpoint_range", "scale", "offset",
}  # fmt: skip
_FALL_KEYS = {"joint", "sensor", "component", "range"}
_TOP_KEYS = {
    "outputs", "sensors", "fall", "forward", "push", "substeps", "integral_limit",
    "keyframe", "stand_on", "reward",
}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class RobotMap:
    """A validated mapping as indices into the model's arrays (static, hashable).

        Per output ``j`` (``J`` of them): ``coordinate`` (:meth:`coordinate_terms`),
        ``actuator``;
        ``torque`` (the PD law is computed here) or a position servo of stiffness
        ``servo_kp``; ``kp, kd, ki``; the output's ``out_scale`` and ``out_offset``; set
        point and control bounds; the actuator's ``gear``, ``gain``, ``bias (3,)`` and
        force bounds. Per signal ``s``: ``sensor_source`` ``(source, index)`` and
        ``sensor_scale``, source ``"qpos"``, ``"qvel"`` or ``"sensor"`` (or ``"view"``
        or ``"direction"`` and three sensors' addresses, :mod:`sim.signals`), and
    ``sensor_function`` (``""``, ``"sin"`` or ``"cos"`` of the value). ``fall``:
        ``(source, index, lo, hi)``. ``forward``: ``(source, indices, axis)``.
    """

    names: tuple[str, ...]
    coordinate: tuple[tuple[tuple[int, int, float], ...], ...]
    actuator: tuple[int, ...]
    torque: tuple[bool, ...]
    servo_kp: tuple[float, ...]
    kp: tuple[float, ...]
    kd: tuple[float, ...]
    ki: tuple[float, ...]
    out_scale: tuple[float, ...]
    out_offset: tuple[float, ...]
    setpoint_lo: tuple[float, ...]
    setpoint_hi: tuple[float, ...]
    ctrl_lo: tuple[float, ...]
    ctrl_hi: tuple[float, ...]
    gear: tuple[float, ...]
    gain: tuple[float, ...]
    bias: tuple[tuple[float, float, float], ...]
    force_lo: tuple[float, ...]
    force_hi: tuple[float, ...]
    sensor_names: tuple[str, ...]
    sensor_source: tuple[tuple[str, int], ...]
    sensor_scale: tuple[float, ...]
    sensor_function: tuple[str, ...]
    fall: tuple[tuple[str, int, float, float], ...]
    forward: tuple[str, tuple[int, ...], tuple[float, ...]]
    push_body: int
    push_direction: tuple[float, float, float]
    substeps: int
    integral_limit: float
    mass: float
    nu: int

    @property
    def num_outputs(self) -> int:
        return len(self.actuator)

    def coordinate_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(qpos index, qvel index, coefficient)``, each ``(J, T)``: output ``j``'s
        coordinate is ``sum_t c[j, t] qpos[iq[j, t]]`` and its rate the same sum of
        ``qvel[iv[j, t]]`` (a joint's own, or a fixed tendon's length; rows padded
        with zero coefficients)."""
        width = max(len(t) for t in self.coordinate)
        iq, iv = np.zeros((2, self.num_outputs, width), np.int64)
        c = np.zeros((self.num_outputs, width))
        for j, terms in enumerate(self.coordinate):
            for t, (q, v, coef) in enumerate(terms):
                iq[j, t], iv[j, t], c[j, t] = q, v, coef
        return iq, iv, c

    @property
    def num_sensors(self) -> int:
        return len(self.sensor_source)


class Robot(NamedTuple):
    """What a rollout needs: the C and MJX models, the initial ``qpos (nq,)``, the
    total mass (kg) and the :class:`RobotMap`."""

    model: mujoco.MjModel
    mjx_model: object
    qpos0: np.ndarray
    mass: float
    map: RobotMap


def load_model(model) -> mujoco.MjModel:
    """A ``mujoco.MjModel`` from itself, an MJCF file's path or MJCF text."""
    if isinstance(model, mujoco.MjModel):
        return model
    if not isinstance(model, str | os.PathLike):
        raise MappingError(f"model must be an MJCF path or text, got {type(model)}")
    text = str(model)
    try:
        if text.lstrip().startswith("<"):
            return mujoco.MjModel.from_xml_string(text)
        if not os.path.isfile(text):
            raise MappingError(f"no such MJCF file: {text}")
        return mujoco.MjModel.from_xml_path(text)
    except ValueError as err:
        if isinstance(err, MappingError):
            raise
        raise MappingError(f"MuJoCo cannot load the model: {err}") from None


def load_mapping(mapping) -> dict:
    """The mapping as a dict, from itself or a JSON file's path."""
    if isinstance(mapping, dict):
        return mapping
    if not isinstance(mapping, str | os.PathLike) or not os.path.isfile(mapping):
        raise MappingError(f"mapping: no such JSON file {mapping!r}")
    try:
        with open(mapping) as f:
            data = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise MappingError(f"mapping {mapping} is not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise MappingError(f"mapping {mapping} must hold a JSON object")
    return data


def is_position_servo(model: mujoco.MjModel, a: int) -> bool:
    """Whether actuator ``a`` is a position servo: its force ``g (u - L)`` with a
    gain ``g > 0`` (a ``<position>`` actuator, or a ``<general>`` one so biased)."""
    gain, bias = float(model.actuator_gainprm[a, 0]), model.actuator_biasprm[a, 1]
    return gain > 0 and abs(bias + gain) <= 1e-9 * gain


def _transmission(model, a: int, name: str, where: str):
    """The terms ``((qpos address, dof address, coefficient), ...)`` whose sum is the
    length that actuator ``a`` drives (a hinge's or slide's coordinate, or a fixed
    tendon's weighted sum of them), and a name for it."""
    kind, target = int(model.actuator_trntype[a]), int(model.actuator_trnid[a, 0])
    if kind == _TRN_JOINT:
        joints, coefs = [target], [1.0]
        label = mujoco.mj_id2name(model, _OBJ.mjOBJ_JOINT, target) or f"joint {target}"
    elif kind == int(mujoco.mjtTrn.mjTRN_TENDON):
        first, count = int(model.tendon_adr[target]), int(model.tendon_num[target])
        wraps = range(first, first + count)
        if any(
            int(model.wrap_type[w]) != int(mujoco.mjtWrap.mjWRAP_JOINT) for w in wraps
        ):
            raise MappingError(
                f"{where}: actuator {name!r} drives a spatial tendon; only joints "
                "and fixed tendons are supported"
            )
        joints = [int(model.wrap_objid[w]) for w in wraps]
        coefs = [float(model.wrap_prm[w]) for w in wraps]
        label = mujoco.mj_id2name(model, _OBJ.mjOBJ_TENDON, target) or name
    else:
        raise MappingError(
            f"{where}: actuator {name!r} must act on a joint or a fixed tendon"
        )
    for j in joints:
        if int(model.jnt_type[j]) not in (_HINGE, _SLIDE):
            raise MappingError(
                f"{where}: the joints of {name!r} must be hinges or slides"
            )
    terms = tuple(
        (int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]), c)
        for j, c in zip(joints, coefs, strict=True)
    )
    return terms, label


def _output(model, entry, where: str) -> dict:
    """One output entry, checked against the model."""
    entry = check_keys(entry, _OUTPUT_KEYS, where)
    if "joint" not in entry and "actuator" not in entry:
        raise MappingError(f"{where}: give 'joint', 'actuator' or both")
    if "actuator" in entry:
        a = lookup(model, _OBJ.mjOBJ_ACTUATOR, entry["actuator"], f"{where}.actuator")
    if "joint" in entry:
        j = lookup(model, _OBJ.mjOBJ_JOINT, entry["joint"], f"{where}.joint")
        driving = [
            k
            for k in range(model.nu)
            if int(model.actuator_trntype[k]) == _TRN_JOINT
            and model.actuator_trnid[k, 0] == j
        ]
        if "actuator" not in entry:
            if len(driving) != 1:
                raise MappingError(
                    f"{where}: joint {entry['joint']!r} is driven by {len(driving)} "
                    "actuators; name the one with 'actuator'"
                )
            a = driving[0]
        elif a not in driving:
            raise MappingError(
                f"{where}: actuator {entry['actuator']!r} does not drive joint "
                f"{entry['joint']!r}"
            )
    name = mujoco.mj_id2name(model, _OBJ.mjOBJ_ACTUATOR, a) or f"actuator {a}"
    terms, joint_name = _transmission(model, a, name, where)
    mode = entry.get("mode", "position")
    filtered = int(model.actuator_dyntype[a]) != int(mujoco.mjtDyn.mjDYN_NONE)
    if filtered and mode == "torque":
        raise MappingError(
            f"{where}: actuator {name!r} has activation dynamics: only a position "
            "servo may (mode 'position')"
        )
    affine = (int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE))
    if (
        int(model.actuator_gaintype[a]) != int(mujoco.mjtGain.mjGAIN_FIXED)
        or int(model.actuator_biastype[a]) not in affine
    ):
        raise MappingError(f"{where}: actuator {name!r} must have an affine force")
    if mode not in ("position", "torque"):
        raise MappingError(f"{where}.mode: 'position' or 'torque', got {mode!r}")
    gain, bias = float(model.actuator_gainprm[a, 0]), model.actuator_biasprm[a, :3]
    torque = mode == "torque"
    if torque:
        for k in ("kp", "kd"):
            if k not in entry:
                raise MappingError(f"{where}: a torque output needs '{k}'")
    elif not is_position_servo(model, a):
        raise MappingError(
            f"{where}: actuator {name!r} is not a position servo (gain {gain:g}, "
            f"bias {bias[1]:g}); use mode 'torque' with kp and kd"
        )
    kp = number(entry.get("kp", gain), f"{where}.kp")
    sp = check_range(entry["setpoint_range"], f"{where}.setpoint_range") if (
        "setpoint_range" in entry) else (-math.inf, math.inf)  # fmt: skip
    limited = bool(model.actuator_ctrllimited[a])
    flimited = bool(model.actuator_forcelimited[a])
    return dict(
        names=joint_name,
        coordinate=terms,
        actuator=int(a),
        torque=torque,
        servo_kp=gain,
        kp=kp,
        kd=number(entry.get("kd", 0.0), f"{where}.kd"),
        ki=number(entry.get("ki", 0.0), f"{where}.ki"),
        out_scale=number(entry.get("scale", 1.0), f"{where}.scale"),
        out_offset=number(entry.get("offset", 0.0), f"{where}.offset"),
        setpoint_lo=sp[0],
        setpoint_hi=sp[1],
        ctrl_lo=float(model.actuator_ctrlrange[a, 0]) if limited else -math.inf,
        ctrl_hi=float(model.actuator_ctrlrange[a, 1]) if limited else math.inf,
        gear=float(model.actuator_gear[a, 0]),
        gain=gain,
        bias=tuple(float(b) for b in bias),
        force_lo=float(model.actuator_forcerange[a, 0]) if flimited else -math.inf,
        force_hi=float(model.actuator_forcerange[a, 1]) if flimited else math.inf,
    )


def _forward(model, entry, where="mapping.forward"):
    entry = check_keys(entry, {"joint", "sensor", "axis"}, where)
    if "axis" not in entry:
        source, index = entry_source(model, entry, where)
        if source == "qpos":
            j = lookup(model, _OBJ.mjOBJ_JOINT, entry["joint"], f"{where}.joint")
            if int(model.jnt_type[j]) != _SLIDE:
                raise MappingError(
                    f"{where}: joint {entry['joint']!r} is not a slide joint; for a "
                    "free joint give 'axis' [x, y, z]"
                )
        return source, (index,), (1.0,)
    axis = entry["axis"]
    if not isinstance(axis, list | tuple) or len(axis) != 3:
        raise MappingError(f"{where}.axis: expected [x, y, z], got {axis!r}")
    axis = tuple(number(a, f"{where}.axis") for a in axis)
    if ("joint" in entry) == ("sensor" in entry):
        raise MappingError(f"{where}: give exactly one of 'joint' and 'sensor'")
    if "joint" in entry:
        j = lookup(model, _OBJ.mjOBJ_JOINT, entry["joint"], f"{where}.joint")
        if int(model.jnt_type[j]) != _FREE:
            raise MappingError(f"{where}: 'axis' needs a free joint or a sensor")
        start = int(model.jnt_qposadr[j])
        return "qpos", (start, start + 1, start + 2), axis
    start = vector_address(model, entry["sensor"], f"{where}.sensor")
    return "sensor", (start, start + 1, start + 2), axis


def robot_map(model, mapping) -> RobotMap:
    """Check ``mapping`` (dict or JSON path) against ``model`` (MjModel, MJCF path or
    text) and return its :class:`RobotMap`. Raises :class:`MappingError` naming the
    entry at fault: a missing or unknown key, a name the model lacks (with the names
    it has), a component out of range, an actuator that cannot do what is asked."""
    model, mapping = load_model(model), load_mapping(mapping)
    check_keys(mapping, _TOP_KEYS, "mapping")
    outputs = [
        _output(model, e, f"mapping.outputs[{i}]")
        for i, e in enumerate(check_list(mapping, "outputs"))
    ]
    used = [o["actuator"] for o in outputs]
    if len(set(used)) != len(used):
        raise MappingError("mapping.outputs: an actuator is driven by two outputs")
    mass = float(np.sum(model.body_mass))
    signals = parse_sensors(
        model, check_list(mapping, "sensors", required=False, empty=True), mass * G
    )
    fall = []
    for i, e in enumerate(check_list(mapping, "fall", required=False, empty=True)):
        where = f"mapping.fall[{i}]"
        e = check_keys(e, _FALL_KEYS, where)
        if "range" not in e:
            raise MappingError(f"{where}: 'range' is missing")
        source, k = entry_source(model, e, where)
        fall.append((source, k, *check_range(e["range"], f"{where}.range")))
    if "forward" not in mapping:
        raise MappingError("mapping: 'forward' is missing")
    forward = _forward(model, mapping["forward"])
    push = check_keys(mapping.get("push", {}), {"body", "direction"}, "mapping.push")
    if "body" in push:
        body = lookup(model, _OBJ.mjOBJ_BODY, push["body"], "mapping.push.body")
    elif forward[0] == "qpos":
        joint = int(np.flatnonzero(model.jnt_qposadr <= forward[1][0])[-1])
        body = int(model.jnt_bodyid[joint])
    else:
        sensor = lookup(model, _OBJ.mjOBJ_SENSOR, mapping["forward"]["sensor"], "")
        body = int(model.sensor_objid[sensor])
    direction = push.get("direction", [1.0, 0.0, 0.0])
    if not isinstance(direction, list | tuple) or len(direction) != 3:
        raise MappingError(
            f"mapping.push.direction: expected [x, y, z], got {direction!r}"
        )
    substeps = mapping.get("substeps", 1)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise MappingError(
            f"mapping.substeps: expected an integer >= 1, got {substeps!r}"
        )
    fields = {k: tuple(o[k] for o in outputs) for k in outputs[0]}
    return RobotMap(
        **fields,
        sensor_names=signals.names,
        sensor_source=signals.sources,
        sensor_scale=signals.scales,
        sensor_function=signals.functions,
        fall=tuple(fall),
        forward=forward,
        push_body=body,
        push_direction=tuple(number(d, "mapping.push.direction") for d in direction),
        substeps=substeps,
        integral_limit=number(
            mapping.get("integral_limit", 0.2), "mapping.integral_limit", positive=True
        ),
        mass=mass,
        nu=int(model.nu),
    )


def initial_qpos(
    model: mujoco.MjModel, rmap: RobotMap, mapping: dict | None = None, setpoints=None
) -> np.ndarray:
    """``qpos (nq,)``: the mapping's keyframe (or the model's ``qpos0``) with the
    outputs' joints at the set points of the network's outputs ``setpoints (J,)``
    (``offset + scale y``) when given, then stood on the mapping's ``stand_on`` geom
    (module docstring)."""
    mapping = mapping or {}
    qpos = np.array(model.qpos0, np.float64)
    key = mapping.get("keyframe")
    if key is not None:
        qpos[:] = model.key_qpos[lookup(model, _OBJ.mjOBJ_KEY, key, "mapping.keyframe")]
    if setpoints is not None:
        setpoints = np.asarray(setpoints, np.float64)
        if setpoints.shape != (rmap.num_outputs,):
            raise MappingError(
                f"the controller has {setpoints.size} joints, the mapping "
                f"{rmap.num_outputs} outputs: train one for it (onn-jax control)"
            )
        scale, offset = np.asarray(rmap.out_scale), np.asarray(rmap.out_offset)
        for j, terms in enumerate(rmap.coordinate):
            if len(terms) == 1:  # a joint's own coordinate (a tendon's is left)
                qpos[terms[0][0]] = offset[j] + scale[j] * setpoints[j]
    if "stand_on" in mapping:
        qpos = _stand(model, qpos, mapping["stand_on"])
    return qpos


def _stand(model, qpos, entry, where="mapping.stand_on"):
    """``qpos`` moved along ``entry``'s coordinate until the nearest geom that can
    collide with ``entry["geom"]`` touches it."""
    entry = check_keys(entry, {"geom", "joint", "component"}, where)
    for k in ("geom", "joint"):
        if k not in entry:
            raise MappingError(f"{where}: '{k}' is missing")
    ground = lookup(model, _OBJ.mjOBJ_GEOM, entry["geom"], f"{where}.geom")
    index = joint_coordinate(model, entry, where)
    others = [
        g
        for g in range(model.ngeom)
        if g != ground
        and model.geom_bodyid[g] != model.geom_bodyid[ground]
        and (
            model.geom_contype[g] & model.geom_conaffinity[ground]
            or model.geom_contype[ground] & model.geom_conaffinity[g]
        )
    ]
    if not others:
        raise MappingError(f"{where}: no geom of the robot can touch {entry['geom']!r}")
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    gap = min(
        mujoco.mj_geomDistance(model, data, g, ground, 10.0, None) for g in others
    )
    qpos = qpos.copy()
    qpos[index] -= gap
    return qpos


def make_robot(
    model, mapping, *, qpos0=None, setpoints=None, impl: str = "jax"
) -> Robot:
    """A :class:`Robot` from ``model`` (MjModel, MJCF path or text) and ``mapping``
    (dict or JSON path), checked by :func:`robot_map`.

    ``qpos0 (nq,)``: the initial state; default the mapping's keyframe (or the
    model's ``qpos0``) with the outputs' joints at the set points of the network's
    first outputs ``setpoints (J,)`` when given. ``impl``: MJX's ``"jax"`` or
    ``"warp"`` implementation (the ``warp`` extra; built for NVIDIA GPUs, on a CPU a
    slow path for checks). The MJX model goes to this process's first local device
    (under ``jax.distributed`` MJX's default belongs to process 0).
    """
    import jax
    from mujoco import mjx

    model = load_model(model)
    mapping_dict = load_mapping(mapping)
    rmap = robot_map(model, mapping_dict)
    if qpos0 is None:
        qpos0 = initial_qpos(model, rmap, mapping_dict, setpoints)
    qpos0 = np.asarray(qpos0, np.float64)
    if qpos0.shape != (model.nq,):
        raise MappingError(f"qpos0 must have shape ({model.nq},), got {qpos0.shape}")
    if impl not in ("jax", "warp"):
        raise ValueError(f"impl must be 'jax' or 'warp', got {impl!r}")
    put = model
    if model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT:
        # MJX refuses geom pairs it cannot collide even where contacts are off (the
        # swimmer's): with none that can touch, it has none to refuse.
        put = copy.copy(model)
        put.geom_contype[:] = put.geom_conaffinity[:] = 0
    try:
        mjx_model = mjx.put_model(put, device=jax.local_devices()[0], impl=impl)
    except RuntimeError as err:
        if impl == "warp":
            raise ValueError(
                f"impl='warp' needs MJX's Warp implementation (pip install "
                f"'onn_jax[warp]'): {err}"
            ) from None
        raise
    return Robot(model, mjx_model, qpos0, rmap.mass, rmap)
