"""PSO or NG-PSO in the loop: train the controller on the walking score in simulation.

A particle is ``theta = [ravel_params(onn), k_a (S x J), k_c (S x J)]`` (63 + 36
for the biped), and ``k_q (S x J)`` after them where the reflex is trained: the
network's parameters, the gains from the robot's ``S`` mapped sensors to every
neuron's ``Pa`` and ``Pc`` input of each joint (shared by the joint's neurons;
``Pb`` gains stay 0) and the set-point reflex ``k_q``.
The swarm starts around an imitation-trained controller ``theta*`` (particle 0 is
``theta*`` itself) inside a box ``theta* +- r`` whose half-widths ``r`` keep the
frequencies within 2% (the joints must stay in step), let biases and phases move,
and give the reflex ``reflex_range`` (0 by default: the reflex is not trained and
stays where it starts).

Fitness, lower is better: ``-score + lambda RMSE`` with the walking score of
:mod:`onn_jax.sim.rollout` and the imitation RMSE of the network's closed-form outputs
against the reference gait (``lambda = imitation_weight``), the two fitnesses
combined. The natural-gradient term of Eq. 8 comes from sampled episodes in
simulation: eNAC with parameter noise, ``M`` rollouts at ``theta + sigma r eps`` a
particle, ``psi_m = eps_m / (sigma r)``, ``R_m`` the negated fitness, and the
regression of :func:`natural_gradient.enac_regression`. That term is
``estimator="enac"``; the default ``"none"`` leaves it out (plain PSO: Eq. 8 with
``c3 = 0``), which scores each particle once an iteration instead of ``M + 1`` times.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from onn_jax._src import pso
from onn_jax._src.fitness import rmse
from onn_jax._src.natural_gradient import enac_regression
from onn_jax._src.network import (
    NetworkSpec,
    ONNParams,
    closed_form,
    ravel_params,
    unravel_params,
)
from onn_jax._src.pso import CLIP, Bounds, PSOHyperparams
from onn_jax._src.sim.inputs import FeedbackGains, Push, Start
from onn_jax._src.sim.robot import Robot
from onn_jax._src.sim.rollout import RolloutConfig, rollout
from onn_jax._src.training.config import WalkTrainConfig


class WalkTrainResult(NamedTuple):
    params: ONNParams
    gains: FeedbackGains
    score: float
    history: np.ndarray  # best fitness after every iteration
    wall_time: float


def mode_size(num_sensors: int, num_joints: int) -> int:
    """The get-up mode's entries in ``theta``: ``K_r (S J)``, ``r_0 (J)``, ``w_g (S)``
    and ``c_g (1)``."""
    return num_sensors * num_joints + num_joints + num_sensors + 1


def pack(params: ONNParams, gains: FeedbackGains, reflex: bool = False) -> jnp.ndarray:
    """``theta`` from a controller (gains averaged over each joint's neurons), with
    the set-point reflex ``k_q`` at the end if ``reflex``, and after it the get-up
    mode ``[K_r, r_0, w_g, c_g]`` where the gains hold one."""
    ka = jnp.mean(gains.pa, axis=-1).reshape(-1)
    kc = jnp.mean(gains.pc, axis=-1).reshape(-1)
    parts = [ravel_params(params), ka, kc]
    if reflex:
        kq = jnp.zeros_like(ka) if gains.setpoint is None else gains.setpoint
        parts.append(jnp.reshape(kq, -1))
        if gains.has_mode:
            parts += [jnp.reshape(jnp.asarray(gains.recover), -1),
                      jnp.reshape(jnp.asarray(gains.recover_bias), -1),
                      jnp.reshape(jnp.asarray(gains.gate), -1),
                      jnp.reshape(jnp.asarray(gains.gate_bias), -1)]  # fmt: skip
    return jnp.concatenate(parts)


def unpack(
    spec: NetworkSpec, theta, num_sensors: int, setpoint=None
) -> tuple[ONNParams, FeedbackGains]:
    """The controller of ``theta (..., P + 2 S J)``, or ``(..., P + 3 S J)`` with the
    reflex, or that and :func:`mode_size` more with the get-up mode; a reflex that
    ``theta`` does not hold is ``setpoint (S, J)`` (or zero)."""
    d = spec.num_params
    j = spec.num_joints
    k = num_sensors * j
    theta = jnp.asarray(theta)
    batch = theta.shape[:-1]
    shape = batch + (num_sensors, j, 1)
    full = batch + (num_sensors, j, spec.neurons_per_joint)
    ka = jnp.broadcast_to(theta[..., d : d + k].reshape(shape), full)
    kc = jnp.broadcast_to(theta[..., d + k : d + 2 * k].reshape(shape), full)
    mode = {}
    if theta.shape[-1] in (d + 3 * k, d + 3 * k + mode_size(num_sensors, j)):
        kq = theta[..., d + 2 * k : d + 3 * k].reshape(shape[:-1])
        rest = theta[..., d + 3 * k :]
        if rest.shape[-1]:
            mode = dict(
                recover=rest[..., :k].reshape(shape[:-1]),
                recover_bias=rest[..., k : k + j],
                gate=rest[..., k + j : k + j + num_sensors],
                gate_bias=rest[..., -1],
            )
    else:
        kq = jnp.zeros(shape[:-1]) if setpoint is None else setpoint
        kq = jnp.broadcast_to(jnp.asarray(kq, theta.dtype), shape[:-1])
    gains = FeedbackGains(ka, jnp.zeros(full), kc, kq, **mode)
    return unravel_params(spec, theta[..., :d]), gains


def half_widths(
    spec: NetworkSpec, params: ONNParams, num_sensors: int, reflex_range: float = 0.0
) -> jnp.ndarray:
    """Box half-widths ``r`` around ``theta*`` (module docstring); the reflex's,
    ``reflex_range``, only if it is positive (else ``theta`` does not hold it)."""
    r = ONNParams(
        w=jnp.full_like(params.w, 0.08),
        v1=0.02 * jnp.abs(params.v1),
        v2=jnp.full_like(params.v2, 0.3),
        bias=jnp.full_like(params.bias, 0.1),
        d=jnp.full_like(params.d, 0.3),
    )
    k = num_sensors * spec.num_joints
    widths = [ravel_params(r), jnp.full(k, 0.5), jnp.full(k, 0.01)]
    if reflex_range > 0:
        widths.append(jnp.full(k, reflex_range))
    return jnp.concatenate(widths)


def train_walking(
    key,
    robot: Robot,
    spec: NetworkSpec,
    params: ONNParams,
    t,
    y_teach,
    config: WalkTrainConfig | None = None,
    hp: PSOHyperparams | None = None,
    gains: FeedbackGains | None = None,
    rollout_config: RolloutConfig | None = None,
    callback=None,
    task=None,
) -> WalkTrainResult:
    """PSO, or NG-PSO (``config.estimator``), on the walking fitness, from the
    controller ``params`` (and ``gains``).

    ``robot``: the biped of :func:`onn_jax.sim.make_biped` or any
    :func:`onn_jax.sim.make_robot`. ``y_teach (T, J)`` at times ``t (T,)``
    is the imitation target of the RMSE term (in :func:`onn_jax.train`'s order).
    ``hp`` as in :func:`onn_jax.pso.ask` (default the constriction preset with ``c3 =
    0.5``): ``c3`` weighs the direction, here the eNAC natural gradient of the
    parameter-noise policy (:func:`parameter_noise_enac`), which is already a step in
    the box's units; with ``estimator="none"`` there is no direction.
    ``callback(iteration, best_fitness)`` after every iteration; a true return value
    stops the run there (a time budget, say), with the best found so far. On MJX an
    iteration (the eNAC episodes, the swarm's move, every rollout, the bookkeeping)
    is one compiled call; on the C engine the physics runs from the host. ``task``:
    a reward of the state (:class:`onn_jax.suite.WalkerTask`); with one, the
    task's return replaces the walking score in the fitness.
    """
    config = WalkTrainConfig() if config is None else config
    rcfg = RolloutConfig() if rollout_config is None else rollout_config
    hp = PSOHyperparams.constriction(c3=0.5) if hp is None else hp
    num_sensors = robot.map.num_sensors
    if gains is None:
        gains = FeedbackGains.zeros(spec, num_sensors=num_sensors)
    steps = round(config.horizon / spec.dt)
    t = jnp.asarray(t, jnp.float32)
    y_teach = jnp.asarray(y_teach, jnp.float32)
    centre = pack(params, gains, reflex=config.reflex_range > 0)
    r = half_widths(spec, params, num_sensors, config.reflex_range)
    fixed = gains.setpoint  # the reflex where the swarm does not move it
    bounds = Bounds.box(centre - r, centre + r, CLIP)
    began = time.perf_counter()
    k_init, k_push, key = jax.random.split(key, 3)
    k_start = jax.random.fold_in(k_push, 1)  # the pushes stay those of earlier runs
    reps = 1 + config.pushes + config.starts
    push = Push.random(k_push, reps, config.push_force, config.horizon)
    pushed = (jnp.arange(reps) >= 1) & (jnp.arange(reps) <= config.pushes)
    push = push._replace(force=jnp.where(pushed, push.force, 0.0))
    noisy = Start.noisy(k_start, robot, reps, config.start_noise)
    keep = (jnp.arange(reps) > config.pushes)[:, None]
    rest = Start.of(robot, None, reps)
    start = Start(*(jnp.where(keep, a, b) for a, b in zip(noisy, rest, strict=True)))

    def fitness(theta) -> jnp.ndarray:
        num = theta.shape[0]
        p1, g1 = unpack(spec, theta, num_sensors, fixed)
        p, g = jax.tree.map(lambda x: jnp.repeat(x, reps, axis=0), (p1, g1))
        pushes = Push(*(jnp.tile(x, num) for x in push))
        starts = Start(*(jnp.tile(x, (num, 1)) for x in start))
        m = rollout(
            robot, spec, p, steps, g, pushes, config=rcfg, engine=config.engine,
            task=task, start=starts,
        )  # fmt: skip
        measure = m.score if task is None else m.task_return
        score = jnp.mean(jnp.asarray(measure).reshape(num, reps), axis=1)
        imit = rmse(closed_form(spec, p1, t) - y_teach, axis=(-2, -1))
        return -score + config.imitation_weight * imit

    swarm = pso.PSO(config.num_particles, bounds)

    def generation(key, state):
        """One iteration of the swarm: the eNAC direction, Eq. 8-9, the fitness and
        the bookkeeping."""
        k_move, k_ng = jax.random.split(key)
        direction = None
        if config.estimator == "enac":
            direction = parameter_noise_enac(k_ng, fitness, state.position, r, config)
        pos, state = swarm.ask(k_move, state, hp, direction)
        return swarm.tell(pos, fitness(pos), state)

    if config.engine == "mjx":  # traceable physics: one compiled generation
        generation = jax.jit(generation)
    noise = jax.random.uniform(
        k_init, (config.num_particles, centre.size), minval=-1.0, maxval=1.0
    )
    position = centre + config.init_spread * r * noise.at[0].set(0.0)
    state = swarm.init(position, fitness(position))
    history = []
    for it in range(config.iterations):
        key, k_gen = jax.random.split(key)
        state, metrics = generation(k_gen, state)
        history.append(float(metrics.best_fitness))
        if callback is not None and callback(it + 1, history[-1]):
            break
    best_p, best_g = unpack(spec, state.gbest, num_sensors, fixed)
    return WalkTrainResult(
        best_p,
        best_g,
        -float(state.gbest_fitness),
        np.asarray(history),
        time.perf_counter() - began,
    )


def parameter_noise_enac(key, fitness, positions, r, config):
    """Per particle: ``M`` perturbed rollouts and the eNAC regression ``(S, d)``.

    Returned in units of the box (``sigma^2 r^2`` times the regression in ``eps``),
    the ascent direction of ``-fitness``.
    """
    s, d = positions.shape
    m = config.num_episodes
    eps = jax.random.normal(key, (s, m, d))
    scale = config.sigma * r
    perturbed = (positions[:, None] + scale * eps).reshape(s * m, d)
    returns = -fitness(perturbed).reshape(s, m)
    psi = eps / scale  # grad log N(theta + scale eps; theta, scale^2)
    g = jax.vmap(enac_regression)(psi, returns).natural_gradient
    # Fisher of the parameter noise is diag(1 / scale^2): g is already natural.
    return g
