"""Algorithm 1's stage loop, written once.

The stages run in order (``bias``, then ``neurons`` (w, v1, v2), then ``d`` by
default), each moving only its own coordinates, with the swarms kept between stages
and every stage starting at rest from the current bests. A stage stops at its budget,
when every joint's best RMSE is at most ``target_rmse``, or when no joint's best fell
by more than ``stall_tol`` for ``patience`` iterations (:class:`StopRules`).

:func:`loop_step` is one step of that loop: ``settings.chunk`` iterations, of which the
first ``min(chunk, budget - done)`` count (the rest leave the swarms as they were), then
the stopping tests and, where a stage ends, the move to the next. Everything that runs
the loop runs this function: :func:`run_stages` in a ``lax.while_loop`` (one compiled
program, the stopping tests on the device), the host driver of :func:`onn_jax.train`
chunk by chunk (callbacks, checkpoints), and :func:`onn_jax.sweep` as a vmap of
:func:`run_stages`. So they take the same steps with the same keys.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from onn_jax._src.pso import PSOHyperparams, SwarmState
from onn_jax._src.training.config import Settings, StopRules
from onn_jax._src.training.problem import Problem
from onn_jax._src.training.step import iteration, iteration_keys


class Loop(NamedTuple):
    """The state of the stage loop: the swarms (leading joint axis), the loop's key,
    the stage index and the iterations done in it, the iterations run in all, each
    joint's best RMSE when the stall count last restarted ``best_seen (J,)`` and the
    iterations since, and the per-joint best RMSE after every iteration ``history
    (capacity, J)`` with each row's stage index ``history_stage (capacity,)``."""

    states: SwarmState
    key: Array
    stage: Array
    done: Array
    iterations: Array
    best_seen: Array
    since: Array
    history: Array
    history_stage: Array


def initial_loop(key: Array, states: SwarmState, capacity: int) -> Loop:
    """The loop at the start of the first stage, at rest, with ``capacity`` rows of
    history (the total budget plus one chunk)."""
    zero = jnp.zeros((), jnp.int32)
    best = states.gbest_fitness
    return Loop(
        states._replace(velocity=jnp.zeros_like(states.velocity)),
        key,
        zero,
        zero,
        zero,
        best,
        zero,
        jnp.zeros((capacity, best.shape[0]), best.dtype),
        jnp.zeros((capacity,), jnp.int32),
    )


def loop_step(
    spec, settings: Settings, problem: Problem, hp: PSOHyperparams, rules: StopRules,
    c: Loop,
) -> Loop:  # fmt: skip
    """One step of the stage loop (module docstring); ``c.stage`` must be a stage."""
    size = settings.chunk
    budget = problem.budgets[c.stage]
    length = jnp.minimum(size, budget - c.done)
    key, k = jax.random.split(c.key)
    keys = iteration_keys(spec.num_joints, jax.random.split(k, size))
    mask = problem.masks[c.stage]

    def gated(states, xs):
        i, k_i = xs
        new = iteration(spec, settings, hp, problem, mask, states, k_i)
        new = jax.tree.map(lambda a, b: jnp.where(i < length, a, b), new, states)
        return new, new.gbest_fitness

    states, hist = jax.lax.scan(gated, c.states, (jnp.arange(size), keys))
    best = states.gbest_fitness
    improved = jnp.any(best < c.best_seen - rules.stall_tol)
    best_seen = jnp.where(improved, jnp.minimum(best, c.best_seen), c.best_seen)
    since = jnp.where(improved, 0, c.since + length)
    done = c.done + length
    stop = jnp.all(best <= rules.target_rmse) | (since >= rules.patience)
    stop = stop | (done >= budget)
    history = jax.lax.dynamic_update_slice(c.history, hist, (c.iterations, 0))
    rows = jnp.full((size,), c.stage, c.history_stage.dtype)
    history_stage = jax.lax.dynamic_update_slice(c.history_stage, rows, (c.iterations,))
    # The next stage starts at rest from the current bests.
    velocity = jnp.where(stop, jnp.zeros_like(states.velocity), states.velocity)
    return Loop(
        states._replace(velocity=velocity),
        key,
        c.stage + stop,
        jnp.where(stop, 0, done),
        c.iterations + length,
        jnp.where(stop, best, best_seen),
        jnp.where(stop, 0, since),
        history,
        history_stage,
    )


def run_stages(spec, settings, problem: Problem, hp, rules: StopRules, c: Loop) -> Loop:
    """Every remaining stage from ``c``, whole, as one ``lax.while_loop`` of
    :func:`loop_step`.

    On a GPU a chunk of small swarms is a fraction of a millisecond, less than the
    host's work between two chunks, so the loop stays on the device; there is no
    ``cond`` inside, since each predicate that XLA's GPU backend reads on the host
    stalls the stream.
    """
    num_stages = problem.budgets.shape[0]

    def body(c):
        return loop_step(spec, settings, problem, hp, rules, c)

    return jax.lax.while_loop(lambda c: c.stage < num_stages, body, c)
