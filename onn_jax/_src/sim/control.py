"""Controllers learnt from a robot's own task: the whole network and its feedback
searched on the task's return by PSO or NG-PSO (the paper's method), or by evosax's
CMA-ES or OpenAI-ES as peers, over starts drawn from the task's own start
distribution, scored on held-out starts.

The network follows the robot (:func:`robot_spec`): one joint an output of the
mapping, ``dt`` the control step, every joint's leader coupled to joint 0's (one
rhythm), and the frequency band ``[f_min, f_max]`` the task needs. Euler's step of
Eq. 2 is stable while ``T2 v1_max^2 dt < 1``; the spec takes ``T2 = min(0.2, 0.5 /
(v1_max^2 dt))``, half the bound.

A particle is ``theta = [ravel_params(onn), K_a, K_c, K_q]`` (:func:`sim.learn.pack`)
in the box of :func:`control_box`: amplitudes ``w`` in ``[0, amplitude]``, every
neuron's ``v1`` in the band, phases ``v2`` and ``d`` in ``[-pi, pi]``, biases in
``+-bias``, the neurons' sensor gains in ``+-gain`` and the set-point reflex in
``+-reflex`` (network output units per sensor unit); with ``get_up="gate"`` the
get-up mode of :mod:`sim.inputs` after them: its law ``K_r`` in ``+-reflex`` and
``r_0`` in ``+-bias``, the gate's weights and bias in ``+-gate``. Fitness, lower is
better, is the negated mean task return over ``K`` training starts, the same ``K`` for
every particle of an iteration. A uniform ``theta`` is ``J N`` unrelated
frequencies, no gait, and its feedback, at random gains, drowns the rhythm it would
steer: so PSO first searches the gait family (:mod:`sim.family`, every point one
rhythm) for ``config.family`` of the budget, then the whole box from the family's
personal bests; its swarm in the box starts there, or uniform or rhythmic
(:func:`rhythmic_draw`) without the family stage. PSO keeps one set of training
starts for the run (its personal bests compare across iterations); evosax's methods
draw ``K`` fresh starts every iteration (``config.fresh_starts``). A best sample
on one set of starts is chosen for that set's luck (the largest of many noisy
means), so the controller returned is the candidate ``c_t`` of the iteration ``t``
that scores best on ``V`` held-aside validation starts, ``argmin_t F_val(c_t)``:
evosax's mean ``m_t``, or PSO's best particle each time it improves
(``config.choose_on``; "training" keeps the best sample on the fixed training
starts). After ``config.restart`` iterations without a
better choice, an evosax strategy starts again from the controller chosen with its
initial standard deviation, as IPOP-CMA-ES restarts a stalled search (a shrunk step
size samples too near the mean to find what is left to gain). The reported score is
the mean over held-out starts, which neither the search nor the choice saw.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from onn_jax._src import pso
from onn_jax._src.network import NetworkSpec, ONNParams, ravel_params, unravel_params
from onn_jax._src.pso import Bounds, PSOHyperparams
from onn_jax._src.sim.family import (
    family_box,
    family_theta,
    harmonics,
    travelling_wave,
)
from onn_jax._src.sim.inputs import FeedbackGains, Start
from onn_jax._src.sim.learn import mode_size, pack, parameter_noise_enac, unpack
from onn_jax._src.sim.robot import Robot
from onn_jax._src.sim.rollout import rollout
from onn_jax._src.training.config import ControlConfig


def robot_spec(
    robot: Robot,
    neurons_per_joint: int = 2,
    max_frequency: float = 3.0,
) -> NetworkSpec:
    """The network for ``robot`` (module docstring): ``J`` = the mapping's outputs,
    ``dt`` = its control step (``timestep x substeps``), neurons up to
    ``max_frequency`` Hz, joint 0's leader leading every other joint's."""
    if max_frequency <= 0:
        raise ValueError(f"max_frequency must be positive, got {max_frequency}")
    dt = float(robot.model.opt.timestep) * robot.map.substeps
    v1_max = 2 * math.pi * max_frequency
    if v1_max * dt >= math.pi:
        raise ValueError(
            f"max_frequency = {max_frequency:g} Hz is above the control step's "
            f"Nyquist frequency {0.5 / dt:g} Hz"
        )
    joints = robot.map.num_outputs
    return NetworkSpec(
        num_joints=joints,
        neurons_per_joint=neurons_per_joint,
        inter_edges=tuple((0, j) for j in range(1, joints)),
        dt=dt,
        T2=min(0.2, 0.5 / (v1_max**2 * dt)),
        v1_max=v1_max,
        joint_names=tuple(robot.map.names),
    )


class ControlResult(NamedTuple):
    """The controller returned, its mean return on the starts that chose it (the
    validation starts, or the training starts where none were given or
    ``config.choose_on`` is ``"training"``), that choice's fitness after the first
    draw and after every iteration, the iterations run, the wall time (s), the
    strategy's restarts and the candidates scored on the validation starts."""

    params: ONNParams
    gains: FeedbackGains
    train_return: float
    history: np.ndarray
    iterations: int
    wall_time: float
    restarts: int = 0
    validations: int = 0


def control_box(spec: NetworkSpec, num_sensors: int, config: ControlConfig) -> Bounds:
    """The search box of ``theta`` (module docstring), as :class:`Bounds`."""
    j, n = spec.num_joints, spec.neurons_per_joint
    lo_v1 = 2 * math.pi * config.min_frequency
    if not lo_v1 < spec.v1_max:
        raise ValueError(
            f"min_frequency = {config.min_frequency:g} Hz is not below the network's "
            f"v1_max = {spec.v1_max:g} rad/s"
        )
    template = ONNParams(
        w=np.zeros((j, n)), v1=np.zeros((j, n)), v2=np.zeros((j, n)),
        bias=np.zeros(j), d=np.zeros(spec.num_params - j * (3 * n + 1)),
    )  # fmt: skip

    def flat(w, v1, v2, bias, d):
        parts = ONNParams(*(np.full_like(x, v) for x, v in zip(
            template, (w, v1, v2, bias, d), strict=True)))  # fmt: skip
        return np.asarray(ravel_params(parts))

    k = num_sensors * j
    half = [config.gain] * 2 * k + [config.reflex] * k
    if config.get_up == "gate":
        half += [config.reflex] * k + [config.bias] * j + [config.gate] * (
            num_sensors + 1)  # fmt: skip
    half = np.asarray(half)
    lower = np.concatenate([flat(0.0, lo_v1, -math.pi, -config.bias, -math.pi), -half])
    upper = np.concatenate(
        [flat(config.amplitude, spec.v1_max, math.pi, config.bias, math.pi), half]
    )
    return Bounds.box(jnp.asarray(lower, jnp.float32), jnp.asarray(upper, jnp.float32))


def rhythmic_draw(
    key,
    spec: NetworkSpec,
    bounds: Bounds,
    num: int,
    num_sensors: int,
    quiet: float = 0.25,
) -> jax.Array:
    """``(num, D)`` first positions in ``bounds`` (:func:`control_box` of
    ``num_sensors``), each particle one rhythm and one posture.

    Uniform in the box, but: neuron ``k`` of every joint runs at the ``k + 1``-th
    harmonic of one fundamental ``f`` drawn in the band, ``v1_jk = min((k + 1) f,
    v1_max)``, at one phase ``v2_jk = v2_0k`` (each joint's output periodic, the same
    period and waveform for all, so that the joint shifts alone relate the joints);
    the odd particles' shifts are a wave travelling along the joints' order, ``d_ij =
    wrap(-phi (j - i))`` for one ``phi`` uniform in ``[-pi, pi]`` (a chain's swimming
    wave; two joints at ``phi = pi`` alternate); the biases and the feedback after
    the network's ``P`` coordinates are uniform in ``quiet`` times their half-widths
    about the box's centre (zero), and the set-point reflex of sensor ``s`` is one
    such draw for every joint (``K_q[s, j] = K_q[s, 0]``: a sensor bends the whole
    body one way)."""
    k_box, k_f, k_phi = jax.random.split(key, 3)
    j, n, p = spec.num_joints, spec.neurons_per_joint, spec.num_params
    lo, hi = bounds.lower, bounds.upper
    theta = pso.draw(k_box, num, bounds)
    centre = (hi[p:] + lo[p:]) / 2
    theta = theta.at[:, p:].set(centre + quiet * (theta[:, p:] - centre))
    net, gains = unpack(spec, theta, num_sensors)
    lo_v1, hi_v1 = unravel_params(spec, jnp.stack([lo[:p], hi[:p]])).v1[:, 0, 0]
    f = jax.random.uniform(k_f, (num,), minval=lo_v1, maxval=hi_v1)
    phi = jax.random.uniform(k_phi, (num,), minval=-math.pi, maxval=math.pi)
    odd = (jnp.arange(num) % 2 == 1)[:, None]
    net = net._replace(
        v1=harmonics(spec, f, hi_v1),
        v2=jnp.broadcast_to(net.v2[:, :1], (num, j, n)),
        bias=net.bias * quiet,
        d=jnp.where(odd, travelling_wave(spec, phi), net.d),
    )
    reflex = gains.setpoint
    gains = gains._replace(setpoint=jnp.broadcast_to(reflex[..., :1], reflex.shape))
    out = jax.vmap(lambda q, g: pack(q, g, reflex=True))(net, gains)
    return jnp.clip(out, lo, hi)


def train_control(
    key,
    robot: Robot,
    spec: NetworkSpec,
    task,
    starts: Start,
    config: ControlConfig | None = None,
    hp: PSOHyperparams | None = None,
    params: ONNParams | None = None,
    gains: FeedbackGains | None = None,
    callback=None,
    draw=None,
    validation: Start | None = None,
) -> ControlResult:
    """PSO, NG-PSO, CMA-ES or OpenAI-ES (``config.method``, ``config.estimator``) on
    the task's return (module docstring); ``config.horizon`` control steps a rollout
    (None: 1000, the suite's episode).

    Args:
      key: PRNG key of the search's draws.
      robot: any :class:`onn_jax.sim.Robot`.
      spec: its network (:func:`robot_spec`).
      task: the reward (:mod:`sim.tasks`), a hashable ``reward(TaskInputs)``.
      starts: the training starts, :class:`Start` fields ``(K, n)`` (the suite's:
        :func:`onn_jax.suite.suite_starts`): the first iteration's, or the run's
        with fixed training starts.
      config: :class:`ControlConfig`.
      hp: Eq. 8's hyperparameters (default Clerc's constriction, ``c3 = 0.5`` with
        eNAC).
      params, gains: a warm start (an imitation-trained controller, say): particle 0,
        clipped into the box.
      callback: ``callback(iteration, best_fitness, elapsed_s)`` after every
        iteration; a true return stops the run.
      draw: with fresh training starts, ``draw(iteration) -> Start`` (fields ``(K,
        n)``), iteration ``i``'s starts for ``i >= 1``, from the same distribution
        as ``starts`` and never the validation's or the held-out's.
      validation: the ``V`` starts (fields ``(V, n)``) that choose the controller
        returned (module docstring; needed with fresh training starts); None with
        fixed ones, or ``config.choose_on="training"``: the best sample on the
        training starts.
    """
    config = ControlConfig() if config is None else config
    c3 = 0.5 if config.estimator == "enac" else 0.0
    hp = PSOHyperparams.constriction(c3=c3) if hp is None else hp
    num_sensors = robot.map.num_sensors
    bounds = control_box(spec, num_sensors, config)
    steps = config.horizon or 1000
    fresh = config.fresh_starts
    if fresh and (draw is None or validation is None):
        raise ValueError(
            f"{config.label} draws fresh training starts (config.fresh_starts): give "
            "draw and validation, or training_starts='fixed'"
        )
    began = time.perf_counter()
    budget = 60 * config.minutes
    current = [starts]  # this iteration's training starts

    def fitness(theta, on=None):
        p, g = unpack(spec, theta, num_sensors)
        on = current[0] if on is None else on
        returns = task_returns(robot, spec, p, g, task, on, steps, config.engine)
        return -jnp.mean(returns, axis=1)

    validate = validation is not None and config.choose_on == "validation"
    scored, previous = 0, None  # candidates scored on the validation starts; the last

    def chosen(state, best, last):
        """The controller to return and its fitness: the best sample on the
        training starts, or this iteration's candidate (the search's mean, or its
        best sample) where it validates better than ``last``'s."""
        nonlocal scored, previous
        if not validate:  # the better of this stage's best and an earlier stage's
            return best if last is None or best[1] < last[1] else last
        candidate = search.mean(state) if fresh else best[0]
        if previous is not None and jnp.array_equal(candidate, previous):
            return last  # PSO's best unchanged: scored already
        scored, previous = scored + 1, candidate
        f = fitness(candidate[None], validation)[0]
        return (candidate, f) if last is None or f < last[1] else last

    k_init, key = jax.random.split(key)
    first = None
    if params is not None:
        if gains is None:
            gains = FeedbackGains.zeros(spec, num_sensors=num_sensors)
        first = pack(params, gains, reflex=True)
        if config.get_up == "gate" and not gains.has_mode:
            # The mode nearly shut: no law and the gate's bias at its lowest, so
            # the set points are the warm start's times 1 - sigmoid(-gate).
            shut = jnp.zeros(mode_size(num_sensors, spec.num_joints)).at[-1].set(
                -config.gate)  # fmt: skip
            first = jnp.concatenate([first, shut])
        if first.shape != bounds.lower.shape:
            raise ValueError(
                "the warm start holds a get-up mode and this search none "
                "(get_up='none'): search with get_up='gate'"
            )
        first = jnp.clip(first, bounds.lower, bounds.upper)
    if config.method == "pso":
        search = _pso(fitness, bounds, config, hp, spec, num_sensors, first is not None)
    else:
        search = _evosax(fitness, bounds, config, hp)
    state, best = search.init(k_init, first)
    pick = chosen(state, best, None)
    history = [float(pick[1])]
    it = stalled = restarts = 0
    while it < config.iterations:
        key, k_gen = jax.random.split(key)
        if fresh:
            current[0] = draw(it + 1)
        spent = max(it / config.iterations, (time.perf_counter() - began) / budget)
        if search.then is not None and spent >= search.share:
            search, state, best = search.then(k_gen, state)
        else:
            state, best = search.step(k_gen, state, best)
        it += 1
        pick = chosen(state, best, pick)
        history.append(float(pick[1]))
        stalled = 0 if history[-1] < history[-2] else stalled + 1
        if search.restart is not None and stalled == config.restart > 0:
            key, k_restart = jax.random.split(key)
            state = search.restart(k_restart, pick[0])
            stalled, restarts = 0, restarts + 1
        elapsed = time.perf_counter() - began
        if callback is not None and callback(it, history[-1], elapsed):
            break
        if elapsed > budget:
            break
    best_p, best_g = unpack(spec, pick[0], num_sensors)
    return ControlResult(
        best_p, best_g, -float(pick[1]), np.asarray(history), it,
        time.perf_counter() - began, restarts, scored,
    )  # fmt: skip


def task_returns(
    robot: Robot,
    spec: NetworkSpec,
    params: ONNParams,
    gains: FeedbackGains,
    task,
    starts: Start,
    steps: int,
    engine: str = "cpu",
):
    """The task's return ``(P, K)`` of each of ``P`` controllers (``params`` and
    ``gains`` with a leading axis ``P``) from each of the ``K`` starts (fields ``(K,
    n)``), over ``steps`` control steps on ``engine``: the score :func:`train_control`
    searches on and the held-out score of a robot without a suite."""
    num, k = int(np.shape(params.w)[0]), int(np.shape(starts.qpos)[0])
    p, g = jax.tree.map(lambda x: jnp.repeat(x, k, axis=0), (params, gains))
    tiled = Start(*(np.tile(np.asarray(x), (num, 1)) for x in starts))
    m = rollout(robot, spec, p, steps, g, engine=engine, task=task, start=tiled)
    return jnp.asarray(m.task_return).reshape(num, k)


# A run's training starts are episodes seeded from TRAIN_SEEDS on, its validation
# starts from VALIDATION_SEEDS; held-out episodes are seeded from 0, so none meet.
TRAIN_SEEDS = 1_000_000
VALIDATION_SEEDS = 500_000


def training_seeds(seed: int, starts: int, iteration: int) -> np.ndarray:
    """The ``(starts,)`` episode seeds of run ``seed``'s ``iteration``: for 0 (the
    first, or the run's with fixed training starts) ``TRAIN_SEEDS + seed starts +
    arange(starts)``, after it draws in ``[2 TRAIN_SEEDS, 2^31 - 1)`` by a generator
    seeded ``(seed, iteration)``."""
    if iteration == 0:
        return TRAIN_SEEDS + seed * starts + np.arange(starts)
    rng = np.random.default_rng([seed, iteration])
    return rng.integers(2 * TRAIN_SEEDS, 2**31 - 1, starts)


def validation_seeds(seed: int, count: int) -> np.ndarray:
    """The ``(count,)`` episode seeds of run ``seed``'s validation starts."""
    return VALIDATION_SEEDS + seed * count + np.arange(count)


def noisy_starts(robot: Robot, seeds, noise: float) -> Start:
    """One start a seed (fields ``(K, n)``), :meth:`Start.noisy` of that seed's key:
    a robot's own start distribution where it has no suite."""
    drawn = [Start.noisy(jax.random.key(int(s)), robot, 1, noise) for s in seeds]
    return Start(
        *(np.concatenate([np.asarray(x) for x in f]) for f in zip(*drawn, strict=True))
    )


class _Search(NamedTuple):
    """A search of :func:`train_control`: ``init(key, first) -> (state, best)`` and
    ``step(key, state, best) -> (state, best)``, ``best = (theta, fitness)`` the best
    scored so far; ``first``, a warm start or None; ``mean(state) -> theta``, the
    centre of the search's distribution, and ``restart(key, theta) -> state``, the
    search begun again there (both None for PSO); ``then(key, state) -> (search,
    state, best)``, the search that follows this one once ``share`` of the budget (its
    iterations and minutes) is spent, begun from this one's state (None: none
    follows)."""

    init: object
    step: object
    mean: object = None
    restart: object = None
    share: float | None = None
    then: object = None


def _pso(
    fitness, bounds: Bounds, config: ControlConfig, hp, spec, num_sensors, warm: bool
) -> _Search:
    """(NG-)PSO (Eq. 8-9) in the box, the whole swarm or a ring of
    ``config.neighbours`` a side, from ``config.swarm``'s first positions; the eNAC
    direction where configured. With ``config.family`` and no warm start (``warm``
    false), the swarm first searches the gait family (:mod:`sim.family`) for that
    share of the budget, then the whole box from the family's personal bests
    (:func:`_handover`); a warm start is the user's rhythm, searched in the box
    alone."""

    def draw(key):
        if config.swarm == "rhythmic":
            return rhythmic_draw(key, spec, bounds, config.num_particles, num_sensors)
        return pso.draw(key, config.num_particles, bounds)

    whole, start = _swarm(fitness, bounds, config, hp, draw)
    if warm or not config.family_share:
        return whole
    box = family_box(spec, num_sensors, bounds)

    def lift(z):
        return family_theta(spec, num_sensors, bounds, z)

    family, _ = _swarm(
        lambda z: fitness(lift(z)), box, config, hp,
        lambda key: pso.draw(key, config.num_particles, box), lift,
    )  # fmt: skip

    def then(key, state):
        bests, best = lift(state.pbest), lift(state.gbest[None])
        return (whole, *_handover(key, start, bounds, bests, best))

    return family._replace(share=config.family_share, then=then)


# The whole box's swarm starts at the family's personal bests, each but the best
# moved by this fraction of the box's half-widths at random: a swarm that agreed on a
# coordinate (every one the family fixes) would never move it.
HANDOVER_SPREAD = 0.05


def _handover(key, start, bounds: Bounds, bests, best) -> tuple:
    """``start``'s swarm (state and best) from the family's personal bests ``bests
    (N, D)`` and best ``best (1, D)``, lifted into the box: particle 0 the best, the
    others the personal bests each moved by ``HANDOVER_SPREAD`` (above)."""
    half = (bounds.upper - bounds.lower) / 2
    noise = jax.random.uniform(key, bests.shape, minval=-1.0, maxval=1.0)
    moved = bests + HANDOVER_SPREAD * half * noise
    position = jnp.clip(moved, bounds.lower, bounds.upper)
    return start(position.at[0].set(best[0]))


def _swarm(fitness, bounds: Bounds, config: ControlConfig, hp, draw, lift=None):
    """One PSO swarm in ``bounds``, first positions ``draw(key) -> (N, D)``: its
    :class:`_Search` (a warm start particle 0) and ``start(positions) -> (state,
    best)``, the swarm at rest there; its best reported through ``lift`` (the whole
    box's ``theta`` of a point of ``bounds``; default the point)."""
    swarm = pso.PSO(config.num_particles, bounds, neighbours=config.neighbours or None)
    r = (bounds.upper - bounds.lower) / 2
    lift = (lambda x: x) if lift is None else lift

    def best(state):
        return lift(state.gbest[None])[0], state.gbest_fitness

    def start(position):
        state = swarm.init(position, fitness(position))
        return state, best(state)

    def init(key, first):
        position = draw(key)
        return start(position if first is None else position.at[0].set(first))

    def step(key, state, _):
        k_move, k_ng = jax.random.split(key)
        direction = None
        if config.estimator == "enac":
            direction = parameter_noise_enac(k_ng, fitness, state.position, r, config)
        pos, state = swarm.ask(k_move, state, hp, direction)
        state, _ = swarm.tell(pos, fitness(pos), state)
        return state, best(state)

    return _Search(init, step), start


def _evosax(fitness, bounds: Bounds, config: ControlConfig, hp) -> _Search:
    """evosax's CMA-ES or OpenAI-ES (its default hyperparameters, an initial
    standard deviation of ``es_sigma``) in the box's coordinates ``z in [-1, 1]``
    (``theta = centre + half z``), a sample outside the box scored where it is
    clipped to, as a user bounds an unconstrained strategy."""
    del hp  # PSO's
    try:
        from evosax.algorithms import CMA_ES, Open_ES
    except ImportError as err:
        raise ImportError(
            f"method={config.method!r} needs evosax: pip install 'onn_jax[peers]' "
            f"({err})"
        ) from None
    import optax

    centre = (bounds.upper + bounds.lower) / 2
    half = (bounds.upper - bounds.lower) / 2
    zeros = jnp.zeros_like(centre)

    def theta(z):
        return jnp.clip(centre + half * z, bounds.lower, bounds.upper)

    def box_coordinates(t):
        return (t - centre) / half

    n = config.num_particles
    if config.method == "cma_es":
        es = CMA_ES(population_size=n, solution=zeros)
        es_params = es.default_params.replace(std_init=config.es_sigma)
    else:
        es = Open_ES(
            population_size=n + n % 2,  # antithetic pairs
            solution=zeros,
            optimizer=optax.adam(0.01),
            std_schedule=optax.constant_schedule(config.es_sigma),
        )
        es_params = es.default_params

    def init(key, first):
        mean = zeros if first is None else box_coordinates(first)
        state = es.init(key, mean, es_params)
        f = fitness(theta(mean)[None])[0]
        return state, (theta(mean), f)

    def step(key, state, best):
        k_ask, k_tell = jax.random.split(key)
        z, state = es.ask(k_ask, state, es_params)
        f = fitness(theta(z))
        f = jnp.where(jnp.isfinite(f), f, jnp.inf)
        state, _ = es.tell(k_tell, z, f, state, es_params)
        i = jnp.argmin(f)
        better = f[i] < best[1]
        return state, (
            jnp.where(better, theta(z[i]), best[0]),
            jnp.where(better, f[i], best[1]),
        )

    def restart(key, at):
        return es.init(key, box_coordinates(at), es_params)

    return _Search(init, step, lambda state: theta(state.mean), restart)
