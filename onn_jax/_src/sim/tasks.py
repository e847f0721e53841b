"""A robot's task: a reward of the state after each control step, in JAX, and the
DeepMind control suite's locomotion tasks built in by name.

A task is a hashable callable ``reward(x: TaskInputs) -> scalar`` of one rollout's
state after a control step, kinematics and sensors up to date (:class:`TaskInputs`);
the engines call it batched (:mod:`sim.engine`) and the rollout sums it into
``task_return``. The suite's tasks, as ``dm_control.suite`` defines them (each
factor ``tolerance(x, [lo, hi], margin, sigmoid, value at the margin)``):

    walker   stand  = (3 tol(z_torso, [1.2, inf), 0.6, gaussian, 0.1) + upright) / 4
                      upright = (1 + R_zz(torso)) / 2
             walk, run: stand (5 tol(v_x, [v*, inf), v*/2, linear, 0.5) + 1) / 6,
                      v* = 1, 8 m/s
    cheetah  run    = tol(v_x, [10, inf), 10, linear, 0)
    hopper   stand  = standing (4 + mean_i tol(u_i, [0, 0], 1, quadratic, 0)) / 5
             hop    = standing tol(v_x, [2, inf), 1, linear, 0.5)
                      standing = tol(z_torso - z_foot, [0.6, 2], 0)  (centres of mass)
    quadruped walk, run = tol(R_zz(torso), [1, inf), 2, linear, 0)
                      tol(v_x', [v*, inf), v*, linear, 0.5),  v* = 0.5, 5 m/s
    swimmer  swimmer6, swimmer15 = tol(|p_target - p_nose|, [0, r], 5 r, long_tail,
                      0.1),  r the target's radius (the distance in the head's plane)

with ``v_x`` the torso subtree's linear velocity (its sensor), ``v_x'`` the torso's
own forward velocity in its frame (the quadruped's ``velocimeter``), ``u`` the
controls.
``tolerance`` is 1 inside the bounds, else a sigmoid of the distance ``d`` to the
nearer bound over the margin: ``exp(-d^2 ln(1 / a))`` (gaussian, ``a`` at ``d = 1``),
``max(1 - d (1 - a), 0)`` (linear), ``max(1 - d^2 (1 - a), 0)`` (quadratic) or ``1 / (1
+ d^2 (1 / a - 1))`` (long_tail); with a zero margin, 0 outside.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax.numpy as jnp
import mujoco
from jax import Array

from onn_jax._src.training.config import SUITE_TASKS


class TaskInputs(NamedTuple):
    """One rollout's state after a control step, kinematics and sensors up to date:
    ``qpos (nq,)``, ``qvel (nv,)``, the step's controls ``ctrl (nu,)``, the bodies'
    frames ``xpos (nbody, 3)`` and ``xmat (nbody, 3, 3)``, their centres of mass
    ``xipos (nbody, 3)``, and ``sensordata (ns,)``."""

    qpos: Array
    qvel: Array
    ctrl: Array
    xpos: Array
    xmat: Array
    xipos: Array
    sensordata: Array


SIGMOIDS = ("gaussian", "linear", "quadratic", "long_tail")


def tolerance(x, lo: float, hi: float, margin: float, sigmoid: str, at_margin: float):
    """``dm_control.utils.rewards.tolerance`` for the gaussian, linear, quadratic and
    long_tail sigmoids (module docstring), of JAX or NumPy arrays."""
    inside = (x >= lo) & (x <= hi)
    if margin == 0:
        return jnp.where(inside, 1.0, 0.0)
    d = jnp.where(x < lo, lo - x, x - hi) / margin
    if sigmoid == "gaussian":
        value = jnp.exp(-0.5 * (d * math.sqrt(-2 * math.log(at_margin))) ** 2)
    elif sigmoid == "linear":
        scaled = d * (1 - at_margin)
        value = jnp.where(jnp.abs(scaled) < 1, 1 - scaled, 0.0)
    elif sigmoid == "quadratic":
        scaled = d * math.sqrt(1 - at_margin)
        value = jnp.where(jnp.abs(scaled) < 1, 1 - scaled**2, 0.0)
    elif sigmoid == "long_tail":
        value = 1 / (1 + d**2 * (1 / at_margin - 1))
    else:
        raise ValueError(f"sigmoid must be one of {SIGMOIDS}, got {sigmoid!r}")
    return jnp.where(inside, 1.0, value)


def _body(model: mujoco.MjModel, name: str) -> int:
    return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name))


def _sensor(model: mujoco.MjModel, name: str) -> int:
    """The first ``sensordata`` index of sensor ``name``."""
    return int(
        model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)]
    )


@dataclasses.dataclass(frozen=True)
class WalkerTask:
    """The walker's ``stand``, ``walk`` or ``run`` reward (module docstring)."""

    torso: int
    velocity_index: int
    move_speed: float

    @staticmethod
    def of(model: mujoco.MjModel, task: str = "walk") -> WalkerTask:
        speeds = {"stand": 0.0, "walk": 1.0, "run": 8.0}
        if task not in speeds:
            raise ValueError(f"task must be one of {sorted(speeds)}, got {task!r}")
        return WalkerTask(
            _body(model, "torso"), _sensor(model, "torso_subtreelinvel"), speeds[task]
        )

    def __call__(self, x: TaskInputs):
        standing = tolerance(x.xpos[self.torso, 2], 1.2, math.inf, 0.6, "gaussian", 0.1)
        upright = (1 + x.xmat[self.torso, 2, 2]) / 2
        stand = (3 * standing + upright) / 4
        if self.move_speed == 0:
            return stand
        speed = x.sensordata[self.velocity_index]
        move = tolerance(
            speed, self.move_speed, math.inf, self.move_speed / 2, "linear", 0.5
        )
        return stand * (5 * move + 1) / 6


@dataclasses.dataclass(frozen=True)
class CheetahTask:
    """The cheetah's ``run`` reward (module docstring)."""

    velocity_index: int

    @staticmethod
    def of(model: mujoco.MjModel, task: str = "run") -> CheetahTask:
        if task != "run":
            raise ValueError(f"task must be 'run', got {task!r}")
        return CheetahTask(_sensor(model, "torso_subtreelinvel"))

    def __call__(self, x: TaskInputs):
        speed = x.sensordata[self.velocity_index]
        return tolerance(speed, 10.0, math.inf, 10.0, "linear", 0.0)


@dataclasses.dataclass(frozen=True)
class HopperTask:
    """The hopper's ``stand`` or ``hop`` reward (module docstring)."""

    torso: int
    foot: int
    velocity_index: int
    hopping: bool

    @staticmethod
    def of(model: mujoco.MjModel, task: str = "hop") -> HopperTask:
        if task not in ("stand", "hop"):
            raise ValueError(f"task must be 'hop' or 'stand', got {task!r}")
        return HopperTask(
            _body(model, "torso"), _body(model, "foot"),
            _sensor(model, "torso_subtreelinvel"), task == "hop",
        )  # fmt: skip

    def __call__(self, x: TaskInputs):
        height = x.xipos[self.torso, 2] - x.xipos[self.foot, 2]
        standing = tolerance(height, 0.6, 2.0, 0.0, "gaussian", 0.1)
        if self.hopping:
            speed = x.sensordata[self.velocity_index]
            return standing * tolerance(speed, 2.0, math.inf, 1.0, "linear", 0.5)
        small = jnp.mean(tolerance(x.ctrl, 0.0, 0.0, 1.0, "quadratic", 0.0))
        return standing * (small + 4) / 5


@dataclasses.dataclass(frozen=True)
class QuadrupedTask:
    """The quadruped's ``walk`` or ``run`` reward (module docstring): upright times
    moving forward in the torso's own frame, so any heading counts."""

    torso: int
    velocity_index: int
    move_speed: float

    @staticmethod
    def of(model: mujoco.MjModel, task: str = "walk") -> QuadrupedTask:
        speeds = {"walk": 0.5, "run": 5.0}
        if task not in speeds:
            raise ValueError(f"task must be one of {sorted(speeds)}, got {task!r}")
        return QuadrupedTask(
            _body(model, "torso"), _sensor(model, "velocimeter"), speeds[task]
        )

    def __call__(self, x: TaskInputs):
        upright = tolerance(x.xmat[self.torso, 2, 2], 1.0, math.inf, 2.0, "linear", 0.0)
        speed = x.sensordata[self.velocity_index]
        v = self.move_speed
        return upright * tolerance(speed, v, math.inf, v, "linear", 0.5)


@dataclasses.dataclass(frozen=True)
class SwimmerTask:
    """The swimmer's reward (module docstring): near the target, the nose-to-target
    vector in the head's frame as dm_control measures it, from the model's
    ``nose_pos`` and ``target_pos`` sensors."""

    head: int
    nose_index: int
    target_index: int
    radius: float

    @staticmethod
    def of(model: mujoco.MjModel, task: str = "swimmer6") -> SwimmerTask:
        links = int(model.nu) + 1
        if task != f"swimmer{links}":
            raise ValueError(
                f"task must be 'swimmer{links}' for this {links}-link model, got "
                f"{task!r}"
            )
        target = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "target"))
        return SwimmerTask(
            _body(model, "head"), _sensor(model, "nose_pos"),
            _sensor(model, "target_pos"), float(model.geom_size[target, 0]),
        )  # fmt: skip

    def __call__(self, x: TaskInputs):
        n, t = self.nose_index, self.target_index
        seen = (x.sensordata[t : t + 3] - x.sensordata[n : n + 3]) @ x.xmat[self.head]
        distance = jnp.sqrt(jnp.sum(seen[:2] ** 2))
        r = self.radius
        return tolerance(distance, 0.0, r, 5 * r, "long_tail", 0.1)


class SuiteDomain(NamedTuple):
    """A suite domain's facts: its tasks' reward class, the control step (s), the
    episode's control steps, and the default mapping's PD gains (control units per
    rad and per rad/s)."""

    task: type
    control_dt: float
    episode_steps: int
    kp: float
    kd: float


# Control steps and time limits as dm_control.suite's walker.py, cheetah.py,
# hopper.py, quadruped.py and swimmer.py set them; the PD gains make a 0.5 rad error
# about a half-scale control (the quadruped's position servos need none).
DOMAINS = {
    "walker": SuiteDomain(WalkerTask, 0.025, 1000, 2.0, 0.1),
    "cheetah": SuiteDomain(CheetahTask, 0.01, 1000, 2.0, 0.05),
    "hopper": SuiteDomain(HopperTask, 0.02, 1000, 2.0, 0.05),
    "quadruped": SuiteDomain(QuadrupedTask, 0.02, 1000, 0.0, 0.0),
    "swimmer": SuiteDomain(SwimmerTask, 0.03, 1000, 2.0, 0.05),
}

TASKS = SUITE_TASKS


def split_name(name: str) -> tuple[str, str]:
    """``"DOMAIN-TASK"`` as ``(domain, task)``, checked against :data:`TASKS`."""
    if name not in TASKS:
        raise ValueError(
            f"the suite's task must be one of {', '.join(TASKS)}, got {name!r}"
        )
    domain, task = name.split("-")
    return domain, task
