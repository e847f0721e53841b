"""The DeepMind control suite's locomotion domains as robots (the walker, the cheetah,
the hopper, the quadruped, the swimmer), their tasks' rewards in JAX
(:mod:`sim.tasks`), their own episodes' starts, and the evaluation of a controller in
``dm_control`` itself.

The models come from the installed ``dm-control`` package (the ``control-suite``
extra) at run time. A domain's default mapping drives each of its motors through a PD
law and reads the torso's pitch, its pitch rate and the forward velocity of its
subtree. The walker's six motors (hip, knee and ankle of each leg, gears 100, 50 and
20, controls in ``[-1, 1]``) take the network's outputs in the biped's joint order;
its joints turn about ``-y`` where the biped's turn about ``+y``, so each output
enters with ``scale = -1`` and the signs are the biped's
(:data:`onn_jax.network.BIPED_JOINTS`). The other domains' outputs are their
actuators in the model's order: the cheetah's and hopper's motors through the PD law,
the quadruped's twelve position servos (a yaw joint and two tendons a leg, lift and
extend, each filtered) with the network's output as their control. The quadruped has
a free root: its sensors are the torso's accelerometer and gyro (times 0.1) and its
velocimeter (at rest the accelerometer reads gravity in the torso's frame, the
orientation a controller needs to right itself). The swimmer (6 or 15 links, a motor
between each two) swims in a plane toward a target placed at random each episode:
its sensors are the target's direction from its nose in its head's frame (a unit
view of the model's ``target_pos``, ``nose_pos`` and head-axis sensors,
:mod:`sim.signals`), and its head's velocity and turn rate.

An episode is 1000 control steps (the walker's of 25 ms, ten 2.5 ms physics steps
each; the cheetah's of 10 ms; the hopper's and the quadruped's of 20 ms; the
swimmer's of 30 ms); its return is the sum of the rewards (at most 1000).
"""

from __future__ import annotations

import importlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from onn_jax._src.network import BIPED_JOINTS, NetworkSpec
from onn_jax._src.sim.engine import Action, Observation, State, make_state
from onn_jax._src.sim.inputs import Push, Start
from onn_jax._src.sim.robot import is_position_servo, robot_map
from onn_jax._src.sim.rollout import RolloutConfig, closed_loop
from onn_jax._src.sim.tasks import DOMAINS, split_name

CONTROL_DT = DOMAINS["walker"].control_dt  # the walker's
EPISODE_STEPS = DOMAINS["walker"].episode_steps
PHYSICS_STEPS = 10  # a walker's control step
TORSO_Z = 1.3  # the walker's torso height where rootz = 0, the model's standing pose


def _suite():
    try:
        from dm_control import suite
    except ImportError as err:
        raise ImportError(
            "the control suite's robots need dm-control: pip install "
            f"'onn_jax[control-suite]' ({err})"
        ) from None
    return suite


def _domain_task(name: str) -> tuple[str, str | None]:
    """``(domain, task)`` of a domain (``"walker"``, task None) or a task's name."""
    if "-" in name:
        return split_name(name)
    if name not in DOMAINS:
        raise ValueError(f"domain must be one of {sorted(DOMAINS)}, got {name!r}")
    return name, None


def suite_model(name: str = "walker") -> mujoco.MjModel:
    """A suite domain's ``MjModel``, from the installed ``dm_control`` package:
    ``name`` a domain (``walker``, ``cheetah``, ``hopper``, ``quadruped``) or a
    task's ``"DOMAIN-TASK"``, which the swimmer needs (its task is its number of
    links); the quadruped's as its walk and run build it (no walls, ball, terrain or
    rangefinders)."""
    domain, task = _domain_task(name)
    _suite()
    module = importlib.import_module(f"dm_control.suite.{domain}")
    if domain == "quadruped":
        from dm_control.suite import common

        # The floor's size is only drawn (a plane collides everywhere).
        xml, assets = module.make_model(floor_size=10), common.ASSETS
    elif domain == "swimmer":
        if task is None:
            raise ValueError(
                "the swimmer's model is its task's: name 'swimmer-swimmer6' or "
                "'swimmer-swimmer15'"
            )
        xml, assets = module.get_model_and_assets(int(task.removeprefix("swimmer")))
    else:
        xml, assets = module.get_model_and_assets()
    return mujoco.MjModel.from_xml_string(xml, assets)


def walker_model() -> mujoco.MjModel:
    """The walker's ``MjModel``, from the installed ``dm_control`` package."""
    return suite_model("walker")


def suite_task(name: str, model: mujoco.MjModel | None = None):
    """The reward of the suite's task ``name`` (``"DOMAIN-TASK"``, one of
    :data:`onn_jax.suite.TASKS`) for its domain's ``model``."""
    domain, task = split_name(name)
    model = suite_model(name) if model is None else model
    return DOMAINS[domain].task.of(model, task)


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


SENSORS = ("torso", "state")


def suite_mapping(
    name: str,
    kp: float | None = None,
    kd: float | None = None,
    sensors: str = "torso",
) -> dict:
    """A suite domain's default mapping (module docstring; ``name`` a domain or a
    task's name, as :func:`suite_model` takes): the walker's (:func:`walker_mapping`),
    or every motor of the model in its order, with the domain's PD gains unless
    ``kp``, ``kd`` are given (control units per rad and per rad/s); substeps from the
    domain's control step.

    ``sensors``: ``"torso"``, its pitch, pitch rate and forward speed (3; the
    quadruped's: its accelerometer, gyro and velocimeter, 9; the swimmer's: the
    target's direction from its nose in its head's frame, and its head's velocity
    and turn rate, 5), or ``"state"``, every joint's coordinate but the forward one
    (the sine and cosine of an unlimited hinge's, the torso's pitch) and every joint's
    velocity times 0.1 (velocities run about ten times the angles), the state a
    controller needs to right itself; a free root's coordinates, and the swimmer's
    (its place and heading in the pool), are left for the torso's sensors."""
    if sensors not in SENSORS:
        raise ValueError(f"sensors must be 'torso' or 'state', got {sensors!r}")
    domain, _ = _domain_task(name)
    facts = DOMAINS[domain]
    kp = facts.kp if kp is None else kp
    kd = facts.kd if kd is None else kd
    model = suite_model(name)
    free = [
        j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
    ]
    # Joints the state leaves to the torso's sensors: a free root; the swimmer's root,
    # its place and heading in the pool, which the target's view replaces.
    left = free
    if domain == "swimmer":
        left = [model.joint(k).id for k in ("rootx", "rooty", "rootz")]
    if domain == "walker":
        mapping = walker_mapping(kp, kd)
    else:
        outputs = []
        for a in range(model.nu):
            if is_position_servo(model, a):  # the quadruped's: control = set point
                outputs.append({"actuator": model.actuator(a).name, "mode": "position"})
            else:
                joint = model.joint(int(model.actuator_trnid[a, 0])).name
                outputs.append({"joint": joint, "mode": "torque", "kp": kp, "kd": kd})
        if free:  # a free root: the torso's own sensors, forward along the world's x
            torso = [
                {"sensor": name, "component": k, "scale": scale}
                for name, scale in (
                    ("imu_accel", 0.1),
                    ("imu_gyro", 0.1),
                    ("velocimeter", 1.0),
                )
                for k in range(3)
            ]
            forward = {"joint": model.joint(free[0]).name, "axis": [1.0, 0.0, 0.0]}
        elif domain == "swimmer":  # where the target is, and how the head moves
            torso = [
                {
                    "sensor": "target_pos",
                    "from": "nose_pos",
                    "along": f"head_{axis}",
                    "unit": True,
                }
                for axis in ("xaxis", "yaxis")
            ] + [
                {"sensor": sensor, "component": k, "scale": scale}
                for sensor, k, scale in (
                    ("head_vel", 0, 1.0),
                    ("head_vel", 1, 1.0),
                    ("head_gyro", 2, 0.1),
                )
            ]
            forward = {"joint": "rootx"}
        else:
            torso = [
                {"joint": "rooty"},
                {"joint": "rooty", "velocity": True},
                {"sensor": "torso_subtreelinvel", "component": 0},
            ]
            forward = {"joint": "rootx"}
        mapping = {
            "outputs": outputs,
            "sensors": torso,
            "fall": [],
            "forward": forward,
            "push": {"body": model.body(1).name},
            "substeps": round(facts.control_dt / model.opt.timestep),
        }
    if sensors == "state":
        coordinates = []
        for j in range(model.njnt):
            joint = model.joint(j).name
            if joint == "rootx" or j in left:
                continue
            if (
                model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
                and not (model.jnt_limited[j])
            ):  # turns all the way round: its sine and cosine
                coordinates += [{"joint": joint, "function": f} for f in ("sin", "cos")]
            else:
                coordinates.append({"joint": joint})
        velocities = [
            {"joint": model.joint(j).name, "velocity": True, "scale": 0.1}
            for j in range(model.njnt)
            if j not in left
        ]
        mapping["sensors"] = (
            coordinates + velocities + (mapping["sensors"] if left else [])
        )
    return mapping


PROTOCOLS = ("suite", "upright")
UPRIGHT_NOISE = 0.01  # the upright protocol's noise (rad or m, and per second)


def suite_starts(
    name: str, seeds, protocol: str = "suite", noise: float = UPRIGHT_NOISE
) -> Start:
    """The initial states ``(len(seeds), n)`` of episodes of task ``name``, episode
    ``i`` seeded ``seeds[i]``.

    ``protocol``: ``"suite"``, the suite's own episodes as ``dm_control``'s ``reset``
    leaves them (``task_kwargs={"random": seed}``: random joint angles; the
    cheetah's after its 200 settling steps), or ``"upright"``, the model's standing
    pose with uniform noise ``+-noise`` (:func:`upright_state`, the generator
    seeded ``seed``), as :func:`evaluate` draws them.

    The swimmer's episodes also place its target at random, in the model, where a
    start (a state) cannot hold it: its start is the episode's swimmer moved by the
    model's target's place less the episode's. The pool has no walls and its
    contacts are off, so the physics does not depend on where the swimmer is: seen
    from the swimmer, the moved start is the episode's, with the target where
    :func:`suite_model` has it."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be 'suite' or 'upright', got {protocol!r}")
    suite = _suite()
    domain, task = split_name(name)
    if domain == "swimmer" and protocol == "upright":
        raise ValueError(
            "the swimmer has no upright protocol (its episodes differ in where the "
            "target is, which a start cannot hold): protocol='suite'"
        )
    qpos, qvel = [], []
    # The model gives the upright pose, or the place the swimmer's starts move to.
    model = suite_model(name) if protocol == "upright" or domain == "swimmer" else None
    for seed in seeds:
        if protocol == "upright":
            q, v = upright_state(model, np.random.default_rng(int(seed)), noise)
        else:
            env = suite.load(domain, task, task_kwargs={"random": int(seed)})
            env.reset()
            q, v = env.physics.data.qpos.copy(), env.physics.data.qvel
            if domain == "swimmer":  # rootx and rooty, the first two coordinates
                named = env.physics.named.model.geom_pos
                target = model.geom("target").pos
                q[:2] += target[:2] - named["target"][:2]
        qpos.append(np.array(q))
        qvel.append(np.array(v))
    return Start(np.stack(qpos), np.stack(qvel))


def upright_state(model: mujoco.MjModel, rng: np.random.Generator, noise: float):
    """``(qpos, qvel)``: the model's standing pose (its ``qpos0``) with uniform noise
    of ``+-noise`` on every joint angle and velocity."""
    qpos = model.qpos0 + rng.uniform(-noise, noise, model.nq)
    qvel = rng.uniform(-noise, noise, model.nv)
    return qpos, qvel


class SuiteReturns(NamedTuple):
    """Returns of ``episodes`` episodes in ``dm_control`` (``(episodes,)``)."""

    returns: np.ndarray
    protocol: str
    task: str

    def summary(self) -> dict:
        """Mean, std, min and max, and every episode's return in episode order (a
        mean hides which starts a controller fails from)."""
        r = self.returns
        return {"task": self.task, "protocol": self.protocol, "episodes": len(r),
                "mean": float(r.mean()), "std": float(r.std()), "min": float(r.min()),
                "max": float(r.max()), "returns": [float(x) for x in r]}  # fmt: skip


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


def full_name(task: str) -> str:
    """``"DOMAIN-TASK"``; a bare walker task (``"walk"``) is the walker's."""
    return task if "-" in task else f"walker-{task}"


def evaluate(
    spec,
    params,
    gains,
    *,
    task: str = "walker-walk",
    protocol: str = "suite",
    episodes: int = 20,
    seed: int = 0,
    noise: float = UPRIGHT_NOISE,
    steps: int | None = None,
    mapping: dict | None = None,
) -> SuiteReturns:
    """Run one controller (``params``, ``gains`` unbatched) in
    ``dm_control.suite.load(domain, task)``: its physics, its reward, its episodes.

    ``task``: ``"DOMAIN-TASK"`` (:data:`onn_jax.suite.TASKS`; a bare ``"walk"``,
    ``"stand"`` or ``"run"`` is the walker's). ``protocol``: ``"suite"``, the suite's
    own episodes (the walker's start with random joint angles and orientation: it
    starts falling), or ``"upright"``, the model's standing pose with uniform noise
    ``+-noise`` on every coordinate and velocity. Episode ``e`` is seeded ``seed +
    e``; ``steps`` control steps (default the suite's episode, 1000). The network
    (``spec.dt`` = the domain's control step) runs in the loop of
    :func:`onn_jax.sim.rollout`, with dm_control as its engine (``mapping``: default
    :func:`suite_mapping`); a return is the sum of the suite's rewards.
    """
    suite = _suite()
    name = full_name(task)
    domain, task_name = split_name(name)
    facts = DOMAINS[domain]
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be 'suite' or 'upright', got {protocol!r}")
    if abs(spec.dt - facts.control_dt) > 1e-9:
        raise ValueError(
            f"spec.dt = {spec.dt:g} s must be the {domain}'s control step "
            f"{facts.control_dt:g} s"
        )
    steps = facts.episode_steps if steps is None else steps
    model = suite_model(name)
    rmap = robot_map(model, suite_mapping(name) if mapping is None else mapping)
    one = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32)[None], (params, gains))
    push = Push(*(jnp.zeros(1) for _ in range(3)))
    returns = []
    upright = None
    if protocol == "upright":
        upright = suite_starts(name, seed + np.arange(episodes), protocol, noise)
    for e in range(episodes):
        env = suite.load(domain, task_name, task_kwargs={"random": seed + e})
        env.reset()
        start = None
        if upright is not None:
            start = Start(upright.qpos[e : e + 1], upright.qvel[e : e + 1])
        metrics, _ = closed_loop(
            spec, RolloutConfig(), rmap, *one, push, steps, SuiteEngine(env, rmap),
            start, record=False, scan=False,
        )  # fmt: skip
        returns.append(float(metrics.task_return[0]))
    return SuiteReturns(np.asarray(returns), protocol, name)
