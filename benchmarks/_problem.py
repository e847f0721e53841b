"""The training problem the swarm benchmarks share: the biped network on steady
cycles of the built-in gait, as :func:`onn_jax.train` compiles it."""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import onn_jax as oj
from onn_jax._src.pso import Bounds
from onn_jax._src.training.config import TrainConfig, loop_hyperparams
from onn_jax._src.training.problem import (
    Problem,
    frequency_bands,
    joint_bounds,
    stage_mask,
)
from onn_jax._src.training.step import (
    init_swarms,
    iteration,
    iteration_keys,
    swarm_fitness,
)
from onn_jax.gaits import nao_walk, steady_cycles

TARGET = 0.05  # rad: the time-to-target runs stop at this overall RMSE


def run_to_target_config(
    size, estimator="none", max_iters=300, fisher_samples=None, ng_kernel="xla"
):
    """The ``TrainConfig`` of a time-to-target run: ``size`` particles a joint, the
    bias stage (10 iterations) then the neurons (up to ``max_iters``), chunks of 5,
    stopping at :data:`TARGET` and never for a stall. The swarms start uniform in the
    box (``init="random"``), as the peers' do."""
    # Joint targets at TARGET are a sufficient condition: the overall RMSE is their
    # quadratic mean.
    return TrainConfig(
        num_particles=size,
        stages=(("bias", 10), ("neurons", max_iters)),
        target_rmse=TARGET,
        estimator=estimator,
        patience=10**9,
        fisher_samples=fisher_samples,
        chunk=5,
        ng_kernel=ng_kernel,
        init="random",
    )


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _generations(spec, settings, length, key, states, hp, problem):
    """``length`` iterations of :func:`onn_jax.training.iteration` under the problem's
    first mask, in a scan; the per-joint best RMSE after each ``(length, J)``."""
    keys = iteration_keys(spec.num_joints, jax.random.split(key, length))

    def body(s, k):
        s = iteration(spec, settings, hp, problem, problem.masks[0], s, k)
        return s, s.gbest_fitness

    return jax.lax.scan(body, states, keys)


_init = jax.jit(
    lambda spec, settings, key, problem: init_swarms(key, spec, settings, problem),
    static_argnums=(0, 1),
)


class GaitProblem(NamedTuple):
    """The arrays of ``train``'s loop: ``t (T,)``, ``y (T, J)`` float32, the search
    box, which joints have an incoming edge ``(J,)``, the all-stage mask, and the
    gait's period (s)."""

    spec: oj.NetworkSpec
    t: jax.Array
    y: jax.Array
    bounds: Bounds
    has_edge: jax.Array
    mask: jax.Array
    period: float

    @property
    def problem(self) -> Problem:
        """As :class:`onn_jax.training.Problem`: every coordinate free, uniform
        starts (no harmonic start, as the peers get none)."""
        return Problem(
            self.bounds, self.t, self.y, self.has_edge,
            jnp.full(self.bounds.lower.shape, jnp.nan), self.mask[None],
            jnp.zeros(1, jnp.int32),
        )  # fmt: skip

    def settings(self, config, size):
        return dataclasses.replace(config, num_particles=size).settings()

    def fitness(self, config, positions):
        """``train``'s swarm fitness ``(J, S)`` of ``positions (J, S, 3 N + 2)``."""
        settings = self.settings(config, positions.shape[1])
        return swarm_fitness(self.spec, settings, self.problem, positions)

    def init(self, config, size, key):
        """A swarm of ``size`` particles a joint, all drawn uniformly and scored."""
        return _init(self.spec, self.settings(config, size), key, self.problem)

    def chunk(self, config, length, key, states, hp=None):
        """``length`` generations of ``train``'s iteration (``hp`` as there)."""
        settings = self.settings(config, states.position.shape[1])
        hp = loop_hyperparams(config, hp)
        return _generations(self.spec, settings, length, key, states, hp, self.problem)


def gait_problem(cycles: int) -> GaitProblem:
    """``cycles`` steady cycles of the built-in gait (100 steps a cycle)."""
    gait = nao_walk(num_cycles=cycles + 2)  # steady cycles between the transients
    t, y = (np.asarray(a, np.float64) for a in steady_cycles(gait, cycles))
    spec = oj.NetworkSpec.biped()
    bands = frequency_bands(spec, TrainConfig(), t, y, gait.period)
    return GaitProblem(
        spec,
        jnp.asarray(t, jnp.float32),
        jnp.asarray(y, jnp.float32),
        joint_bounds(spec, y, bands),
        jnp.asarray(np.asarray(spec.incoming_edge()) >= 0, jnp.float32),
        jnp.asarray(stage_mask(spec, "all")),
        gait.period,
    )


def flat_box(spec, bounds):
    """Per-joint boxes in ``ravel_params`` order: ``(lower, upper)``, 63 values each."""
    return tuple(
        np.asarray(oj.network.joints_to_flat(spec, x))
        for x in (bounds.lower, bounds.upper)
    )


def _evosax_setup(spec, t, y, box, size, first=None, clip=False):
    """evosax's PSO (its default w, c1, c2) on the overall RMSE of the biped's Eq. 11
    outputs against ``y (T, J)``: a jitted ``start(key) -> state`` that draws ``size``
    particles uniformly in ``box`` (``flat_box``), particle 0 at ``first`` if given
    (a flat parameter vector), and scores them, and one ask / evaluate / tell
    generation ``(state, key) -> (state, best)``. evosax's PSO does not bound its
    particles; with ``clip`` a particle outside the box is scored where it is clipped
    to, as a user would bound an unconstrained strategy."""
    from evosax.algorithms import PSO

    lower, upper = (jnp.asarray(x, jnp.float32) for x in box)
    t32, y32 = jnp.asarray(t, jnp.float32), jnp.asarray(y, jnp.float32)

    def fitness(pop):
        if clip:
            pop = jnp.clip(pop, lower, upper)
        out = jax.vmap(
            lambda th: oj.closed_form(spec, oj.unravel_params(spec, th), t32)
        )(pop)
        return jnp.sqrt(jnp.mean((out - y32) ** 2, axis=(1, 2)))

    es = PSO(population_size=size, solution=jnp.zeros(lower.shape))
    params = es.default_params

    @jax.jit
    def start(key):
        k1, k2 = jax.random.split(key)
        pop = jax.random.uniform(k1, (size, lower.shape[0]), minval=lower, maxval=upper)
        if first is not None:
            pop = pop.at[0].set(jnp.asarray(first, pop.dtype))
        return es.init(k2, pop, fitness(pop), params)

    def generation(state, k):
        k_ask, k_tell = jax.random.split(k)
        pop, state = es.ask(k_ask, state, params)
        state, _ = es.tell(k_tell, pop, fitness(pop), state, params)
        return state, state.best_fitness

    return start, generation


def evosax_pso(spec, t, y, box, size, length, first=None, clip=False):
    """evosax's PSO as its users would write it (:func:`_evosax_setup`): jitted
    ``start(key) -> state`` and ``chunk(state, key) -> (state, best (length,))``, which
    runs ``length`` generations in a ``lax.scan``."""
    start, generation = _evosax_setup(spec, t, y, box, size, first, clip)

    @jax.jit
    def chunk(state, key):
        return jax.lax.scan(generation, state, jax.random.split(key, length))

    return start, chunk


def evosax_pso_to_target(spec, t, y, box, size, max_iters):
    """evosax's PSO run to :data:`TARGET` in one compiled program: jitted
    ``run(key) -> (generations, best)``, a ``lax.while_loop`` from the start to the
    first generation whose best is below the target (or ``max_iters``)."""
    start, generation = _evosax_setup(spec, t, y, box, size)

    @jax.jit
    def run(key):
        def body(carry):
            state, key, i, _ = carry
            key, k = jax.random.split(key)
            state, best = generation(state, k)
            return state, key, i + 1, best

        def going(carry):
            return (carry[2] < max_iters) & (carry[3] >= TARGET)

        key, k = jax.random.split(key)
        state = start(k)
        init = (state, key, jnp.zeros((), jnp.int32), state.best_fitness)
        _, _, iterations, best = jax.lax.while_loop(going, body, init)
        return iterations, best

    return run
