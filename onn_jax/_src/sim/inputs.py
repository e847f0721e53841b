"""What a rollout takes besides the network: the feedback gains, the pushes and the
initial states.

The robot's ``S`` mapped signals ``s`` (sensors' values, joints' coordinates or
velocities, scaled: :mod:`sim.robot`) reach the controller two ways:

    P_x = sum_s K_x[s] s        x in (a, b, c): the O-neurons' inputs, (J, N)
    q*  += sum_s K_q[s] s       the set points directly: a postural reflex, (J,)

with ``K_x`` of shape ``(S, J, N)`` and ``K_q`` of ``(S, J)`` (:class:`FeedbackGains`;
zero gains are the open loop exactly). A second mode, for getting up, may take over the
set points where the state says so:

    g   = sigmoid(sum_s w_g[s] s + c_g)                      the gate, in (0, 1)
    q*  = (1 - g) q* + g (r_0 + sum_s K_r[s] s)              a linear recovery law

with ``w_g (S,)``, ``c_g ()``, ``K_r (S, J)`` and ``r_0 (J,)`` (the gains' ``gate``,
``gate_bias``, ``recover`` and ``recover_bias``; None, the default: one mode, ``g =
0``). The network keeps running underneath, so the rhythm resumes where the gate
closes. A :class:`Push` is a force on the mapping's
push body along its direction, from ``start`` for ``duration``. A :class:`Start` is
each rollout's initial ``(qpos, qvel)``; :meth:`Start.noisy` draws the robot's pose
with uniform noise ``+-noise`` on every joint coordinate (quaternions left unit) and
velocity, the control suite's "upright start".
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax import Array

from onn_jax._src.network import NetworkSpec, NeuronInputs
from onn_jax._src.sim.model import SENSORS


class FeedbackGains(NamedTuple):
    """Gains from the sensors to the neurons' inputs: ``pa, pb, pc`` each
    ``(S, J, N)`` for the robot's ``S`` mapped sensors (the biped's three:
    :data:`sim.model.SENSORS`), and to the set points: ``setpoint (S, J)``,
    in the network's output units per sensor unit (None: zero). The get-up mode
    (module docstring): ``recover (S, J)``, ``recover_bias (J,)``, ``gate (S,)``
    and ``gate_bias ()``, all four or none."""

    pa: Array
    pb: Array
    pc: Array
    setpoint: Array | None = None
    recover: Array | None = None
    recover_bias: Array | None = None
    gate: Array | None = None
    gate_bias: Array | None = None

    @property
    def has_mode(self) -> bool:
        """Whether the gains hold the get-up mode (module docstring)."""
        return self.recover is not None

    @staticmethod
    def zeros(
        spec: NetworkSpec,
        batch: tuple[int, ...] = (),
        dtype=jnp.float32,
        num_sensors: int = len(SENSORS),
    ):
        shape = batch + (num_sensors, spec.num_joints, spec.neurons_per_joint)
        return FeedbackGains(
            *(jnp.zeros(shape, dtype) for _ in range(3)), jnp.zeros(shape[:-1], dtype)
        )


class Push(NamedTuple):
    """A horizontal push on the torso: force (N, along x) from ``start`` (s) for
    ``duration`` (s). Batch the fields to push every rollout differently."""

    force: Array
    start: Array
    duration: Array

    @staticmethod
    def none():
        return Push(jnp.zeros(()), jnp.zeros(()), jnp.zeros(()))

    @staticmethod
    def random(
        key: Array,
        batch: int,
        max_force: float,
        horizon: float,
        duration=0.1,
        fixed: bool = False,
    ):
        """``batch`` pushes of uniform force in ``+-max_force`` (N) at uniform times
        in ``[1 s, horizon - 1 s]`` (for horizons under 4 s, the middle half); with
        ``fixed``, of exactly ``max_force`` forwards or backwards (even odds)."""
        if max_force < 0 or horizon <= 0 or duration < 0:
            raise ValueError("max_force and duration must be >= 0, horizon > 0")
        kf, kt = jax.random.split(key)
        lo, hi = min(1.0, horizon / 4), max(horizon - 1.0, 3 * horizon / 4)
        if fixed:
            force = max_force * jax.random.rademacher(kf, (batch,), jnp.float32)
        else:
            force = jax.random.uniform(
                kf, (batch,), minval=-max_force, maxval=max_force
            )
        start = jax.random.uniform(kt, (batch,), minval=lo, maxval=hi)
        return Push(force, start, jnp.full((batch,), duration))


class Start(NamedTuple):
    """Each rollout's initial state: ``qpos (B, nq)`` and ``qvel (B, nv)`` (or
    unbatched, ``(nq,)`` and ``(nv,)``, shared by all)."""

    qpos: Array
    qvel: Array

    @staticmethod
    def rest(robot):
        """The robot's own initial pose (``robot.qpos0``), at rest."""
        return Start(np.asarray(robot.qpos0), np.zeros(robot.model.nv))

    @staticmethod
    def noisy(key: Array, robot, batch: int, noise: float):
        """``batch`` starts: ``robot.qpos0`` plus uniform noise in ``+-noise`` on every
        coordinate of a hinge, slide or free joint's position (a quaternion is left
        as it is: noise there would not be a rotation), and velocities uniform in
        ``+-noise``."""
        if noise < 0 or batch < 1:
            raise ValueError(f"noise must be >= 0 and batch >= 1, got {noise}, {batch}")
        model = robot.model
        free = np.ones(model.nq, bool)
        for j in range(model.njnt):
            adr, kind = model.jnt_qposadr[j], model.jnt_type[j]
            if kind == mujoco.mjtJoint.mjJNT_FREE:
                free[adr + 3 : adr + 7] = False
            elif kind == mujoco.mjtJoint.mjJNT_BALL:
                free[adr : adr + 4] = False
        kq, kv = jax.random.split(key)
        dq = jax.random.uniform(kq, (batch, model.nq), minval=-noise, maxval=noise)
        dv = jax.random.uniform(kv, (batch, model.nv), minval=-noise, maxval=noise)
        qpos = jnp.asarray(robot.qpos0, jnp.float32) + dq * jnp.asarray(free)
        return Start(qpos, dv)

    @staticmethod
    def of(robot, start, batch: int, host: bool = False):
        """``start`` (a :class:`Start` or a ``(qpos, qvel)`` pair; None: the robot
        at rest) with both fields broadcast to ``(batch, nq)`` and ``(batch, nv)``:
        float32 JAX arrays, or float64 NumPy ones with ``host`` (the C engine's); a
        clear error where a shape is not the robot's."""
        start = Start.rest(robot) if start is None else Start(*start)
        sizes = (robot.model.nq, robot.model.nv)
        out = []
        for name, x, n in zip(start._fields, start, sizes, strict=True):
            x = np.asarray(x, np.float64) if host else jnp.asarray(x, jnp.float32)
            if x.shape not in ((n,), (batch, n)):
                raise ValueError(
                    f"start.{name} must have shape ({n},) or ({batch}, {n}), "
                    f"got {x.shape}"
                )
            out.append((np if host else jnp).broadcast_to(x, (batch, n)))
        return Start(*out)


MODE_FIELDS = ("recover", "recover_bias", "gate", "gate_bias")


def check_mode(gains: FeedbackGains, batch: tuple[int, ...], where: str, prefix: str):
    """Raise ValueError unless ``gains`` hold all four arrays of the get-up mode or
    none, each of its shape (a leading ``batch``; ``S`` and ``J`` from
    ``gains.setpoint``); messages name ``where`` and each array as ``prefix +
    field``."""
    present = [k for k in MODE_FIELDS if getattr(gains, k) is not None]
    if not present:
        return
    if len(present) < len(MODE_FIELDS):
        absent = [prefix + k for k in MODE_FIELDS if k not in present]
        raise ValueError(f"{where} holds part of a get-up mode but lacks {absent}")
    sensors, joints = jnp.shape(gains.setpoint)[-2:]
    shapes = [(sensors, joints), (joints,), (sensors,), ()]
    for name, shape in zip(MODE_FIELDS, shapes, strict=True):
        got = tuple(jnp.shape(getattr(gains, name)))
        if got != batch + shape:
            raise ValueError(
                f"{where}: {prefix}{name} has shape {got}; {sensors} sensors and "
                f"{joints} joints give {batch + shape}"
            )


def mode_setpoints(gains: FeedbackGains, y: Array, signals: Array) -> Array:
    """One rollout's set points ``(J,)`` in network output units: ``y`` (the network's
    output plus the reflex) where the gains hold no get-up mode, else ``(1 - g) y + g
    (r_0 + s K_r)`` with the gate ``g = sigmoid(s . w_g + c_g)`` (module docstring)."""
    if not gains.has_mode:
        return y
    g = jax.nn.sigmoid(signals @ gains.gate + gains.gate_bias)
    return (1 - g) * y + g * (gains.recover_bias + signals @ gains.recover)


def feedback_inputs(gains: FeedbackGains, signals: Array) -> NeuronInputs:
    """``P = sum_s K[s] signal_s`` for Pa, Pb and Pc, each ``(J, N)``."""
    return NeuronInputs(
        *(jnp.tensordot(signals, k, axes=1) for k in (gains.pa, gains.pb, gains.pc))
    )
