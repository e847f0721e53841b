"""Batched closed-loop rollouts of ONN controllers on the planar biped, in MuJoCo MJX.

Each control step ``k`` (period ``dt = spec.dt``, ``substeps`` physics steps inside):

    q*_k   = network_output(state_k)                        set points, Eq. 7
    I_k    = clip(I_{k-1} + (q*_k - q_k) dt, +-I_max)       integral of the PID
    u_k    = q*_k + (ki / kp) I_k                           position servo target
    physics: substeps of mjx.step with ctrl = u_k (the servo adds kp, kv: PD -> PID)
    s_k    = [gyro pitch rate (rad/s), left, right sole force / (m g)]
    P_x    = sum_s K_x[s] s_k  for x in (a, b, c)            sensory inputs, (J, N)
    state_{k+1} = network_step(state_k, Pa, Pb, Pc)         Eq. 1-3

so the gyro and the foot contacts reach the O-neurons through the gains ``K``
(:class:`FeedbackGains`, part of the controller's parameters). Zero gains are the open
loop exactly. Only running scalars leave the scan (:class:`WalkMetrics`); the stacked
``Data`` never does.

The loop is written once, :func:`closed_loop`: an engine is a reset and a control
step (:func:`mjx_engine` here, :func:`onn_jax.sim.cpu.c_engine` for MuJoCo's C
engine), and the controller's side, the set points, the PID, the sensors' inputs and
the measures, is the same code for both.

Walking fitness (docs/simulation.md): a rollout falls when the torso height or
pitch leaves its band or the state is not finite; it is then frozen as dead, and every
metric counts only the steps before that. ``distance`` is the torso's forward travel
while alive, ``effort`` is ``sum |tau . qdot| dt`` over the leg servos, and the cost of
transport is ``effort / (m g distance)``. The combined score, higher is better, is

    score = distance - w_fall (1 - alive_fraction) - w_track tracking_rmse
            - w_cot min(CoT, 10)

with the weights of :class:`RolloutConfig` (defaults 1 m, 1 m/rad, 0.01 m): a fall
costs as much as a metre of walking, so a controller that walks beats one that falls.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax import Array
from mujoco import mjx

from onn_jax.dynamics import network_init, network_output, network_step
from onn_jax.network import NetworkSpec, NeuronInputs, ONNParams
from onn_jax.sim.model import SENSORS, BipedConfig, biped_model, standing_qpos

G = 9.81


class FeedbackGains(NamedTuple):
    """Gains from the sensors to the neurons' inputs: ``pa, pb, pc`` each
    ``(S, J, N)`` with ``S = 3`` sensors (:data:`onn_jax.sim.model.SENSORS`)."""

    pa: Array
    pb: Array
    pc: Array

    @staticmethod
    def zeros(spec: NetworkSpec, batch: tuple[int, ...] = (), dtype=jnp.float32):
        shape = batch + (len(SENSORS), spec.num_joints, spec.neurons_per_joint)
        return FeedbackGains(*(jnp.zeros(shape, dtype) for _ in range(3)))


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
    def random(key: Array, batch: int, max_force: float, horizon: float, duration=0.1):
        """``batch`` pushes of uniform force in ``+-max_force`` (N) at uniform times
        in ``[1 s, horizon - 1 s]`` (for horizons under 4 s, the middle half)."""
        if max_force < 0 or horizon <= 0 or duration < 0:
            raise ValueError("max_force and duration must be >= 0, horizon > 0")
        kf, kt = jax.random.split(key)
        lo, hi = min(1.0, horizon / 4), max(horizon - 1.0, 3 * horizon / 4)
        force = jax.random.uniform(kf, (batch,), minval=-max_force, maxval=max_force)
        start = jax.random.uniform(kt, (batch,), minval=lo, maxval=hi)
        return Push(force, start, jnp.full((batch,), duration))


class WalkMetrics(NamedTuple):
    """Per-rollout walking measures (each ``batch``-shaped)."""

    distance: Array  # m, torso forward travel while alive
    time_alive: Array  # s
    fell: Array  # bool
    tracking_rmse: Array  # rad, joint angle vs set point while alive
    effort: Array  # J, sum |tau qdot| dt while alive
    cost_of_transport: Array  # effort / (m g distance)
    score: Array  # combined, higher is better (module docstring)


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
    """Static rollout settings.

    Attributes:
      model: the biped's :class:`onn_jax.sim.model.BipedConfig`.
      height_band: torso-frame height band (m); outside it the biped has fallen.
      max_pitch: largest torso pitch (rad) before it counts as fallen.
      integral_limit: anti-windup bound of the PID integral (rad s).
      w_fall, w_track, w_cot: weights of the combined score.
    """

    model: BipedConfig = dataclasses.field(default_factory=BipedConfig)
    height_band: tuple[float, float] = (0.22, 0.45)
    max_pitch: float = 0.6
    integral_limit: float = 0.2
    w_fall: float = 1.0
    w_track: float = 1.0
    w_cot: float = 0.01


class Biped(NamedTuple):
    """What a rollout needs: the C and MJX models, the initial qpos, the mass."""

    model: mujoco.MjModel
    mjx_model: mjx.Model
    qpos0: np.ndarray
    mass: float


def make_biped(
    initial_joints, config: RolloutConfig = RolloutConfig(), impl: str = "jax"
) -> Biped:
    """Load the model and stand it on the floor at ``initial_joints (6,)`` (rad).

    The MJX model goes to this process's first local device: MJX's default is
    ``jax.devices()[0]``, which under ``jax.distributed`` belongs to process 0 only.
    """
    m = biped_model(config.model)
    return Biped(
        m,
        mjx.put_model(m, device=jax.local_devices()[0], impl=impl),
        standing_qpos(m, np.asarray(initial_joints)),
        float(np.sum(m.body_mass)),
    )


def prepare_rollout(spec, config, biped, params, num_steps, gains):
    """Checks shared by both backends; returns float32 ``params`` and ``gains``."""
    control_dt = float(biped.model.opt.timestep) * config.model.substeps
    if abs(control_dt - spec.dt) > 1e-9:
        raise ValueError(
            f"the control period timestep * substeps = {control_dt} s must equal the "
            f"network's dt = {spec.dt} s (build the biped and the rollout from the "
            "same RolloutConfig)"
        )
    if spec.num_joints != 6:
        raise ValueError(f"the biped has 6 joints; spec has {spec.num_joints}")
    if isinstance(num_steps, bool) or int(num_steps) != num_steps or num_steps < 1:
        raise ValueError(f"num_steps must be a positive integer, got {num_steps!r}")
    params = ONNParams(*(jnp.asarray(x, jnp.float32) for x in params))
    shape = (spec.num_joints, spec.neurons_per_joint)
    if params.w.ndim != 3 or params.w.shape[1:] != shape:
        raise ValueError(
            f"params.w must have shape (B, {shape[0]}, {shape[1]}), got "
            f"{params.w.shape}"
        )
    if gains is None:
        gains = FeedbackGains.zeros(spec, (params.w.shape[0],))
    return params, gains


def sensor_signals(sensordata: Array, mass: float) -> Array:
    """``(3,)`` from ``sensordata``: gyro pitch rate, soles' force over ``m g``."""
    return jnp.stack(
        [sensordata[1], sensordata[3] / (mass * G), sensordata[4] / (mass * G)]
    )


def feedback_inputs(gains: FeedbackGains, signals: Array) -> NeuronInputs:
    """``P = sum_s K[s] signal_s`` for Pa, Pb and Pc, each ``(J, N)``."""
    return NeuronInputs(*(jnp.tensordot(signals, k, axes=1) for k in gains))


class Accumulator(NamedTuple):
    """The running measures of a batch of rollouts, each ``(B,)``."""

    alive: Array
    steps: Array
    x_last: Array
    sq_err: Array
    effort: Array


class Observation(NamedTuple):
    """What an engine gives back after a control step: ``qpos (B, nq)``, ``qvel (B,
    nv)`` and ``sensordata (B, ns)``."""

    qpos: Array
    qvel: Array
    sensordata: Array


class ControlState(NamedTuple):
    """The controller's side of a batch of rollouts: the network states, the PID
    integral ``(B, 6)`` and the running measures."""

    net: object
    integral: Array
    acc: Accumulator


def is_alive(config: RolloutConfig, qpos) -> Array:
    """Not fallen, for ``qpos (..., nq)``: finite, torso height and pitch in band."""
    lo, hi = config.height_band
    return (
        jnp.all(jnp.isfinite(qpos), axis=-1)
        & (qpos[..., 1] > lo)
        & (qpos[..., 1] < hi)
        & (jnp.abs(qpos[..., 2]) < config.max_pitch)
    )


def finish_metrics(
    config: RolloutConfig, acc: Accumulator, x0, mass, dt, num_steps
) -> WalkMetrics:
    steps = jnp.maximum(acc.steps, 1)
    distance = acc.x_last - x0
    cot = acc.effort / (mass * G * jnp.maximum(jnp.abs(distance), 1e-3))
    rmse = jnp.sqrt(acc.sq_err / (6 * steps))
    alive_fraction = acc.steps / num_steps
    score = (
        distance
        - config.w_fall * (1.0 - alive_fraction)
        - config.w_track * rmse
        - config.w_cot * jnp.minimum(cot, 10.0)
    )
    return WalkMetrics(
        distance=distance,
        time_alive=acc.steps * dt,
        fell=~acc.alive,
        tracking_rmse=rmse,
        effort=acc.effort,
        cost_of_transport=cot,
        score=score,
    )


def servo_torque(cfg: BipedConfig, ctrl, q, qdot):
    """The ``<position>`` servos' torque: ``clip(kp (u - q) - kv qdot, +-limit)``."""
    tau = cfg.kp * (ctrl - q) - cfg.kv * qdot
    return jnp.clip(tau, -cfg.torque_limit, cfg.torque_limit)


def control(config: RolloutConfig, setpoint, q, integral, dt):
    """PID: the integral term shifts the PD servo's target (module docstring)."""
    lim = config.integral_limit
    integral = jnp.clip(integral + (setpoint - q) * dt, -lim, lim)
    ki_over_kp = config.model.ki / config.model.kp
    return setpoint + ki_over_kp * integral, integral


@functools.partial(jax.jit, static_argnums=(0, 1))
def _act(spec, config, params, push, ctl: ControlState, obs: Observation, k):
    """Set points ``(B, 6)``, servo targets ``(B, 6)`` and the push force ``(B,)`` of
    control step ``k``, and the integral they leave."""

    def one(p, net, q, integral, force, start, duration):
        setpoint = network_output(spec, p, net)
        ctrl, integral = control(config, setpoint, q, integral, spec.dt)
        t = k * spec.dt
        pushing = (t >= start) & (t < start + duration)
        return setpoint, ctrl, integral, jnp.where(pushing, force, 0.0)

    q = jnp.asarray(obs.qpos, jnp.float32)[:, 3:]
    setpoint, ctrl, integral, force = jax.vmap(one)(
        params, ctl.net, q, ctl.integral, *push
    )
    return setpoint, ctrl, force, ctl._replace(integral=integral)


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _observe(spec, config, mass, params, gains, ctl, setpoint, ctrl, before, after):
    """The network states after a control step, with the sensors' inputs, and the
    measures with this step counted where the rollout is still up."""
    q = jnp.asarray(before.qpos, jnp.float32)[:, 3:]
    qpos, qvel, sensordata = (jnp.asarray(x, jnp.float32) for x in after)

    def step(p, g, net, s):
        return network_step(spec, p, net, feedback_inputs(g, sensor_signals(s, mass)))

    net = jax.vmap(step)(params, gains, ctl.net, sensordata)
    acc = ctl.acc
    alive = acc.alive & is_alive(config, qpos)
    tau = servo_torque(config.model, ctrl, qpos[:, 3:], qvel[:, 3:])
    power = jnp.sum(jnp.abs(tau * qvel[:, 3:]), axis=-1)
    acc = Accumulator(
        alive=alive,
        steps=acc.steps + alive,
        x_last=jnp.where(alive, qpos[:, 0], acc.x_last),
        sq_err=jnp.where(
            alive, acc.sq_err + jnp.sum((setpoint - q) ** 2, -1), acc.sq_err
        ),
        effort=jnp.where(alive, acc.effort + power * spec.dt, acc.effort),
    )
    return ControlState(net, ctl.integral, acc)


def closed_loop(
    spec, config, mass, params, gains, push, num_steps, physics, start, *, record, scan
):
    """The rollout loop of every engine, written once (module docstring).

    An engine is ``start = (state, Observation)``, its reset of ``B`` rollouts, and
    ``physics(state, ctrl (B, 6), force (B,)) -> (state, Observation)``, one control
    step. ``scan``: the loop is traced (a ``lax.scan``, for an engine in JAX) or run
    from the host (for the C engine). ``push`` fields are ``(B,)``. Returns the
    :class:`WalkMetrics` ``(B,)`` and, with ``record``, ``(qpos (B, num_steps, nq),
    setpoints (B, num_steps, 6))`` (else None).
    """
    state, obs = start
    batch = params.w.shape[0]
    net = jax.vmap(lambda p: network_init(spec, p))(params)
    x0 = jnp.asarray(obs.qpos, jnp.float32)[:, 0]
    zero = jnp.zeros(batch, jnp.float32)
    acc = Accumulator(
        jnp.ones(batch, bool), jnp.zeros(batch, jnp.int32), x0, zero, zero
    )
    ctl = ControlState(net, jnp.zeros((batch, 6), jnp.float32), acc)

    def body(carry, k):
        state, obs, ctl = carry
        setpoint, ctrl, force, ctl = _act(spec, config, params, push, ctl, obs, k)
        state, new = physics(state, ctrl, force)
        ctl = _observe(spec, config, mass, params, gains, ctl, setpoint, ctrl, obs, new)
        return (state, new, ctl), (new.qpos, setpoint) if record else None

    carry = (state, obs, ctl)
    if scan:
        carry, trace = jax.lax.scan(body, carry, jnp.arange(num_steps))
    else:
        trace = []
        for k in range(num_steps):
            carry, out = body(carry, k)
            trace.append(out)
        trace = jax.tree.map(lambda *x: np.stack(x), *trace) if record else None
    acc = carry[2].acc
    metrics = finish_metrics(config, acc, x0, mass, spec.dt, num_steps)
    if record:  # step-major from the loop: rollout-major as documented
        swap = jnp.swapaxes if scan else np.swapaxes  # the C engine's stay float64
        trace = jax.tree.map(lambda x: swap(x, 0, 1), trace)
    return metrics, trace


def mjx_engine(biped_mjx, qpos0, batch: int, substeps: int):
    """MJX as an engine of :func:`closed_loop`: its reset and its control step."""
    data = mjx.make_data(biped_mjx)
    data = data.replace(qpos=jnp.asarray(qpos0, jnp.float32), ctrl=qpos0[3:])
    data = mjx.forward(biped_mjx, data)
    data = jax.tree.map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), data)
    torso = 1  # body id of the torso (world is 0)

    def one(d, ctrl, force):
        xfrc = jnp.zeros_like(d.xfrc_applied).at[torso, 0].set(force)
        d = d.replace(ctrl=ctrl, xfrc_applied=xfrc)
        return jax.lax.fori_loop(0, substeps, lambda _, x: mjx.step(biped_mjx, x), d)

    def physics(d, ctrl, force):
        d = jax.vmap(one)(d, ctrl, force)
        return d, Observation(d.qpos, d.qvel, d.sensordata)

    return (data, Observation(data.qpos, data.qvel, data.sensordata)), physics


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3, 6))
def _rollout_jit(
    spec, config, num_steps, record, biped_mjx, qpos0, mass, params, gains, push
):
    batch = params.w.shape[0]
    start, physics = mjx_engine(biped_mjx, qpos0, batch, config.model.substeps)
    push = Push(*(jnp.broadcast_to(x, (batch,)) for x in push))
    metrics, trace = closed_loop(
        spec, config, mass, params, gains, push, num_steps, physics, start,
        record=record, scan=True,
    )  # fmt: skip
    return (metrics, trace) if record else metrics


def rollout(
    biped: Biped,
    spec: NetworkSpec,
    params: ONNParams,
    num_steps: int,
    gains: FeedbackGains | None = None,
    push: Push | None = None,
    config: RolloutConfig = RolloutConfig(),
    *,
    record: bool = False,
):
    """Closed-loop MJX rollouts of a batch of controllers on the biped.

    Args:
      biped: from :func:`make_biped`.
      spec: the controller network (6 joints; ``dt`` = the control period).
      params: ``ONNParams`` with one batch axis ``B``.
      num_steps: control steps (static); the horizon is ``num_steps * spec.dt``.
      gains: :class:`FeedbackGains` with the same batch axis, or None (open loop:
        zero gains, which leave the network's inputs exactly zero).
      push: :class:`Push` with scalar or ``(B,)`` fields, or None.
      config: :class:`RolloutConfig` (static).
      record: also return ``(qpos (B, num_steps, nq), setpoints (B, num_steps,
        6))`` after and before every control step (for tests and rendering; the
        metrics alone keep memory flat in ``num_steps``).

    Returns:
      :class:`WalkMetrics`, each field ``(B,)``; with ``record`` a pair.
    """
    params, gains = prepare_rollout(spec, config, biped, params, num_steps, gains)
    push = Push.none() if push is None else Push(*(jnp.asarray(x) for x in push))
    return _rollout_jit(
        spec,
        config,
        int(num_steps),
        bool(record),
        biped.mjx_model,
        jnp.asarray(biped.qpos0, jnp.float32),
        biped.mass,
        params,
        gains,
        push,
    )
