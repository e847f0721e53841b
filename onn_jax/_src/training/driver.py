"""Algorithm 1 driver: NG-PSO training of an oscillatory network on trajectories.

Training runs one swarm a joint over its own coordinates (:mod:`.problem`), all
vmapped together; the whole network's RMSE is ``sqrt(mean_j rmse_j^2)``, the paper's
six learning episodes (Fig. 11), one a joint. One iteration (:mod:`.step`) is Eq. 8-9
with the natural-gradient term and Algorithm 1's bookkeeping; the stage loop
(:mod:`.loop`) runs the stages with their stopping rules. :func:`train` runs it as one
compiled program, or chunk by chunk from Python when there is a callback or a
checkpoint (:mod:`.checkpoint`), or over sharded swarms (:mod:`.sharding`);
:func:`sweep` runs many trainings as a vmap of the same loop.
"""

from __future__ import annotations

import functools
import os
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from onn_jax._src.fitness import overall_rmse
from onn_jax._src.host import check_host
from onn_jax._src.memory import compile_checked
from onn_jax._src.network import NetworkSpec, ONNParams
from onn_jax._src.pso import PSOHyperparams
from onn_jax._src.training.checkpoint import (
    fingerprint,
    load_checkpoint,
    save_checkpoint,
)
from onn_jax._src.training.config import (
    Settings,
    StopRules,
    TrainConfig,
    loop_hyperparams,
)
from onn_jax._src.training.loop import Loop, initial_loop, loop_step, run_stages
from onn_jax._src.training.problem import (
    prepare,
    stages_in_use,
    validate_inputs,
)
from onn_jax._src.training.sharding import shard_swarms, to_host, to_host_many
from onn_jax._src.training.step import (
    final_fit,
    init_swarms,
)


class TrainResult(NamedTuple):
    """Best parameters found, their RMSE (overall and per joint ``(J,)``), the per-joint
    best RMSE after every iteration ``(iterations, J)`` with each row's stage name, the
    iterations run, the wall time (s), and the compiled settings with the backend's
    choices made (:class:`Settings`: which fitness and kernel actually ran)."""

    params: ONNParams
    rmse: float
    rmse_per_joint: np.ndarray
    history: np.ndarray
    history_stage: tuple[str, ...]
    iterations: int
    wall_time: float
    settings: Settings | None = None


def _what(settings: Settings) -> dict:
    return {"scale": settings.num_particles, "what": "particles a joint"}


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _program(spec, settings, capacity, key, problem, hp, rules):
    """A fresh run without callback or checkpoint, compiled whole: the swarms' draw,
    every stage and the final network."""
    key, k_init = jax.random.split(key)
    states = init_swarms(k_init, spec, settings, problem)
    out = run_stages(
        spec, settings, problem, hp, rules, initial_loop(key, states, capacity)
    )
    params, per_joint = final_fit(spec, settings, problem, out.states.gbest)
    return params, per_joint, out


@functools.partial(jax.jit, static_argnums=(0, 1))
def _init_jit(spec, settings, key, problem):
    return init_swarms(key, spec, settings, problem)


_chunk_jit = jax.jit(loop_step, static_argnums=(0, 1))
_stages_jit = jax.jit(run_stages, static_argnums=(0, 1))
_final_jit = jax.jit(final_fit, static_argnums=(0, 1))


def train(
    key: jax.Array,
    spec: NetworkSpec,
    t: np.ndarray,
    y_teach: np.ndarray,
    config: TrainConfig = TrainConfig(),
    hp: PSOHyperparams | None = None,
    *,
    period: float | None = None,
    callback=None,
    checkpoint: str | None = None,
    checkpoint_every: int = 0,
    resume: bool = False,
    shard: bool = False,
) -> TrainResult:
    """Train ``spec`` on ``y_teach (T, J)`` at times ``t (T,)`` by NG-PSO (Algorithm 1).

    Args:
      key: PRNG key; the same key, data and settings give the same result.
      spec: the network (a shallow coupling graph, such as the presets).
      t, y_teach: sample times (s) and joint angles (rad), ``(T,)`` and ``(T, J)``.
      config: :class:`TrainConfig`.
      hp: PSO hyperparameters; default the constriction preset with ``c3 = 0.5`` for
        the exact estimator, ``0.25`` for eNAC, 0 for none.
      period: the trajectory's period (s), for the default ``v1_range``; None detects
        it (:func:`onn_jax.gaits.detect_period`).
      callback: called after every chunk as ``callback(stage, iteration, rmse)``.
        Without a callback or checkpoint the whole stage loop runs as one compiled
        program, with the stopping tests on the device; with either, chunk by chunk
        from Python. Both run the same chunks with the same keys.
      checkpoint: path of an ``.npz`` file for the full training state, written
        atomically every ``checkpoint_every`` iterations (at chunk ends), at the end,
        and on Ctrl-C (KeyboardInterrupt is re-raised after saving).
      checkpoint_every: iterations between checkpoints (0: only at the end and on
        Ctrl-C).
      resume: continue from ``checkpoint`` if it exists. The run then continues
        bit for bit as the uninterrupted one; a checkpoint of another run (other
        spec, config, hyperparameters, data or key) is refused.
      shard: split every swarm's particle axis over all local devices
        (:func:`training.shard_swarms`). The particle count must divide
        evenly. Results equal the unsharded run.

    Returns:
      :class:`TrainResult`.
    """
    t, y = validate_inputs(spec, t, y_teach, config, period)
    hp = loop_hyperparams(config, hp)
    settings, rules = config.settings(shard), config.rules()
    stages = stages_in_use(config) or (("all", 0),)
    capacity = sum(budget for _, budget in stages) + config.chunk
    row = 8 * (spec.num_joints + 1)  # a history row: float32 RMSEs and a stage, twice
    check_host(capacity * row, f"a history of {capacity} iterations", each=row,
               unit="iterations in all")  # fmt: skip
    wall = time.perf_counter()
    problem = jax.device_put(prepare(spec, config, t, y, period))
    on_device = callback is None and checkpoint is None
    if on_device and not shard:
        dynamic = (key, problem, hp, rules)
        program = compile_checked(
            _program, (spec, settings, capacity), dynamic, **_what(settings)
        )
        params, per_joint, loop = program(*dynamic)
        return _result(params, per_joint, loop, stages, settings, wall, 0.0)
    fp = None
    if checkpoint is not None:
        fp = fingerprint(spec, config, hp, t, y, problem.bounds, key)
    elapsed = 0.0
    like = jax.eval_shape(
        lambda k, p: initial_loop(k, _init_jit(spec, settings, k, p), capacity),
        key, problem,
    )  # fmt: skip
    loop = None
    if resume and checkpoint is not None and os.path.exists(checkpoint):
        budgets = [budget for _, budget in stages]
        loop, elapsed = load_checkpoint(checkpoint, fp, like, budgets)
    # The step is compiled, and its plan checked, before the swarm is drawn: a swarm
    # that fits alone but not with the step's temporaries is refused unallocated.
    jitted = _stages_jit if on_device else _chunk_jit
    program = None
    if not shard:
        program = compile_checked(
            jitted, (spec, settings), (problem, hp, rules, like), **_what(settings)
        )
    if loop is None:
        key, k_init = jax.random.split(key)
        draw = compile_checked(
            _init_jit, (spec, settings), (k_init, problem), **_what(settings)
        )
        loop = initial_loop(key, draw(k_init, problem), capacity)
    if shard:
        if checkpoint is not None and jax.process_count() > 1:
            raise ValueError("checkpoints of a multi-process run are not supported yet")
        loop = loop._replace(states=shard_swarms(loop.states))
    dynamic = (problem, hp, rules, loop)
    if program is None:  # sharded: compiled for the swarms' placement
        program = compile_checked(jitted, (spec, settings), dynamic, **_what(settings))
    if on_device:
        loop = program(*dynamic)
    else:
        saved = (checkpoint, fp, elapsed - wall)
        loop = _drive(program, problem, hp, rules, loop, stages, callback, saved,
                      checkpoint_every)  # fmt: skip
    gbest = jnp.asarray(to_host(loop.states.gbest))
    params, per_joint = _final_jit(spec, settings, problem, gbest)
    return _result(params, per_joint, loop, stages, settings, wall, elapsed)


def sweep_budget(config: TrainConfig) -> int:
    """The iterations of a sweep's runs: ValueError where the stages have none (a
    sweep compares runs by their iterations)."""
    total = sum(budget for _, budget in stages_in_use(config))
    if total == 0:
        raise ValueError(
            f"stages {','.join(f'{n}:{i}' for n, i in config.stages)} have no "
            "iterations: a sweep compares runs by their iterations, so give at least "
            "one"
        )
    return total


def _drive(step, problem, hp, rules, loop, stages, callback, saved, every) -> Loop:
    """The stage loop a step at a time from the host (:func:`loop_step`), for
    callbacks and checkpoints; ``saved = (path, fingerprint, elapsed - wall)``."""
    path, fp, offset = saved

    def save(loop):
        save_checkpoint(path, loop, fp, offset + time.perf_counter())

    def read(loop):  # one read-back a chunk: where the loop is and how well it does
        got = to_host_many((loop.stage, loop.iterations, loop.states.gbest_fitness))
        return int(got[0]), int(got[1]), float(overall_rmse(got[2]))

    stage, last_saved, _ = read(loop)
    try:
        while stage < len(stages):
            ran = stage
            loop = step(problem, hp, rules, loop)
            stage, iterations, rmse = read(loop)
            if callback is not None:
                callback(stages[ran][0], iterations, rmse)
            if path is not None and every and iterations - last_saved >= every:
                save(loop)
                last_saved = iterations
    except KeyboardInterrupt:
        if path is not None:
            save(loop)
        raise
    if path is not None:
        save(loop)
    return loop


def _result(params, per_joint, loop, stages, settings, wall, elapsed) -> TrainResult:
    """The :class:`TrainResult` of a finished ``loop``, read back once."""
    per_joint, iterations, history, rows = (
        to_host(x)
        for x in (per_joint, loop.iterations, loop.history, loop.history_stage)
    )
    iterations = int(iterations)
    return TrainResult(
        params=params,
        rmse=float(overall_rmse(per_joint)),
        rmse_per_joint=per_joint,
        history=history[:iterations],
        history_stage=tuple(stages[i][0] for i in rows[:iterations]),
        iterations=iterations,
        wall_time=elapsed + time.perf_counter() - wall,
        settings=settings,
    )


class SweepResult(NamedTuple):
    """One row per run: the swarm's final overall RMSE ``(K,)``, per joint ``(K, J)``,
    the first iteration at which the overall best RMSE reached the target (-1: never),
    and the overall best-RMSE history ``(K, iterations)``."""

    rmse: np.ndarray
    rmse_per_joint: np.ndarray
    iterations_to_target: np.ndarray
    history: np.ndarray


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _sweep_jit(spec, settings, capacity, keys, hps, problem, rules):
    def one(key, hp):
        key, k_init = jax.random.split(key)
        states = init_swarms(k_init, spec, settings, problem)
        loop = initial_loop(key, states, capacity)
        out = run_stages(spec, settings, problem, hp, rules, loop)
        return out.states.gbest_fitness, out.history

    return jax.vmap(one)(keys, hps)


def sweep(
    keys: jax.Array,
    spec: NetworkSpec,
    t: np.ndarray,
    y_teach: np.ndarray,
    hps: PSOHyperparams,
    config: TrainConfig = TrainConfig(),
    *,
    target_rmse: float = 0.05,
    period: float | None = None,
) -> SweepResult:
    """Many independent NG-PSO trainings in one compiled call (a vmap of the stage
    loop of :func:`train`).

    Args:
      keys: ``(K,)`` PRNG keys, one a run.
      spec, t, y_teach, config, period: as :func:`train`; every stage runs its full
        budget (no early stop), so all runs stay in lock step, and run ``k`` takes
        the steps of ``train(keys[k], ...)`` with stopping rules that never fire.
      hps: :class:`onn_jax.PSOHyperparams` whose fields are ``(K,)`` arrays (or
        scalars, broadcast): c1, c2, c3, inertia and v_max per run. ``c3`` is in
        Gauss-Newton steps, as in :func:`train`.
      target_rmse: threshold for ``iterations_to_target`` (rad).

    Sigma and the estimator are static (``config``): sweep them with one call each.
    """
    t, y = validate_inputs(spec, t, y_teach, config, period)
    keys = jnp.asarray(keys)
    num = keys.shape[0]
    hps = PSOHyperparams(
        *(jnp.broadcast_to(jnp.asarray(v, jnp.float32), (num,)) for v in hps)
    )
    hps = loop_hyperparams(config, hps)
    settings = config.settings()
    total = sweep_budget(config)
    problem = jax.device_put(prepare(spec, config, t, y, period))
    dynamic = (keys, hps, problem, StopRules.never())
    program = compile_checked(
        _sweep_jit,
        (spec, settings, total + config.chunk),
        dynamic,
        scale=num,
        what=f"runs of {config.num_particles} particles a joint",
    )
    final, hist = program(*dynamic)
    per_joint = np.asarray(final)
    overall = overall_rmse(np.asarray(hist)[:, :total])
    reached = overall <= target_rmse
    first = np.where(reached.any(axis=1), reached.argmax(axis=1) + 1, -1)
    return SweepResult(
        rmse=overall_rmse(per_joint),
        rmse_per_joint=per_joint,
        iterations_to_target=first,
        history=overall,
    )
