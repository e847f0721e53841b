"""The same closed-loop rollouts on MuJoCo's C engine, for CPUs and as a cross-check.

Physics runs in float64 on threads through ``mujoco.rollout`` (one call a control step,
``substeps`` physics steps and every rollout of the batch at once). It is an engine of
:func:`sim.rollout.closed_loop`, the loop MJX runs too, driven from the host:
the controller, the PID and the measures are the same jitted code, so the two backends
differ only in their physics engines (C float64 against JAX float32). Pushes go in
through ``xfrc_applied``, which ``mujoco.rollout`` takes as a control input.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from onn_jax._src.network import NetworkSpec, ONNParams
from onn_jax._src.sim.inputs import FeedbackGains, Push, Start
from onn_jax._src.sim.robot import Robot, holding
from onn_jax._src.sim.rollout import (
    Observation,
    RolloutConfig,
    WalkMetrics,
    closed_loop,
    prepare_rollout,
)

_STATE = mujoco.mjtState
_FULL = int(_STATE.mjSTATE_FULLPHYSICS)
_CONTROL = int(_STATE.mjSTATE_CTRL) | int(_STATE.mjSTATE_XFRC_APPLIED)


def _offset(model: mujoco.MjModel, part: int) -> int:
    """Where component ``part`` starts in a full-physics state vector."""
    before = [1 << b for b in range(part.bit_length() - 1) if _FULL & (1 << b)]
    return sum(mujoco.mj_stateSize(model, b) for b in before)


def c_engine(robot: Robot, start: Start, num_threads: int | None = None, task=None):
    """MuJoCo's C engine as an engine of :func:`closed_loop`: the full-physics states
    ``(B, n)`` (float64, on the host) at ``start`` (:class:`Start`, fields ``(B,
    n)``), and the control step. ``task`` as in
    :func:`sim.rollout.mjx_engine`: each state's kinematics and sensors are
    brought up to date (``mj_forward``) for its reward."""
    m, rmap = robot.model, robot.map
    batch = start.qpos.shape[0]
    nthread = num_threads or max(1, min(batch, os.cpu_count() or 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    d0 = mujoco.MjData(m)
    actuators, joints = holding(rmap)
    state = np.empty((batch, mujoco.mj_stateSize(m, _FULL)))
    sens0 = np.empty((batch, m.nsensordata))
    for b, (qpos, qvel) in enumerate(zip(*start, strict=True)):
        d0.qpos[:], d0.qvel[:] = qpos, qvel
        d0.ctrl[actuators] = qpos[joints]  # a position actuator holds its joint
        mujoco.mj_forward(m, d0)
        mujoco.mj_getState(m, d0, state[b], _FULL)
        sens0[b] = d0.sensordata
    iq, iv = _offset(m, int(_STATE.mjSTATE_QPOS)), _offset(m, int(_STATE.mjSTATE_QVEL))
    push = m.nu + 6 * rmap.push_body + np.arange(3)
    direction = np.asarray(rmap.push_direction, np.float64)
    control = np.zeros((batch, 1, m.nu + 6 * m.nbody))
    # One call for the whole batch's rewards a step: a call per rollout cost more
    # than the physics.
    rewards = None if task is None else jax.jit(jax.vmap(task))

    def observe(state, sensordata):
        qpos, qvel = state[:, iq : iq + m.nq], state[:, iv : iv + m.nv]
        return Observation(qpos, qvel, sensordata)

    def physics(state, ctrl, force):
        control[:, 0, : m.nu] = np.asarray(ctrl, np.float64)
        control[:, 0, push] = np.asarray(force, np.float64)[:, None] * direction
        states, sens = mj_rollout.rollout(
            m, datas, state, control, control_spec=_CONTROL, nstep=rmap.substeps
        )
        state, sens = states[:, -1], sens[:, -1]
        if task is None:
            return state, observe(state, sens)
        xpos, xmat = np.empty((batch, m.nbody, 3)), np.empty((batch, m.nbody, 9))
        sens = sens.copy()
        for b in range(batch):
            mujoco.mj_setState(m, d0, state[b], _FULL)
            mujoco.mj_forward(m, d0)
            xpos[b], xmat[b], sens[b] = d0.xpos, d0.xmat, d0.sensordata
        reward = np.asarray(rewards(xpos, xmat.reshape(batch, -1, 3, 3), sens))
        return state, observe(state, sens)._replace(reward=reward)

    return (state, observe(state, sens0)), physics


def rollout_cpu(
    robot: Robot,
    spec: NetworkSpec,
    params: ONNParams,
    num_steps: int,
    gains: FeedbackGains | None = None,
    push: Push | None = None,
    config: RolloutConfig | None = None,
    *,
    record: bool = False,
    num_threads: int | None = None,
    task=None,
    start: Start | None = None,
):
    """Closed-loop rollouts of ``params`` (one batch axis ``(B, ...)``) on the C engine.

    Arguments as :func:`onn_jax.sim.rollout` (``task`` and ``start``
    included). With ``record``, also returns the ``qpos`` of every control step,
    ``(B, num_steps, nq)``, for rendering.
    Returns :class:`WalkMetrics` of NumPy arrays ``(B,)``.
    """
    config = RolloutConfig() if config is None else config
    params, gains = prepare_rollout(spec, config, robot, params, num_steps, gains)
    batch = params.w.shape[0]
    push = Push.none() if push is None else push
    push = Push(
        *(jnp.broadcast_to(jnp.asarray(x, jnp.float32), (batch,)) for x in push)
    )
    start = Start.of(robot, start, batch, host=True)
    start, physics = c_engine(robot, start, num_threads, task)
    metrics, trace = closed_loop(
        spec, config, robot.map, params, gains, push, int(num_steps), physics, start,
        record=record, scan=False,
    )  # fmt: skip
    metrics = WalkMetrics(*(np.asarray(x) for x in metrics))
    return (metrics, np.asarray(trace[0])) if record else metrics
