"""The DeepMind control suite's planar walker as a robot, its reward in JAX, and the
evaluation of a controller in ``dm_control`` itself.

The walker's model comes from the installed ``dm-control`` package (the
``control-suite`` extra) at run time. Its six motors (hip, knee and ankle of each
leg, gears 100, 50 and 20, controls in ``[-1, 1]``) take the network's six outputs
through a PD law; its joints turn about ``-y`` where the biped's turn about ``+y``,
so each output enters with ``scale = -1`` and the network's joint order and signs are
the biped's (:data:`onn_jax.network.BIPED_JOINTS`).

The reward of ``walker`` ``stand``, ``walk`` and ``run`` (move speed ``v* = 0, 1,
8`` m/s), as ``dm_control.suite.walker`` defines it:

    standing = tolerance(torso z, [1.2, inf), margin 0.6)               (Gaussian)
    upright  = (1 + torso xmat_zz) / 2
    stand    = (3 standing + upright) / 4
    move     = tolerance(v_x, [v*, inf), margin v*/2, 0.5 at the margin, linear)
    reward   = stand                     (v* = 0)
             = stand (5 move + 1) / 6    (otherwise)

with ``v_x`` the torso subtree's linear velocity (its sensor) and ``tolerance(x, [lo,
hi], m) = 1`` inside the bounds, else the sigmoid of the distance to the nearer bound
over ``m``: ``exp(-d^2 ln(1 / 0.1))`` (Gaussian, 0.1 at ``d = 1``) or ``max(1 - d
(1 - 0.5), 0)`` (linear). An episode is 1000 control steps of 25 ms, ten 2.5 ms
physics steps each; its return is the sum of the rewards (at most 1000).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from onn_jax._src.network import BIPED_JOINTS, NetworkSpec
from onn_jax._src.sim.engine import Action, Observation, State, make_state
from onn_jax._src.sim.inputs import Push, Start
from onn_jax._src.sim.robot import robot_map
from onn_jax._src.sim.rollout import RolloutConfig, closed_loop

STAND_HEIGHT = 1.2
MOVE_SPEED = {"stand": 0.0, "walk": 1.0, "run": 8.0}
CONTROL_DT = 0.025
EPISODE_STEPS = 1000
PHYSICS_STEPS = 10  # a control step's
TORSO_Z = 1.3  # the torso's height where rootz = 0, the model's standing pose


def _suite():
    try:
        from dm_control import suite
    except ImportError as err:
        raise ImportError(
            "the control suite's walker needs dm-control: pip install "
            f"'onn_jax[control-suite]' ({err})"
        ) from None
    return suite


def walker_model() -> mujoco.MjModel:
    """The walker's ``MjModel``, from the installed ``dm_control`` package."""
    _suite()
    from dm_control.suite import walker

    xml, assets = walker.get_model_and_assets()
    return mujoco.MjModel.from_xml_string(xml, assets)


def walker_spec(neurons_per_joint: int = 3) -> NetworkSpec:
    """The biped network on the suite's 25 ms control step. Euler's step of Eq. 2 is
    stable while ``T2 v1_max^2 dt < 1``; a gait of 1 s with three harmonics needs
    ``v1`` up to 19 rad/s, so ``T2`` is 0.05 (the biped's 0.2 would cap ``v1`` at
    14 rad/s) and ``v1_max`` 25 rad/s."""
    return NetworkSpec.biped(
        neurons_per_joint=neurons_per_joint, dt=CONTROL_DT, T2=0.05, v1_max=25.0
    )


def walker_mapping(
    kp: float = 2.0, kd: float = 0.1, fall_height: float | None = None
) -> dict:
    """The walker's robot mapping: the six motors in the biped's joint order with a
    PD law (``kp`` per rad and ``kd`` per rad/s, in control units, which the gears
    turn into 100, 50 and 20 N m), the torso's pitch, its pitch rate and the forward
    velocity of its subtree as sensors, no fall (the suite's episodes never end
    early), forward along ``rootx``.

    ``fall_height`` (m), for training only: the walker has fallen once its torso is
    below this height or tilted more than 1 rad, so that a task's return stops there
    (sitting upright on the floor earns a third of the standing reward, a broad
    optimum that a swarm finds before the narrow one of balance)."""
    outputs = []
    for name in BIPED_JOINTS:
        side, part, _ = name.split("_")
        outputs.append(
            {
                "joint": f"{side}_{part}",
                "mode": "torque",
                "kp": kp,
                "kd": kd,
                "scale": -1.0,
            }
        )
    fall = []
    if fall_height is not None:
        # rootz is the torso's height above its standing 1.3 m; rooty its pitch.
        fall = [
            {"joint": "rootz", "range": [fall_height - TORSO_Z, 10.0]},
            {"joint": "rooty", "range": [-1.0, 1.0]},
        ]
    return {
        "outputs": outputs,
        "sensors": [
            {"joint": "rooty"},
            {"joint": "rooty", "velocity": True},
            {"sensor": "torso_subtreelinvel", "component": 0},
        ],
        "fall": fall,
        "forward": {"joint": "rootx"},
        "push": {"body": "torso"},
        "substeps": PHYSICS_STEPS,
    }


def tolerance(x, lo: float, hi: float, margin: float, sigmoid: str, at_margin: float):
    """``dm_control.utils.rewards.tolerance`` for the Gaussian and linear sigmoids
    (module docstring); any array module's arrays."""
    inside = (x >= lo) & (x <= hi)
    if margin == 0:
        return jnp.where(inside, 1.0, 0.0)
    d = jnp.where(x < lo, lo - x, x - hi) / margin
    if sigmoid == "gaussian":
        value = jnp.exp(-0.5 * (d * math.sqrt(-2 * math.log(at_margin))) ** 2)
    elif sigmoid == "linear":
        scaled = d * (1 - at_margin)
        value = jnp.where(jnp.abs(scaled) < 1, 1 - scaled, 0.0)
    else:
        raise ValueError(f"sigmoid must be 'gaussian' or 'linear', got {sigmoid!r}")
    return jnp.where(inside, 1.0, value)


@dataclasses.dataclass(frozen=True)
class WalkerTask:
    """The reward of the walker's ``stand``, ``walk`` or ``run`` (module docstring),
    a hashable function of ``(xpos (nbody, 3), xmat (nbody, 3, 3), sensordata)``."""

    torso: int
    velocity_index: int
    move_speed: float

    @staticmethod
    def of(model: mujoco.MjModel, task: str = "walk") -> WalkerTask:
        if task not in MOVE_SPEED:
            raise ValueError(f"task must be one of {sorted(MOVE_SPEED)}, got {task!r}")
        torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        sensor = mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_SENSOR, "torso_subtreelinvel"
        )
        return WalkerTask(int(torso), int(model.sensor_adr[sensor]), MOVE_SPEED[task])

    def __call__(self, xpos, xmat, sensordata):
        standing = tolerance(
            xpos[self.torso, 2], STAND_HEIGHT, math.inf, STAND_HEIGHT / 2,
            "gaussian", 0.1,
        )  # fmt: skip
        upright = (1 + xmat[self.torso, 2, 2]) / 2
        stand = (3 * standing + upright) / 4
        if self.move_speed == 0:
            return stand
        speed = sensordata[self.velocity_index]
        move = tolerance(
            speed, self.move_speed, math.inf, self.move_speed / 2, "linear", 0.5
        )
        return stand * (5 * move + 1) / 6


def upright_state(model: mujoco.MjModel, rng: np.random.Generator, noise: float):
    """``(qpos, qvel)``: the walker standing (its ``qpos0``) with uniform noise of
    ``+-noise`` on every joint angle and velocity."""
    qpos = model.qpos0 + rng.uniform(-noise, noise, model.nq)
    qvel = rng.uniform(-noise, noise, model.nv)
    return qpos, qvel


class SuiteReturns(NamedTuple):
    """Returns of ``episodes`` episodes in ``dm_control`` (``(episodes,)``)."""

    returns: np.ndarray
    protocol: str
    task: str

    def summary(self) -> dict:
        r = self.returns
        return {"task": self.task, "protocol": self.protocol, "episodes": len(r),
                "mean": float(r.mean()), "std": float(r.std()), "min": float(r.min()),
                "max": float(r.max())}  # fmt: skip


class SuiteEngine:
    """``dm_control`` itself as an engine (:mod:`sim.engine`): one episode of an
    environment, batch of one; its physics, its reward, and ``done`` from the
    mapping's fall conditions (the default mapping has none, as the suite's episodes
    do not end early: only a state that is not finite ends one).

    ``reset(None)`` keeps the state the environment's own ``reset`` drew (the suite's
    episode initialisation); ``reset(start)`` puts ``start`` (fields ``(1, n)``) in
    its place, through ``reset_context`` as dm_control's tasks do.
    """

    def __init__(self, env, rmap):
        self.env, self.rmap = env, rmap

    def reset(self, start: Start | None) -> State:
        physics = self.env.physics
        if start is not None:
            with physics.reset_context():
                physics.data.qpos[:] = start.qpos[0]
                physics.data.qvel[:] = start.qvel[0]
        return self._state(None)

    def step(self, state: State, action: Action) -> State:
        reward = self.env.step(np.asarray(action.ctrl[0], np.float64)).reward
        return self._state(np.array([reward]))

    def _state(self, reward) -> State:
        """A copy of the state (dm_control steps its data in place)."""
        data = self.env.physics.data
        obs = Observation(*(np.array(x, np.float64)[None] for x in (
            data.qpos, data.qvel, data.sensordata)))  # fmt: skip
        return make_state(self.rmap, None, obs, reward)


def evaluate(
    spec,
    params,
    gains,
    *,
    task: str = "walk",
    protocol: str = "suite",
    episodes: int = 20,
    seed: int = 0,
    noise: float = 0.01,
    steps: int = EPISODE_STEPS,
    mapping: dict | None = None,
) -> SuiteReturns:
    """Run one controller (``params``, ``gains`` unbatched) in
    ``dm_control.suite.load("walker", task)``: its physics, its reward.

    ``protocol``: ``"suite"``, the suite's own episodes (random joint angles and
    orientation: the walker starts falling), or ``"upright"``, the standing pose with
    uniform noise ``+-noise`` on every coordinate and velocity. Episode ``e`` is
    seeded ``seed + e``. The network (``spec.dt`` = 25 ms, the suite's control step)
    runs in the loop of :func:`onn_jax.sim.rollout`, with dm_control as its
    engine; a return is the sum of the suite's rewards, in float32.
    """
    suite = _suite()
    if protocol not in ("suite", "upright"):
        raise ValueError(f"protocol must be 'suite' or 'upright', got {protocol!r}")
    if abs(spec.dt - CONTROL_DT) > 1e-9:
        raise ValueError(f"spec.dt must be the suite's control step {CONTROL_DT} s")
    model = walker_model()
    rmap = robot_map(model, walker_mapping() if mapping is None else mapping)
    one = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32)[None], (params, gains))
    push = Push(*(jnp.zeros(1) for _ in range(3)))
    returns = []
    for e in range(episodes):
        env = suite.load("walker", task, task_kwargs={"random": seed + e})
        env.reset()
        start = None
        if protocol == "upright":
            qpos, qvel = upright_state(model, np.random.default_rng(seed + e), noise)
            start = Start(qpos[None], qvel[None])
        metrics, _ = closed_loop(
            spec, RolloutConfig(), rmap, *one, push, steps, SuiteEngine(env, rmap),
            start, record=False, scan=False,
        )  # fmt: skip
        returns.append(float(metrics.task_return[0]))
    return SuiteReturns(np.asarray(returns), protocol, task)
