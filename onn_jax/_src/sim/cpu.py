"""MuJoCo's C engine as an engine of the rollout loop, for CPUs and as a cross-check.

Physics runs in float64 on threads through ``mujoco.rollout`` (one call a control step,
``substeps`` physics steps and every rollout of the batch at once), driven from the
host; the controller, the PID and the measures are the loop's jitted code
(:func:`sim.rollout.closed_loop`), so the engines differ only in their physics (C
float64 against JAX float32). Pushes go in through ``xfrc_applied``, which
``mujoco.rollout`` takes as a control input.
"""

from __future__ import annotations

import jax
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from onn_jax._src.host import cores
from onn_jax._src.sim.engine import Action, Observation, State, holding, make_state
from onn_jax._src.sim.inputs import Start
from onn_jax._src.sim.robot import Robot
from onn_jax._src.sim.tasks import TaskInputs

_STATE = mujoco.mjtState
_FULL = int(_STATE.mjSTATE_FULLPHYSICS)
_CONTROL = int(_STATE.mjSTATE_CTRL) | int(_STATE.mjSTATE_XFRC_APPLIED)


def _offset(model: mujoco.MjModel, part: int) -> int:
    """Where component ``part`` starts in a full-physics state vector."""
    before = [1 << b for b in range(part.bit_length() - 1) if _FULL & (1 << b)]
    return sum(mujoco.mj_stateSize(model, b) for b in before)


class CEngine:
    """MuJoCo's C engine as an engine (:mod:`sim.engine`): ``data`` is the batch's
    full-physics state vectors ``(B, n)``, float64 on the host.

    Args:
      robot: a :class:`onn_jax.sim.Robot`.
      num_threads: threads of ``mujoco.rollout`` (default: one a core this process
        may use, at most one a rollout).
      task: a reward of the state (:mod:`sim.engine`), evaluated for the whole batch
        in one compiled call a step (a call a rollout cost more than the physics).
    """

    def __init__(self, robot: Robot, num_threads: int | None = None, task=None):
        self.model, self.rmap = robot.model, robot.map
        self.num_threads = num_threads
        self.task = task
        self._rewards = None if task is None else jax.jit(jax.vmap(task))
        m = self.model
        self._iq = _offset(m, int(_STATE.mjSTATE_QPOS))
        self._iv = _offset(m, int(_STATE.mjSTATE_QVEL))
        self._d0 = mujoco.MjData(m)
        # Sensors of the acceleration stage keep the last physics step's values, as
        # dm_control's step leaves them (it brings positions and velocities up to
        # date, mj_step1, not accelerations).
        acc = m.sensor_needstage == int(mujoco.mjtStage.mjSTAGE_ACC)
        self._acc = np.flatnonzero(np.repeat(acc, m.sensor_dim))  # sensordata order

    def reset(self, start: Start) -> State:
        """The batch at ``start`` (float64 fields ``(B, n)``), at rest, each position
        actuator holding its joint where the rollout starts."""
        m, d0 = self.model, self._d0
        batch = start.qpos.shape[0]
        nthread = self.num_threads or max(1, min(batch, cores()))
        self._datas = [mujoco.MjData(m) for _ in range(nthread)]
        self._control = np.zeros((batch, 1, m.nu + 6 * m.nbody))
        actuators, joints, coef = holding(self.rmap)
        state = np.empty((batch, mujoco.mj_stateSize(m, _FULL)))
        sens = np.empty((batch, m.nsensordata))
        for b, (qpos, qvel) in enumerate(zip(*start, strict=True)):
            d0.qpos[:], d0.qvel[:] = qpos, qvel
            d0.ctrl[actuators] = np.sum(qpos[joints] * coef, -1)
            mujoco.mj_forward(m, d0)
            mujoco.mj_getState(m, d0, state[b], _FULL)
            sens[b] = d0.sensordata
        return make_state(self.rmap, state, self._observe(state, sens))

    def step(self, state: State, action: Action) -> State:
        m, rmap, control = self.model, self.rmap, self._control
        push = m.nu + 6 * rmap.push_body + np.arange(3)
        direction = np.asarray(rmap.push_direction, np.float64)
        control[:, 0, : m.nu] = np.asarray(action.ctrl, np.float64)
        control[:, 0, push] = np.asarray(action.force, np.float64)[:, None] * direction
        states, sens = mj_rollout.rollout(
            m, self._datas, state.data, control, control_spec=_CONTROL,
            nstep=rmap.substeps,
        )  # fmt: skip
        data, sens = states[:, -1], sens[:, -1]
        if self.task is None:
            return make_state(rmap, data, self._observe(data, sens))
        batch, d0 = data.shape[0], self._d0
        xpos, xipos = np.empty((2, batch, m.nbody, 3))
        xmat = np.empty((batch, m.nbody, 9))
        sens = sens.copy()
        last = sens[:, self._acc]
        for b in range(batch):
            # What dm_control's step ends with: the position and velocity stages
            # (kinematics, their sensors) at the new state, at about half the cost of
            # a whole mj_forward; the acceleration stage keeps the physics step's.
            mujoco.mj_setState(m, d0, data[b], _FULL)
            mujoco.mj_step1(m, d0)
            xpos[b], xmat[b], xipos[b] = d0.xpos, d0.xmat, d0.xipos
            sens[b] = d0.sensordata
        sens[:, self._acc] = last
        obs = self._observe(data, sens)
        inputs = TaskInputs(
            obs.qpos, obs.qvel, control[:, 0, : m.nu], xpos,
            xmat.reshape(batch, -1, 3, 3), xipos, sens,
        )  # fmt: skip
        return make_state(rmap, data, obs, self._rewards(inputs))

    def _observe(self, data, sensordata) -> Observation:
        m = self.model
        qpos = data[:, self._iq : self._iq + m.nq]
        qvel = data[:, self._iv : self._iv + m.nv]
        return Observation(qpos, qvel, sensordata)
