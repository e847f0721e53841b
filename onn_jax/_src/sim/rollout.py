"""Batched closed-loop rollouts of ONN controllers on a robot, on MJX or MuJoCo's C
engine.

A robot is an MJCF model with a mapping (:mod:`sim.robot`); the project's
planar biped is one (:func:`make_biped`). Each control step ``k`` (period ``dt =
spec.dt``, ``substeps`` physics steps inside), for the mapped joints ``q``:

    q*_k   = clip(offset + scale (network_output(state_k)      set points, Eq. 7,
                  + sum_s K_q[s] s_{k-1}), setpoint range)      with a reflex term
             (blended with the get-up mode's where the gains hold one: sim.inputs)
    I_k    = clip(I_{k-1} + (q*_k - q_k) dt, +-I_max)           integral of the PID
    u_k    = q*_k + (ki / kp_servo) I_k                         position servos, or
    u_k    = kp (q*_k - q_k) - kd qdot_k + ki I_k               torque motors
    physics: substeps of the engine with ctrl = clip(u_k, ctrlrange)
    s_k    = the mapped sensors' values, scaled (the biped: gyro pitch rate in
             rad/s, each sole's force over m g)
    P_x    = sum_s K_x[s] s_k  for x in (a, b, c)              sensory inputs, (J, N)
    state_{k+1} = network_step(state_k, Pa, Pb, Pc)           Eq. 1-3

so the sensors reach the O-neurons through the gains ``K`` (:class:`FeedbackGains`,
part of the controller's parameters), and, through ``K_q``, the set points directly
(a postural reflex beside the oscillation: the torso's pitch straight into the
hips, say), from the signals of the state the step starts from (``s_{-1}``: the
initial state's). Zero gains are the open loop exactly. Only running scalars leave
the scan (:class:`WalkMetrics`); the stacked ``Data`` never does.

The loop is written once, :func:`closed_loop`, against the engine contract of
:mod:`sim.engine` (``reset(start)``, ``step(state, action)``): the controller's side,
the set points, the PID, the sensors' inputs and the measures, is the same code for
MJX, MuJoCo's C engine and dm_control; :func:`rollout` is the one entry point for the
first two.

Walking fitness (docs/simulation.md): a rollout falls when one of the mapping's
conditions fails (the biped: its torso height or pitch leaves its band) or the state
is not finite; it is then frozen as dead, and every metric counts only the steps
before that. ``distance`` is the forward travel while alive, ``effort`` is the
mapped actuators' ``sum |f v| dt``, and the cost of transport is ``effort / (m g
distance)``. The combined score, higher is better, is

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
import numpy as np
from jax import Array
from mujoco import mjx

from onn_jax._src.dynamics import network_init, network_output, network_step
from onn_jax._src.memory import compile_checked
from onn_jax._src.network import NetworkSpec, ONNParams
from onn_jax._src.sim.engine import Action, MJXEngine, Observation, State
from onn_jax._src.sim.inputs import (
    FeedbackGains,
    Push,
    Start,
    check_mode,
    feedback_inputs,
    mode_setpoints,
)
from onn_jax._src.sim.model import (
    BipedConfig,
    biped_mapping,
    biped_model,
)
from onn_jax._src.sim.robot import G, Robot, RobotMap, make_robot
from onn_jax._src.sim.signals import sensor_signals
from onn_jax._src.training.config import ENGINES


class WalkMetrics(NamedTuple):
    """Per-rollout walking measures (each ``batch``-shaped)."""

    distance: Array  # m, torso forward travel while alive
    time_alive: Array  # s
    fell: Array  # bool
    tracking_rmse: Array  # rad, joint angle vs set point while alive
    effort: Array  # J, sum |tau qdot| dt while alive
    cost_of_transport: Array  # effort / (m g distance)
    score: Array  # combined, higher is better (module docstring)
    task_return: Array  # sum of a task's reward while alive (0 without a task)


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
    """Static rollout settings.

    Attributes:
      model: the biped's :class:`onn_jax.sim.BipedConfig`.
      height_band: torso-frame height band (m); outside it the biped has fallen.
      max_pitch: largest torso pitch (rad) before it counts as fallen.
      integral_limit: anti-windup bound of the PID integral (rad s).
      w_fall, w_track, w_cot: weights of the combined score (any robot).

    ``model``, ``height_band``, ``max_pitch`` and ``integral_limit`` make the
    biped's mapping in :func:`make_biped`; another robot's mapping states its own.
    """

    model: BipedConfig = dataclasses.field(default_factory=BipedConfig)
    height_band: tuple[float, float] = (0.22, 0.45)
    max_pitch: float = 0.6
    integral_limit: float = 0.2
    w_fall: float = 1.0
    w_track: float = 1.0
    w_cot: float = 0.01


def make_biped(
    initial_joints, config: RolloutConfig = RolloutConfig(), impl: str = "jax"
) -> Robot:
    """The planar biped as a :class:`onn_jax.sim.Robot`, standing on the floor
    at ``initial_joints (6,)`` (rad); ``impl`` as in
    :func:`onn_jax.sim.make_robot`."""
    m = biped_model(config.model)
    mapping = biped_mapping(
        config.model, config.height_band, config.max_pitch, config.integral_limit
    )
    return make_robot(m, mapping, setpoints=np.asarray(initial_joints), impl=impl)


def check_network(spec: NetworkSpec, robot: Robot) -> None:
    """Raise ValueError unless ``spec`` has the robot's outputs as joints and its
    control period (``timestep x substeps``) as ``dt``."""
    rmap = robot.map
    if spec.num_joints != rmap.num_outputs:
        raise ValueError(
            f"the robot's mapping has {rmap.num_outputs} outputs and the network "
            f"{spec.num_joints} joints"
        )
    control_dt = float(robot.model.opt.timestep) * rmap.substeps
    if abs(control_dt - spec.dt) > 1e-9:
        raise ValueError(
            f"the control period timestep x substeps = {control_dt:g} s must equal "
            f"the network's dt = {spec.dt:g} s (set substeps in the mapping, or "
            "build the network for that period)"
        )


def prepare_rollout(spec, config, robot, params, num_steps, gains):
    """Checks shared by both engines; returns float32 ``params`` and ``gains``."""
    rmap = robot.map
    check_network(spec, robot)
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
        gains = FeedbackGains.zeros(
            spec, (params.w.shape[0],), num_sensors=rmap.num_sensors
        )
    want = (params.w.shape[0], rmap.num_sensors, *shape)
    if any(tuple(jnp.shape(g)) != want for g in gains[:3]):
        raise ValueError(
            f"gains pa, pb and pc must each have shape {want} (batch, the mapping's "
            f"{rmap.num_sensors} sensors, joints, neurons), got "
            f"{[tuple(jnp.shape(g)) for g in gains[:3]]}"
        )
    setpoint = gains.setpoint
    if setpoint is None:
        setpoint = jnp.zeros(want[:-1], jnp.float32)
    elif tuple(jnp.shape(setpoint)) != want[:-1]:
        raise ValueError(
            f"gains.setpoint must have shape {want[:-1]} (batch, sensors, joints), "
            f"got {tuple(jnp.shape(setpoint))}"
        )
    gains = gains._replace(setpoint=setpoint)
    check_mode(gains, want[:1], "gains", "gains.")
    return params, FeedbackGains(
        *(None if g is None else jnp.asarray(g, jnp.float32) for g in gains)
    )


class Accumulator(NamedTuple):
    """The running measures of a batch of rollouts, each ``(B,)``."""

    alive: Array
    steps: Array
    x_last: Array
    sq_err: Array
    effort: Array
    task_return: Array


class ControlState(NamedTuple):
    """The controller's side of a batch of rollouts: the network states, the PID
    integral ``(B, J)`` and the running measures."""

    net: object
    integral: Array
    acc: Accumulator


def finish_metrics(
    config: RolloutConfig, rmap: RobotMap, acc: Accumulator, x0, dt, num_steps
) -> WalkMetrics:
    steps = jnp.maximum(acc.steps, 1)
    distance = acc.x_last - x0
    cot = acc.effort / (rmap.mass * G * jnp.maximum(jnp.abs(distance), 1e-3))
    rmse = jnp.sqrt(acc.sq_err / (rmap.num_outputs * steps))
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
        task_return=acc.task_return,
    )


def _per_output(rmap: RobotMap, name: str) -> Array:
    return jnp.asarray(getattr(rmap, name), jnp.float32)


def actuator_power(rmap: RobotMap, u, q, qdot) -> Array:
    """``|f v| (..., J)``: MuJoCo's affine actuator force ``f = clip(g u + b0 + b1 L
    + b2 v, forcerange)`` of the mapped actuators, with ``L = gear q``, ``v = gear
    qdot`` (``u`` already inside the control range)."""
    gear = _per_output(rmap, "gear")
    bias = jnp.asarray(rmap.bias, jnp.float32)
    length, velocity = gear * q, gear * qdot
    f = _per_output(rmap, "gain") * u + bias[:, 0] + bias[:, 1] * length
    f = f + bias[:, 2] * velocity
    f = jnp.clip(f, _per_output(rmap, "force_lo"), _per_output(rmap, "force_hi"))
    return jnp.abs(f * velocity)


def control(rmap: RobotMap, setpoint, q, qdot, integral, dt):
    """The actuators' controls ``u (..., J)`` for the set points, and the new PID
    integral (module docstring); ``u`` is inside the actuators' control ranges."""
    lim = rmap.integral_limit
    integral = jnp.clip(integral + (setpoint - q) * dt, -lim, lim)
    ki = _per_output(rmap, "ki")
    servo = setpoint + ki / _per_output(rmap, "servo_kp") * integral
    motor = _per_output(rmap, "kp") * (setpoint - q) - _per_output(rmap, "kd") * qdot
    u = jnp.where(jnp.asarray(rmap.torque), motor + ki * integral, servo)
    return jnp.clip(
        u, _per_output(rmap, "ctrl_lo"), _per_output(rmap, "ctrl_hi")
    ), integral


def output_coordinates(rmap: RobotMap, qpos, qvel) -> tuple[Array, Array]:
    """The lengths the mapped actuators drive and their rates, ``q, qdot (..., J)``,
    from ``qpos (..., nq)`` and ``qvel (..., nv)`` (float32): a joint's coordinate, or
    a fixed tendon's weighted sum (:meth:`RobotMap.coordinate_terms`). A gather and a
    short sum, not a matrix product, so a joint's coordinate comes through exactly."""
    iq, iv, c = rmap.coordinate_terms()
    c = jnp.asarray(c, jnp.float32)
    qpos = jnp.asarray(qpos, jnp.float32)
    qvel = jnp.asarray(qvel, jnp.float32)
    return jnp.sum(qpos[..., iq] * c, -1), jnp.sum(qvel[..., iv] * c, -1)


def _joints(rmap: RobotMap, obs: Observation):
    """The mapped outputs' ``q, qdot (B, J)`` of an observation, float32."""
    return output_coordinates(rmap, obs.qpos, obs.qvel)


def _signals(rmap: RobotMap, obs: Observation) -> Array:
    """The mapped signals ``(B, S)`` of an observation, float32."""
    qpos, qvel, sensordata = (jnp.asarray(x, jnp.float32) for x in obs)
    return sensor_signals(rmap, qpos, qvel, sensordata)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _act(spec, rmap, params, gains, push, ctl: ControlState, obs: Observation, k):
    """The set points ``(B, J)``, the engine's :class:`Action` and the mapped
    actuators' controls ``u (B, J)`` of control step ``k``, with the integral they
    leave."""
    lo, hi = _per_output(rmap, "setpoint_lo"), _per_output(rmap, "setpoint_hi")
    scale, offset = _per_output(rmap, "out_scale"), _per_output(rmap, "out_offset")

    def one(p, g, net, s, q, qdot, integral, force, start, duration):
        y = mode_setpoints(g, network_output(spec, p, net) + s @ g.setpoint, s)
        setpoint = jnp.clip(offset + scale * y, lo, hi)
        u, integral = control(rmap, setpoint, q, qdot, integral, spec.dt)
        t = k * spec.dt
        pushing = (t >= start) & (t < start + duration)
        return setpoint, u, integral, jnp.where(pushing, force, 0.0)

    q, qdot = _joints(rmap, obs)
    s = _signals(rmap, obs)
    setpoint, u, integral, force = jax.vmap(one)(
        params, gains, ctl.net, s, q, qdot, ctl.integral, *push
    )
    ctrl = jnp.zeros((u.shape[0], rmap.nu), u.dtype).at[:, list(rmap.actuator)].set(u)
    return setpoint, Action(ctrl, force), u, ctl._replace(integral=integral)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _observe(spec, rmap, params, gains, ctl, setpoint, u, before: Observation, after):
    """The network states after a control step, with the sensors' inputs, and the
    measures with this step counted where the rollout is still up; ``after`` is the
    engine's :class:`State` without its ``data``."""
    q, _ = _joints(rmap, before)

    def step(p, g, net, s):
        return network_step(spec, p, net, feedback_inputs(g, s))

    net = jax.vmap(step)(params, gains, ctl.net, _signals(rmap, after.obs))
    acc = ctl.acc
    alive = acc.alive & ~after.done
    q_after, qdot_after = _joints(rmap, after.obs)
    power = jnp.sum(actuator_power(rmap, u, q_after, qdot_after), axis=-1)
    acc = Accumulator(
        alive=alive,
        steps=acc.steps + alive,
        x_last=jnp.where(alive, after.metrics["forward"], acc.x_last),
        sq_err=jnp.where(
            alive, acc.sq_err + jnp.sum((setpoint - q) ** 2, -1), acc.sq_err
        ),
        effort=jnp.where(alive, acc.effort + power * spec.dt, acc.effort),
        task_return=jnp.where(alive, acc.task_return + after.reward, acc.task_return),
    )
    return ControlState(net, ctl.integral, acc)


def controller_start(spec, params, state: State) -> ControlState:
    """The controller's side at the start: the networks' initial states, a zero
    integral and the measures at zero, from the engine's reset."""
    batch = params.w.shape[0]
    net = jax.vmap(lambda p: network_init(spec, p))(params)
    zero = jnp.zeros(batch, jnp.float32)
    acc = Accumulator(
        jnp.ones(batch, bool), jnp.zeros(batch, jnp.int32),
        state.metrics["forward"], zero, zero, zero,
    )  # fmt: skip
    integral = jnp.zeros((batch, spec.num_joints), jnp.float32)
    return ControlState(net, integral, acc)


def closed_loop(
    spec, config, rmap, params, gains, push, num_steps, engine, start, *, record, scan
):
    """The rollout loop of every engine, written once (module docstring).

    ``engine`` keeps the contract of :mod:`sim.engine` (``reset(start)``, ``step(state,
    action)``), for a batch of ``B`` rollouts from ``start``; ``scan``: the loop is
    traced (a ``lax.scan``, for an engine in JAX) or run from the host (for the C
    engine and dm_control). ``push`` fields are ``(B,)``. Returns the
    :class:`WalkMetrics` ``(B,)`` and, with ``record``, ``(qpos (B, num_steps, nq),
    setpoints (B, num_steps, J))`` (else None).
    """
    state = engine.reset(start)
    ctl = controller_start(spec, params, state)
    x0 = ctl.acc.x_last

    def body(carry, k):
        state, ctl = carry
        setpoint, action, u, ctl = _act(
            spec, rmap, params, gains, push, ctl, state.obs, k
        )
        new = engine.step(state, action)
        ctl = _observe(
            spec, rmap, params, gains, ctl, setpoint, u, state.obs,
            new._replace(data=None),
        )  # fmt: skip
        return (new, ctl), (new.obs.qpos, setpoint) if record else None

    carry = (state, ctl)
    if scan:
        carry, trace = jax.lax.scan(body, carry, jnp.arange(num_steps))
    else:
        trace = []
        for k in range(num_steps):
            carry, out = body(carry, k)
            trace.append(out)
        trace = jax.tree.map(lambda *x: np.stack(x), *trace) if record else None
    metrics = finish_metrics(config, rmap, carry[1].acc, x0, spec.dt, num_steps)
    if record:  # step-major from the loop: rollout-major as documented
        swap = jnp.swapaxes if scan else np.swapaxes  # the C engine's stay float64
        trace = jax.tree.map(lambda x: swap(x, 0, 1), trace)
    return metrics, trace


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3, 4, 5, 6))
def _rollout_jit(
    spec, config, num_steps, record, rmap, c_model, task, mjx_model, params, gains,
    push, start,
):  # fmt: skip
    """One compiled call of :func:`rollout` on MJX: ``push`` and ``start`` already
    ``(B, ...)``."""
    engine = MJXEngine(mjx_model, rmap, c_model, task)
    metrics, trace = closed_loop(
        spec, config, rmap, params, gains, push, num_steps, engine, start,
        record=record, scan=True,
    )  # fmt: skip
    return (metrics, trace) if record else metrics


def rollout(
    robot: Robot,
    spec: NetworkSpec,
    params: ONNParams,
    num_steps: int,
    gains: FeedbackGains | None = None,
    push: Push | None = None,
    config: RolloutConfig = RolloutConfig(),
    *,
    engine: str = "mjx",
    record: bool = False,
    task=None,
    start: Start | None = None,
    max_batch: int | None = None,
    num_threads: int | None = None,
):
    """Closed-loop rollouts of a batch of controllers on a robot, on MJX or MuJoCo's
    C engine.

    Args:
      robot: from :func:`make_biped` or :func:`onn_jax.sim.make_robot`.
      spec: the controller network (``J`` joints, the mapping's outputs; ``dt`` =
        the control period).
      params: ``ONNParams`` with one batch axis ``B``.
      num_steps: control steps (static); the horizon is ``num_steps * spec.dt``.
      gains: :class:`FeedbackGains` with the same batch axis, or None (open loop:
        zero gains, which leave the network's inputs exactly zero).
      push: :class:`Push` with scalar or ``(B,)`` fields, or None.
      config: :class:`RolloutConfig` (static).
      engine: ``"mjx"`` (MuJoCo MJX, compiled whole, any device, float32 physics)
        or ``"cpu"`` (MuJoCo's C engine on threads, float64 physics, from the host).
      record: also return ``(qpos (B, num_steps, nq), setpoints (B, num_steps,
        J))`` after and before every control step (for tests and rendering; the
        metrics alone keep memory flat in ``num_steps``).
      task: a hashable reward of the state after every control step, summed into
        ``task_return`` (the control suite's walker:
        :class:`onn_jax.suite.WalkerTask`; :mod:`sim.engine` says how it is called).
      start: each rollout's initial state (:class:`Start`, fields ``(B, n)`` or
        shared ``(n,)``); None: ``robot.qpos0`` at rest.
      max_batch: MJX only: at most this many rollouts a compiled call (None: all of
        them, or :data:`CPU_MAX_BATCH` where the parameters are on a CPU); the
        results are the same, concatenated.
      num_threads: the C engine's threads (default one a core).

    Returns:
      :class:`WalkMetrics`, each field ``(B,)`` (NumPy arrays from the C engine);
      with ``record`` a pair.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    params, gains = prepare_rollout(spec, config, robot, params, num_steps, gains)
    batch = params.w.shape[0]
    push = Push.none() if push is None else push
    push = Push(
        *(jnp.broadcast_to(jnp.asarray(x, jnp.float32), (batch,)) for x in push)
    )
    if engine == "cpu":
        from onn_jax._src.sim.cpu import CEngine

        start = Start.of(robot, start, batch, host=True)
        metrics, trace = closed_loop(
            spec, config, robot.map, params, gains, push, int(num_steps),
            CEngine(robot, num_threads, task), start, record=record, scan=False,
        )  # fmt: skip
        metrics = WalkMetrics(*(np.asarray(x) for x in metrics))
        return (metrics, jax.tree.map(np.asarray, trace)) if record else metrics
    start = Start.of(robot, start, batch)
    if max_batch is None:
        max_batch = CPU_MAX_BATCH if _on_cpu(params.w) else batch
    if isinstance(max_batch, bool) or int(max_batch) != max_batch or max_batch < 1:
        raise ValueError(f"max_batch must be a positive integer, got {max_batch!r}")
    warp = robot.mjx_model.impl == mjx.Impl.WARP
    static = (spec, config, int(num_steps), bool(record), robot.map)
    model = (robot.model if warp else None, task, robot.mjx_model)
    traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(params))

    def call(inputs, size, what):
        if traced:  # inside a caller's jit: compiled with the caller's program
            return _rollout_jit(*static, *model, *inputs)
        # XLA's plan checked against the device's free memory before the run.
        # MJX's model is a dynamic argument (a pytree of arrays), the others static.
        dynamic = (model[-1], *inputs)
        run = compile_checked(
            _rollout_jit, (*static, *model[:-1]), dynamic, scale=size, what=what
        )
        return run(*dynamic)

    if batch <= max_batch:
        return call((params, gains, push, start), batch, "rollouts")
    parts = []
    for first in range(0, batch, int(max_batch)):
        # The last call is padded with copies of the last rollout: one shape, one
        # compile.
        rows = np.minimum(np.arange(first, first + int(max_batch)), batch - 1)
        inputs = (params, gains, push, start)
        inputs = jax.tree.map(lambda x, rows=rows: x[rows], inputs)
        parts.append(call(inputs, int(max_batch), "rollouts a call (max_batch)"))
    return jax.tree.map(lambda *x: jnp.concatenate(x, axis=0)[:batch], *parts)


def _on_cpu(x) -> bool:
    """Whether the rollout runs on a CPU: where its parameters live, or where JAX puts
    arrays that live nowhere yet (NumPy, or traced inside a caller's ``jit``)."""
    if not isinstance(x, jax.Array) or isinstance(x, jax.core.Tracer):
        return jax.default_backend() == "cpu"
    return all(d.platform == "cpu" for d in x.devices())


# On a CPU, rollouts go through in calls of at most this many: jaxlib's CPU LAPACK
# kernels can deadlock in MJX's batched Cholesky at about a thousand worlds a call.
CPU_MAX_BATCH = 512
