"""The same closed-loop rollouts on MuJoCo's C engine, for CPUs and as a cross-check.

Physics runs in float64 on threads through ``mujoco.rollout`` (one call a control step,
``substeps`` physics steps and every rollout of the batch at once); the controller is
the same jitted network step and PID as :mod:`onn_jax.sim.rollout`, so the two backends
differ only in their physics engines (C float64 against JAX float32). Pushes go in
through ``xfrc_applied``, which ``mujoco.rollout`` takes as a control input.
"""

from __future__ import annotations

import functools
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from onn_jax.dynamics import network_init, network_output, network_step
from onn_jax.network import NetworkSpec, ONNParams
from onn_jax.sim.rollout import (
    Accumulator,
    Biped,
    FeedbackGains,
    Push,
    RolloutConfig,
    WalkMetrics,
    control,
    feedback_inputs,
    finish_metrics,
    is_alive,
    prepare_rollout,
    sensor_signals,
    servo_torque,
)

_STATE = mujoco.mjtState
_FULL = int(_STATE.mjSTATE_FULLPHYSICS)
_CONTROL = int(_STATE.mjSTATE_CTRL) | int(_STATE.mjSTATE_XFRC_APPLIED)


def _offset(model: mujoco.MjModel, part: int) -> int:
    """Where component ``part`` starts in a full-physics state vector."""
    before = [1 << b for b in range(part.bit_length() - 1) if _FULL & (1 << b)]
    return sum(mujoco.mj_stateSize(model, b) for b in before)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _command(spec, config, params, net, q, integral):
    """Set points and servo targets of the whole batch: each ``(B, 6)``."""

    def one(p, n, qq, integ):
        setpoint = network_output(spec, p, n)
        ctrl, integ = control(config, setpoint, qq, integ, spec.dt)
        return setpoint, ctrl, integ

    return jax.vmap(one)(params, net, q, integral)


@functools.partial(jax.jit, static_argnums=0)
def _advance(spec, params, gains, net, sensordata, mass):
    """The network states after one step, with the sensors' inputs (if any)."""

    def one(p, g, n, s):
        return network_step(spec, p, n, feedback_inputs(g, sensor_signals(s, mass)))

    return jax.vmap(one)(params, gains, net, sensordata)


def rollout_cpu(
    biped: Biped,
    spec: NetworkSpec,
    params: ONNParams,
    num_steps: int,
    gains: FeedbackGains | None = None,
    push: Push | None = None,
    config: RolloutConfig | None = None,
    *,
    record: bool = False,
    num_threads: int | None = None,
):
    """Closed-loop rollouts of ``params`` (one batch axis ``(B, ...)``) on the C engine.

    Arguments as :func:`onn_jax.sim.rollout.rollout`. With ``record``, also returns
    the ``qpos`` of every control step, ``(B, num_steps, nq)``, for rendering.
    Returns :class:`WalkMetrics` of NumPy arrays ``(B,)``.
    """
    config = RolloutConfig() if config is None else config
    params, gains = prepare_rollout(spec, config, biped, params, num_steps, gains)
    batch = params.w.shape[0]
    m = biped.model
    dt, sub = spec.dt, config.model.substeps
    push = Push.none() if push is None else push
    force, start, duration = (
        np.broadcast_to(np.asarray(x, np.float64), (batch,)) for x in push
    )
    nthread = num_threads or max(1, min(batch, os.cpu_count() or 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    d0 = mujoco.MjData(m)
    d0.qpos[:] = biped.qpos0
    d0.ctrl[:] = biped.qpos0[3:]
    mujoco.mj_forward(m, d0)
    state0 = np.empty(mujoco.mj_stateSize(m, _FULL))
    mujoco.mj_getState(m, d0, state0, _FULL)
    state = np.tile(state0, (batch, 1))
    sensordata = np.tile(d0.sensordata, (batch, 1))
    iq, iv = _offset(m, int(_STATE.mjSTATE_QPOS)), _offset(m, int(_STATE.mjSTATE_QVEL))
    nq, nv, nu = m.nq, m.nv, m.nu
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")

    net = jax.vmap(lambda p: network_init(spec, p))(params)
    integral = np.zeros((batch, nu), np.float32)
    alive = np.ones(batch, bool)
    steps = np.zeros(batch, np.int32)
    x0 = state[:, iq].copy()
    x_last, sq_err, effort = x0.copy(), np.zeros(batch), np.zeros(batch)
    trace = np.empty((batch, num_steps, nq)) if record else None
    control = np.zeros((batch, 1, nu + 6 * m.nbody))
    cfg = config.model
    for k in range(num_steps):
        q = state[:, iq + 3 : iq + nq]
        setpoint, ctrl, integral = _command(
            spec, config, params, net, jnp.asarray(q, jnp.float32), integral
        )
        setpoint, ctrl = np.asarray(setpoint, np.float64), np.asarray(ctrl, np.float64)
        t = k * dt
        pushing = (t >= start) & (t < start + duration)
        control[:, 0, :nu] = ctrl
        control[:, 0, nu + 6 * torso] = np.where(pushing, force, 0.0)
        states, sens = mj_rollout.rollout(
            m, datas, state, control, control_spec=_CONTROL, nstep=sub
        )
        state, sensordata = states[:, -1], sens[:, -1]
        net = _advance(
            spec, params, gains, net, jnp.asarray(sensordata, jnp.float32), biped.mass
        )
        qpos, qvel = state[:, iq : iq + nq], state[:, iv : iv + nv]
        alive &= np.asarray(is_alive(config, qpos))
        steps += alive
        x_last = np.where(alive, qpos[:, 0], x_last)
        sq_err = np.where(alive, sq_err + np.sum((setpoint - q) ** 2, axis=1), sq_err)
        tau = np.asarray(servo_torque(cfg, ctrl, qpos[:, 3:], qvel[:, 3:]))
        power = np.sum(np.abs(tau * qvel[:, 3:]), axis=1)
        effort = np.where(alive, effort + power * dt, effort)
        if record:
            trace[:, k] = qpos
    acc = Accumulator(alive, steps, x_last, sq_err, effort)
    metrics = finish_metrics(config, acc, x0, biped.mass, dt, num_steps)
    metrics = WalkMetrics(*(np.asarray(x) for x in metrics))
    return (metrics, trace) if record else metrics
