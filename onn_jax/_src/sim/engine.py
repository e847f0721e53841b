"""Physics engines behind one contract: ``reset(start) -> State`` and ``step(state,
action) -> State``, as MuJoCo Playground's environments are.

An engine simulates a batch of ``B`` rollouts of a robot (its MJCF model and mapping,
:mod:`sim.robot`). Its :class:`State` holds the engine's own physics state
(``data``), what the controller sees (:class:`Observation`), the task's ``reward``
after the step, ``done`` (fallen: a fall condition of the mapping fails, or the state
is not finite) and ``metrics`` (``"forward"``: the mapping's forward coordinate). An
:class:`Action` is the actuators' controls and a push on the mapping's push body
(the two inputs ``mujoco.rollout`` takes as controls). Three engines keep it:

- :class:`MJXEngine` (here): MuJoCo MJX, JAX end to end, traceable (``lax.scan``,
  ``jit``, ``vmap``), on any device;
- ``CEngine`` (:mod:`sim.cpu`): MuJoCo's C engine in float64 on threads, driven
  from the host;
- ``SuiteEngine`` (:mod:`sim.suite`): ``dm_control`` itself, one episode.

The controller's loop (:func:`sim.rollout.closed_loop`) is written once against this
contract. A task's reward is ``task(TaskInputs) -> scalar`` (:mod:`sim.tasks`) of the
state after each control step, with kinematics and sensors brought up to date
(``mj_forward``: a step's own sensors describe the state before its last physics
step).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from mujoco import mjx

from onn_jax._src.sim.inputs import Start
from onn_jax._src.sim.robot import RobotMap
from onn_jax._src.sim.tasks import TaskInputs


class Observation(NamedTuple):
    """What the controller reads after a control step: ``qpos (B, nq)``, ``qvel (B,
    nv)`` and ``sensordata (B, ns)``."""

    qpos: Array
    qvel: Array
    sensordata: Array


class Action(NamedTuple):
    """The inputs of one control step: the actuators' controls ``ctrl (B, nu)``
    (inside their control ranges) and the push force ``force (B,)`` (N, along the
    mapping's push direction on its push body)."""

    ctrl: Array
    force: Array


class State(NamedTuple):
    """An engine's batch of ``B`` rollouts after a reset or a step (module
    docstring): ``data`` the engine's own, ``obs`` an :class:`Observation`,
    ``reward (B,)``, ``done (B,)`` bool and ``metrics`` ``{"forward": (B,)}``."""

    data: Any
    obs: Observation
    reward: Array
    done: Array
    metrics: dict


class Engine(Protocol):
    """The engine contract (module docstring)."""

    def reset(self, start: Start) -> State: ...

    def step(self, state: State, action: Action) -> State: ...


def holding(rmap: RobotMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(actuators (S,), qpos indices (S, T), coefficients (S, T))``: set
    ``ctrl[actuators] = sum(qpos[indices] * coefficients, -1)`` to hold a pose (the
    position servos at their lengths' values; motors stay at zero)."""
    servo = np.array([j for j in range(rmap.num_outputs) if not rmap.torque[j]], int)
    iq, _, c = rmap.coordinate_terms()
    return np.asarray(rmap.actuator, int)[servo], iq[servo], c[servo]


def is_alive(rmap: RobotMap, qpos, sensordata) -> Array:
    """Not fallen, for ``qpos (..., nq)`` and ``sensordata (..., ns)``: finite, and
    every fall condition's value strictly inside its range."""
    alive = jnp.all(jnp.isfinite(qpos), axis=-1)
    alive &= jnp.all(jnp.isfinite(sensordata), axis=-1)
    for source, index, lo, hi in rmap.fall:
        value = (qpos if source == "qpos" else sensordata)[..., index]
        alive &= (value > lo) & (value < hi)
    return alive


def forward_position(rmap: RobotMap, qpos, sensordata) -> Array:
    """``(...,)``: the mapping's forward coordinate (a slide joint, or a position
    along its axis)."""
    source, index, axis = rmap.forward
    values = (qpos if source == "qpos" else sensordata)[..., jnp.asarray(index)]
    return values @ jnp.asarray(axis, values.dtype)


@functools.partial(jax.jit, static_argnums=0)
def _outcome(rmap: RobotMap, qpos, sensordata):
    """``done`` and the forward coordinate, in float32 (the controller's precision);
    compiled, so that a host-driven engine pays one call a step."""
    qpos, sensordata = (jnp.asarray(x, jnp.float32) for x in (qpos, sensordata))
    return ~is_alive(rmap, qpos, sensordata), forward_position(rmap, qpos, sensordata)


def make_state(rmap: RobotMap, data, obs: Observation, reward=None) -> State:
    """The :class:`State` of an engine's ``data`` and observation, ``done`` and the
    forward coordinate from the mapping; ``reward`` zero without a task."""
    done, forward = _outcome(rmap, obs.qpos, obs.sensordata)
    if reward is None:
        reward = jnp.zeros(done.shape, jnp.float32)
    reward = jnp.asarray(reward, jnp.float32)
    return State(data, obs, reward, done, {"forward": forward})


# Warp allocates contacts and constraint rows for every world up front.
_WARP_CONTACTS_PER_WORLD = 16
_WARP_CONSTRAINTS_PER_WORLD = 128


@dataclasses.dataclass(frozen=True)
class MJXEngine:
    """MuJoCo MJX as an engine: ``mjx.step`` ``rmap.substeps`` times a control step,
    vmapped over the batch; traceable.

    Attributes:
      mjx_model: the robot's ``mjx.Model``.
      rmap: its mapping.
      c_model: the ``mujoco.MjModel``, needed for the Warp implementation, whose data
        MJX makes from the C model with room for the batch's contacts (else None).
      task: a reward of the state (module docstring), or None.
    """

    mjx_model: Any
    rmap: RobotMap
    c_model: Any = None
    task: Any = None

    def reset(self, start: Start) -> State:
        """The batch at ``start`` (fields ``(B, n)``): at rest there, each position
        actuator holding its joint where the rollout starts."""
        batch = start.qpos.shape[0]
        if self.c_model is None:
            data = mjx.make_data(self.mjx_model)
        else:
            data = mjx.make_data(
                self.c_model, device=jax.local_devices()[0], impl=self.mjx_model.impl,
                naconmax=batch * _WARP_CONTACTS_PER_WORLD,
                njmax=_WARP_CONSTRAINTS_PER_WORLD,
            )  # fmt: skip
        actuators, joints, coef = holding(self.rmap)

        def one(qpos, qvel):
            ctrl = data.ctrl.at[actuators].set(jnp.sum(qpos[joints] * coef, -1))
            d = data.replace(qpos=qpos, qvel=qvel, ctrl=ctrl)
            return mjx.forward(self.mjx_model, d)

        return self._state(jax.vmap(one)(start.qpos, start.qvel), first=True)

    def step(self, state: State, action: Action) -> State:
        rmap = self.rmap
        direction = jnp.asarray(rmap.push_direction, jnp.float32)

        def one(d, ctrl, force):
            xfrc = jnp.zeros_like(d.xfrc_applied)
            xfrc = xfrc.at[rmap.push_body, :3].set(force * direction)
            d = d.replace(ctrl=ctrl, xfrc_applied=xfrc)
            return jax.lax.fori_loop(
                0, rmap.substeps, lambda _, x: mjx.step(self.mjx_model, x), d
            )

        return self._state(jax.vmap(one)(state.data, *action))

    def _state(self, d, first: bool = False) -> State:
        reward = None
        if self.task is not None and not first:
            d = jax.vmap(lambda x: mjx.forward(self.mjx_model, x))(d)
            reward = jax.vmap(self.task)(
                TaskInputs(
                    d.qpos, d.qvel, d.ctrl, d.xpos, d.xmat, d.xipos, d.sensordata
                )
            )
        obs = Observation(d.qpos, d.qvel, d.sensordata)
        return make_state(self.rmap, d, obs, reward)
