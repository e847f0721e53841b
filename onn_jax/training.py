"""Algorithm 1 driver: NG-PSO training of an oscillatory network on trajectories.

Open loop, joint j's output (Eq. 11) depends only on its own ``3 N + 1`` parameters and
on the ``d`` of the edge into it (for specs where no joint leader follows another joint,
the presets), and the fitness is its RMSE against the joint's trajectory. So training
runs one swarm a joint, all vmapped together, over

    z_j = [w_j0, v1_j0, v2_j0, ..., w_j,N-1, v1_j,N-1, v2_j,N-1, bias_j, d_in(j)]

and the whole network's RMSE is ``sqrt(mean_j rmse_j^2)``. This matches the paper's six
learning episodes (Fig. 11), one a joint. Its stages run in order, each moving only its
own coordinates (Algorithm 1's loop, PSO state kept between stages, velocities reset):
``bias``, then ``neurons`` (w, v1, v2), then ``d``. A stage stops at its iteration
budget, when every joint's best RMSE is at most ``target_rmse``, or when no joint has
improved by ``stall_tol`` for ``patience`` iterations. Iterations run as compiled
``lax.scan`` chunks of ``chunk`` steps, and the stopping tests follow each chunk.
Without a callback or checkpoint the whole run, stages and stopping tests included, is
one compiled program (a ``lax.while_loop`` over chunks); with either, Python drives the
chunks. Both take the same steps with the same keys.

The fitness is the closed form (Eq. 11, open loop, fast) or, with ``fitness =
"simulate"``, the Euler integration of Eq. 1-3 with coupling
(:func:`onn_jax.simulate`): particle i of every joint's swarm together make network i,
which is simulated whole, and each joint's RMSE scores its own particle. Open loop the
two agree to rounding; the simulated path is the one that stays exact once inputs or
feedback enter the neurons.

The natural-gradient term of Eq. 8 is the exact per-joint natural gradient
(:func:`onn_jax.natural_gradient.joint_natural_gradient`), the sampled eNAC estimate, or
none (plain PSO).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import math
import os
import tempfile
import time
import zipfile
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from onn_jax import natural_gradient as ng
from onn_jax import network
from onn_jax.fitness import (
    closed_form_fitness,
    harmonic_design,
    time_blocked_mean_square,
)
from onn_jax.fused import joint_natural_gradient_fused, simulate_fitness_fused
from onn_jax.memory import compile_checked
from onn_jax.network import NetworkSpec, ONNParams
from onn_jax.pso import (
    CLIP,
    PERIODIC,
    Bounds,
    PSOHyperparams,
    SwarmState,
    swarm_draw,
    swarm_from_positions,
    swarm_move,
    swarm_tell,
)

STAGES = ("bias", "neurons", "d")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static training settings.

    Attributes:
      num_particles: particles in each joint's swarm.
      stages: ``(name, max_iterations)`` pairs, names from ``bias``, ``neurons``, ``d``
        and ``all`` (every coordinate at once).
      target_rmse: stop a stage once every joint's best RMSE is at most this (rad).
      patience, stall_tol: stop a stage after ``patience`` iterations in which no
        joint's best RMSE fell by more than ``stall_tol``.
      estimator: ``"exact"``, ``"enac"`` or ``"none"`` (plain PSO, c3 unused).
      sigma: exploration standard deviation of the policy (Eq. 10).
      damping: Tikhonov damping of the Fisher solve.
      num_episodes: eNAC episodes a particle and iteration (``>= 3 N + 3``).
      v1_range: one box for every neuron's frequency (rad/s). None: from the
        trajectory's period P with ``omega = 2 pi / P``: with ``harmonic_bands``
        neuron k searches ``[k + 0.5, k + 1.5] omega`` (it learns harmonic k + 1, as
        in the paper's Fig. 9), otherwise all search ``[0.5, N + 0.5] omega``; bands
        are capped at ``spec.v1_max``.
      harmonic_bands: see ``v1_range``.
      init: ``"harmonic"`` (the default): particle 0 of each joint's swarm starts at
        the least-squares bias + N harmonics fit of the period in use
        (:func:`harmonic_start`), the rest uniform in the box; ``"random"``: all
        uniform in the box (the paper's initialisation). Without a period (none
        given and none detected) both are uniform.
      chunk: iterations per compiled chunk.
      fitness: ``"closed_form"`` (Eq. 11) or ``"simulate"`` (Euler steps of Eq. 1-3;
        the sample times must lie on the grid ``k spec.dt``). ``"fused"`` is
        ``"simulate"`` through the fused Pallas kernel on a GPU
        (:func:`onn_jax.fused.simulate_fitness_fused`, 10 times the scan there) and
        through the scan elsewhere, where Pallas would only interpret it.
      trust_region: largest move of any coordinate by one Gauss-Newton step of the
        natural-gradient term, as a fraction of its box (None: no limit).
      fisher_samples: for the exact estimator, the number K of time steps (one per
        stratum, drawn afresh each iteration) at which the Jacobian, Fisher and
        gradient are formed (sums scaled by T / K); None: all T steps. The cost of
        the natural gradient falls by about T / K, the fitness still uses every
        step (:func:`onn_jax.natural_gradient.stratified_steps`).
      ng_kernel: for the exact estimator, ``"xla"`` (``jax.jacfwd`` and the Fisher
        solve, vmapped) or ``"fused"``: one Pallas kernel a joint that accumulates
        ``J^T J`` and ``J^T r`` over the steps without storing ``J`` and solves in
        registers (:func:`onn_jax.fused.joint_natural_gradient_fused`), on a GPU; on
        other backends, where Pallas would only interpret it, the XLA path.
        ``"auto"`` (the default) is ``"fused"`` for the exact estimator and
        ``"xla"`` otherwise, and ``"xla"`` in a sharded run (``train(...,
        shard=True)``): the kernel is not written for a swarm split over devices (no
        ``shard_map``), and no GPU has run it so. Both paths are correct float32
        solves; the kernel's speed is in benchmarks/README.md.
    """

    num_particles: int = 64
    stages: tuple[tuple[str, int], ...] = (("bias", 20), ("neurons", 300), ("d", 20))
    target_rmse: float = 0.0
    patience: int = 60
    stall_tol: float = 1e-5
    estimator: str = "exact"
    sigma: float = 0.1
    damping: float = 1e-3
    num_episodes: int = 64
    v1_range: tuple[float, float] | None = None
    harmonic_bands: bool = True
    init: str = "harmonic"
    chunk: int = 20
    trust_region: float | None = 0.05
    fitness: str = "closed_form"
    fisher_samples: int | None = None
    ng_kernel: str = "auto"

    def __post_init__(self):
        if self.num_particles < 1:
            raise ValueError(f"num_particles must be >= 1, got {self.num_particles}")
        for name, iters in self.stages:
            if name not in (*STAGES, "all"):
                raise ValueError(f"unknown stage {name!r}: use bias, neurons, d or all")
            if int(iters) != iters or iters < 0:
                raise ValueError(f"stage {name!r} needs iterations >= 0, got {iters}")
        if self.estimator not in ("exact", "enac", "none"):
            raise ValueError(
                f"estimator must be 'exact', 'enac' or 'none', got {self.estimator!r}"
            )
        if self.init not in ("harmonic", "random"):
            raise ValueError(f"init must be 'harmonic' or 'random', got {self.init!r}")
        if self.fitness not in ("closed_form", "simulate", "fused"):
            raise ValueError(
                "fitness must be 'closed_form', 'simulate' or 'fused', got "
                f"{self.fitness!r}"
            )
        if self.ng_kernel not in ("auto", "xla", "fused"):
            raise ValueError(
                f"ng_kernel must be 'auto', 'xla' or 'fused', got {self.ng_kernel!r}"
            )
        if self.ng_kernel == "fused" and self.estimator != "exact":
            raise ValueError(
                f"ng_kernel='fused' needs estimator='exact', got {self.estimator!r}"
            )
        if not (self.sigma > 0 and math.isfinite(self.sigma)):
            raise ValueError(f"sigma must be positive, got {self.sigma}")
        if self.damping < 0 or self.chunk < 1 or self.patience < 1:
            raise ValueError("damping must be >= 0, chunk and patience >= 1")
        if self.fisher_samples is not None and (
            int(self.fisher_samples) != self.fisher_samples or self.fisher_samples < 1
        ):
            raise ValueError(
                f"fisher_samples must be a positive integer or None, got "
                f"{self.fisher_samples!r}"
            )
        if self.v1_range is not None and not 0 <= self.v1_range[0] < self.v1_range[1]:
            raise ValueError(
                f"v1_range must satisfy 0 <= low < high, got {self.v1_range}"
            )


class TrainResult(NamedTuple):
    """Best parameters found, their RMSE (overall and per joint ``(J,)``), the per-joint
    best RMSE after every iteration ``(iterations, J)`` with each row's stage name, the
    iterations run and the wall time (s)."""

    params: ONNParams
    rmse: float
    rmse_per_joint: np.ndarray
    history: np.ndarray
    history_stage: tuple[str, ...]
    iterations: int
    wall_time: float


def _stage_mask(spec: NetworkSpec, name: str) -> np.ndarray:
    """``(J, 3 N + 2)`` mask of the coordinates a stage moves."""
    n = spec.neurons_per_joint
    b = 3 * n + 1
    has_edge = np.asarray(spec.incoming_edge()) >= 0
    mask = np.zeros((spec.num_joints, b + 1), np.float32)
    if name in ("bias", "all"):
        mask[:, b - 1] = 1
    if name in ("neurons", "all"):
        mask[:, : 3 * n] = 1
    if name in ("d", "all"):
        mask[:, b] = has_edge
    return mask


def _box(spec: NetworkSpec, y_teach: np.ndarray, bands) -> Bounds:
    """:func:`joint_bounds` as NumPy arrays, on the host."""
    y = np.asarray(y_teach, np.float64)
    n = spec.neurons_per_joint
    lower, upper, mode = [], [], []
    for j in range(spec.num_joints):
        span = max(float(np.ptp(y[:, j])), 0.05)
        lo = [x for k in range(n) for x in (-span, bands[k][0], -math.pi)]
        hi = [x for k in range(n) for x in (span, bands[k][1], math.pi)]
        lo += [float(y[:, j].min()) - 0.1, -math.pi]
        hi += [float(y[:, j].max()) + 0.1, math.pi]
        md = [CLIP, CLIP, PERIODIC] * n + [CLIP, PERIODIC]
        lower.append(lo)
        upper.append(hi)
        mode.append(md)
    return Bounds(
        np.asarray(lower, np.float32),
        np.asarray(upper, np.float32),
        np.asarray(mode, np.int32),
    )


def joint_bounds(spec: NetworkSpec, y_teach: np.ndarray, bands) -> Bounds:
    """Per-joint boxes ``(J, 3 N + 2)``: |w| up to the signal's range, neuron k's v1 in
    ``bands[k]``, v2 and d periodic on [-pi, pi), bias within the signal's extent."""
    return Bounds(*jax.device_put(tuple(_box(spec, y_teach, bands))))


def frequency_bands(spec, config, t, y, period) -> list[tuple[float, float]]:
    """The v1 search band of each neuron (see ``TrainConfig.v1_range``)."""
    n = spec.neurons_per_joint
    if config.v1_range is not None:
        bands = [tuple(config.v1_range)] * n
    else:
        period = _period_in_use(t, y, period)
        if period is None:
            bands = [(1.0, spec.v1_max)] * n
        else:
            omega = 2 * math.pi / period
            if config.harmonic_bands:
                bands = [((k + 0.5) * omega, (k + 1.5) * omega) for k in range(n)]
            else:
                bands = [(0.5 * omega, (n + 0.5) * omega)] * n
    bands = [(lo, min(hi, spec.v1_max)) for lo, hi in bands]
    for lo, hi in bands:
        if not lo < hi:
            raise ValueError(
                f"the frequency band [{lo:.3g}, {hi:.3g}] rad/s is empty: "
                f"spec.v1_max = {spec.v1_max} is too low for this trajectory's period"
            )
    return bands


def _period_in_use(t, y, period):
    """``period``, or the one detected in ``y (T, J)`` (None if it is not periodic)."""
    if period is None:
        from onn_jax.gaits.files import detect_period

        period, _ = detect_period(t, y)
    return period


def harmonic_start(spec: NetworkSpec, t, y_teach, period, bounds: Bounds) -> np.ndarray:
    """Each joint's least-squares fit as a particle ``(J, 3 N + 2)``, inside ``bounds``.

    The fit is ``y_j(t) ~= c_j + sum_h a_jh cos(h omega t) + b_jh sin(h omega t)``,
    ``h = 1..N``, ``omega = 2 pi / period`` (:func:`onn_jax.fitness.harmonic_design`);
    since ``a cos x + b sin x = A sin(x + phi)`` with ``A = hypot(a, b)`` and ``phi =
    atan2(a, b)``, and Eq. 11's neuron is ``w O(1, v1 t + v2) ~= w sin(v1 t + v2)``,
    neuron ``k`` starts at ``w = A_{k+1}``, ``v1 = (k + 1) omega``, ``v2 = phi_{k+1}``,
    the bias at ``c_j`` and the phase shift ``d`` at 0; each is then clipped (or, for
    the phases, wrapped) into its box. The O-function is within 2% of the sine, so
    this is a start near the optimum, not the optimum; training refines it.
    """
    n = spec.neurons_per_joint
    t = np.asarray(t, np.float64)
    design = harmonic_design(t, period, n)
    coef, *_ = np.linalg.lstsq(design, np.asarray(y_teach, np.float64), rcond=None)
    a, b = coef[1::2].T, coef[2::2].T  # (J, N): cos and sin coefficients
    omega = 2 * math.pi / period * np.arange(1, n + 1)
    neurons = np.stack(
        [np.hypot(a, b), np.broadcast_to(omega, a.shape), np.arctan2(a, b)], axis=-1
    )
    start = np.concatenate(
        [neurons.reshape(len(a), 3 * n), coef[:1].T, np.zeros((len(a), 1))], axis=1
    )
    lower, upper, mode = (np.asarray(x) for x in bounds)
    wrapped = lower + np.mod(start - lower, upper - lower)
    return np.where(mode == PERIODIC, wrapped, np.clip(start, lower, upper))


# The fitnesses that integrate Eq. 1-3 on the grid k spec.dt (the others: closed form).
_SIMULATED = ("simulate", "fused")


def _joint_fitness(spec, t, y_j, has_edge, z):
    b = 3 * spec.neurons_per_joint + 1
    out = ng._joint_output(spec, z[:b], z[b] * has_edge, t)
    return jnp.sqrt(jnp.mean((out - y_j) ** 2))


def _ng_term(spec, config, t, y_j, active, key, positions):
    """Natural gradient for each particle ``(S, 3 N + 2)``: ascent of the return."""
    if config.estimator == "exact":
        weight = 1.0
        if config.fisher_samples is not None:
            # Sampled-time Gauss-Newton: the same K steps for the whole swarm of this
            # joint, fresh every iteration (ng.stratified_steps).
            steps = ng.stratified_steps(key, t.shape[0], config.fisher_samples)
            weight = t.shape[0] / config.fisher_samples
            t, y_j = t[steps], y_j[steps]
        if config.ng_kernel != "xla" and jax.default_backend() == "gpu":
            return joint_natural_gradient_fused(
                spec, positions, y_j, t, config.sigma, config.damping, active, weight
            )

        def one(z):
            return ng.joint_natural_gradient(
                spec, z, y_j, t, config.sigma, config.damping, active, weight
            )

        return jax.vmap(one)(positions)
    b = 3 * spec.neurons_per_joint + 1

    def one_enac(k, z):
        def mean(zz):
            zz = jnp.where(active > 0, zz, z)  # frozen coordinates stay put
            return ng._joint_output(spec, zz[:b], zz[b], t)

        est = ng._enac_single(mean, config.num_episodes, k, z, y_j, config.sigma)
        return est.natural_gradient * active

    keys = jax.random.split(key, positions.shape[0])
    return jax.vmap(one_enac)(keys, positions)


def _swarm_fitness(spec, config, t, y, has_edge, positions):
    """Every joint's fitness ``(J, S)`` for positions ``(J, S, 3 N + 2)``: the RMSE of
    Eq. 11 (closed form, laid out for the backend) or of Eq. 1-3 (simulated)."""
    if config.fitness == "closed_form" and jax.default_backend() == "cpu":
        # Time minor, (J, S, T): XLA's CPU backend vectorises along it.
        def joint(y_j, has, p):
            f = functools.partial(_joint_fitness, spec, t, y_j, has)
            return jax.vmap(f)(p)

        return jax.vmap(joint)(y.T, has_edge, positions)
    if config.fitness == "closed_form":
        # Time major, (T, J, S): the particles on the GPU's minor, fastest axis.
        b = 3 * spec.neurons_per_joint + 1
        block = jnp.moveaxis(positions[..., :b], -1, 0)  # (3 N + 1, J, S)
        shift = positions[..., b] * has_edge[:, None]

        def err(t_b, y_b):  # (B, J, S)
            return ng._joint_output(spec, block, shift, t_b) - y_b[:, :, None]

        # No barrier: fused with its square root this fitness compiles quickly, and a
        # barrier would cost a kernel launch an iteration.
        return jnp.sqrt(time_blocked_mean_square(err, t, y, barrier=False))
    # Particle i of every joint's swarm make network i; simulate all S networks.
    params = jax.vmap(functools.partial(assemble_params, spec), in_axes=1)(positions)
    if config.fitness == "fused" and jax.default_backend() == "gpu":
        return simulate_fitness_fused(spec, params, y).T  # (J, S)
    # The squared error is summed inside the scan: no (S, T, J) trajectory is stored.
    fn = functools.partial(network._simulate_sse_single, spec, t.shape[0])
    return jax.vmap(fn, in_axes=(0, None, None))(params, None, y).T  # (J, S)


def _iteration_keys(num_joints: int, keys: Array) -> Array:
    """The keys of :func:`_iteration` for the iteration keys ``keys (L,)``: ``(L, J,
    2)``, each joint's PSO and natural-gradient keys. Derived for a whole chunk at
    once, before its scan: inside, each split was a few small kernels an iteration."""

    def one(k):
        return jax.vmap(jax.random.split)(jax.random.split(k, num_joints))

    return jax.vmap(one)(keys)


def _ng_step(spec, config, t, y_j, m, has, span, key, p):
    """The natural-gradient term of Eq. 8 for one joint's swarm ``p (S, 3 N + 2)``
    (:func:`_ng_term`), each particle's step shrunk to the trust region."""
    b = 3 * spec.neurons_per_joint + 1
    # A root joint's d coordinate is inert in the fitness: zero it here too.
    p = p.at[:, b].multiply(has)
    step = _ng_term(spec, config, t, y_j, m, key, p)
    if config.trust_region is None:
        return step
    # A Gauss-Newton step far from a minimum can be enormous: shrink each particle's
    # step so that no coordinate moves more than trust_region of its box (a trust
    # region on 2 sigma^2 times the step).
    gn = jnp.abs(step) / (2 * config.sigma**2) / span
    scale = jnp.minimum(1.0, config.trust_region / (gn.max(-1) + 1e-30))
    return step * scale[:, None]


def _iteration(spec, config, hp, bounds, t, y, mask, has_edge):
    """One NG-PSO iteration of every joint's swarm, ``step(states, keys (J, 2),
    live=None) -> (states, gbest_fitness (J,))``: move (Eq. 8 and 9), score, tell; a
    false ``live`` leaves the swarms as they were. ``keys`` are one row of
    :func:`_iteration_keys`."""

    def joint_move(k, state, bnd, y_j, m, has):
        ng_fn = None
        if config.estimator != "none":
            span = bnd.upper - bnd.lower
            ng_fn = functools.partial(
                _ng_step, spec, config, t, y_j, m, has, span, k[1]
            )
        return swarm_move(k[0], state, hp, bnd, ng_fn, m)

    def step(states, keys, live=None):
        moved = jax.vmap(joint_move)(keys, states, bounds, y.T, mask, has_edge)
        fitness = _swarm_fitness(spec, config, t, y, has_edge, moved[0])
        new = jax.vmap(swarm_tell)(states, *moved, fitness)
        if live is not None:
            new = jax.tree.map(functools.partial(jnp.where, live), new, states)
        return new, new.gbest_fitness

    return step


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _run_chunk(spec, config, length, key, states, hp, bounds, t, y, mask, has_edge):
    """``length`` NG-PSO iterations of every joint's swarm; history ``(length, J)``."""
    step = _iteration(spec, config, hp, bounds, t, y, mask, has_edge)
    keys = _iteration_keys(spec.num_joints, jax.random.split(key, length))
    return jax.lax.scan(step, states, keys)


class _Loop(NamedTuple):
    """The carry of :func:`_run_stages`: :class:`_Progress` on the device."""

    states: SwarmState
    key: Array
    stage: Array
    done: Array
    iterations: Array
    best_seen: Array
    since: Array
    history: Array  # (capacity, J) best RMSE a joint after every iteration
    history_stage: Array  # (capacity,) stage index of each row


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _run_stages(
    spec, config, chunk, capacity, key, states, hp, bounds, t, y, masks, budgets,
    rules, has_edge,
):  # fmt: skip
    """:func:`train`'s stage loop, whole, in one compiled program.

    The same steps as the host loop of :func:`train`, in the same order and with the
    same keys: chunks of ``min(chunk, budget - done)`` iterations, each from a split of
    the loop key, the stopping tests after every chunk, and every stage starting at
    rest from the current bests. ``masks (S, J, 3 N + 2)`` and ``budgets (S,)`` are
    the stages' (budgets >= 1), ``rules = (target_rmse, patience, stall_tol)``;
    ``capacity`` rows of history hold the total budget plus one chunk.

    On a GPU a chunk of small swarms is a fraction of a millisecond, less than the
    host's work between two chunks, so the loop stays on the device. It is a
    ``while_loop`` over whole chunks with no ``cond`` inside: each predicate that
    XLA's GPU backend reads on the host stalls the stream, and a stall every
    iteration costs more than the iteration. A last, shorter
    chunk of a stage runs all ``chunk`` iterations and keeps the first ``length``.
    """
    target, patience, stall_tol = rules
    num_stages = budgets.shape[0]

    def run(c: _Loop) -> _Loop:
        budget = budgets[c.stage]
        length = jnp.minimum(chunk, budget - c.done)
        key, k = jax.random.split(c.key)
        # split(k, length) is the first `length` keys of split(k, chunk) (threefry's
        # split counts; tests/test_train.py checks the two loops agree bit for bit).
        keys = _iteration_keys(spec.num_joints, jax.random.split(k, chunk))
        step = _iteration(spec, config, hp, bounds, t, y, masks[c.stage], has_edge)

        def gated(states, xs):
            i, k_i = xs
            return step(states, k_i, i < length)

        states, hist = jax.lax.scan(gated, c.states, (jnp.arange(chunk), keys))
        best = states.gbest_fitness
        improved = jnp.any(best < c.best_seen - stall_tol)
        best_seen = jnp.where(improved, jnp.minimum(best, c.best_seen), c.best_seen)
        since = jnp.where(improved, 0, c.since + length)
        done = c.done + length
        stop = jnp.all(best <= target) | (since >= patience) | (done >= budget)
        history = jax.lax.dynamic_update_slice(c.history, hist, (c.iterations, 0))
        history_stage = jax.lax.dynamic_update_slice(
            c.history_stage,
            jnp.full((chunk,), c.stage, c.history_stage.dtype),
            (c.iterations,),
        )
        # The next stage starts at rest from the current bests.
        velocity = jnp.where(stop, jnp.zeros_like(states.velocity), states.velocity)
        return _Loop(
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

    zero = jnp.zeros((), jnp.int32)
    init = _Loop(
        states._replace(velocity=jnp.zeros_like(states.velocity)),
        key,
        zero,
        zero,
        zero,
        states.gbest_fitness,
        zero,
        jnp.zeros(
            (capacity, states.gbest_fitness.shape[0]), states.gbest_fitness.dtype
        ),
        jnp.zeros((capacity,), jnp.int32),
    )
    return jax.lax.while_loop(lambda c: c.stage < num_stages, run, init)


# The default c3 of each estimator, in Gauss-Newton steps (see _loop_hyperparams).
DEFAULT_C3 = {"exact": 0.5, "enac": 0.25, "none": 0.0}


def _loop_hyperparams(config: TrainConfig, hp: PSOHyperparams | None = None):
    """``hp`` (default: the constriction preset with ``c3`` 0.5 for the exact
    estimator, 0.25 for eNAC, 0 for none) with ``c3`` in the compiled loop's units.

    ``c3`` multiplies ``F^-1 grad J = 2 sigma^2 x`` (the Gauss-Newton step): dividing
    it by ``2 sigma^2`` makes ``c3 = 1`` add one Gauss-Newton step to the velocity,
    whatever sigma is. Fields may be batched (a sweep's).
    """
    if hp is None:
        hp = PSOHyperparams.constriction(c3=DEFAULT_C3[config.estimator])
    return hp._replace(c3=hp.c3 / (2 * config.sigma**2))


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _init_swarms(
    spec, config, num_particles, key, bounds, t, y, mask, has_edge, start
):  # fmt: skip
    """Every joint's swarm drawn in its box, particle 0 at ``start (J, 3 N + 2)``
    where that is not NaN (:func:`harmonic_start`), and scored."""

    def place(k, bnd, m):
        return swarm_draw(k, num_particles, bnd, m)

    # Draw every joint's swarm, then score all joints together.
    keys = jax.random.split(key, spec.num_joints)
    position, velocity = jax.vmap(place)(keys, bounds, mask)
    first = jnp.where(jnp.isnan(start), position[:, 0], start.astype(position.dtype))
    position = position.at[:, 0].set(first)
    fitness = _swarm_fitness(spec, config, t, y, has_edge, position)
    return jax.vmap(lambda p, v, f: swarm_from_positions(p, v, lambda _: f))(
        position, velocity, fitness
    )


def _compiled_part(config: TrainConfig) -> TrainConfig:
    """The fields of ``config`` that the compiled chunk depends on; the stopping rules
    and stage list are reset so that changing them does not recompile."""
    return dataclasses.replace(
        config, stages=(), target_rmse=0.0, patience=1, stall_tol=0.0, chunk=1
    )


def validate_inputs(spec, t, y_teach, config: TrainConfig, period=None):
    """Check what :func:`train` and :func:`sweep` are given, before anything
    compiles: ``t (T,)`` and ``y_teach (T, J)`` finite and within the output clip,
    the sample grid a simulated fitness needs, ``fisher_samples`` within ``[3 N + 2,
    T]``, a shallow coupling graph, and a given ``period`` positive and at most half
    the record (two cycles). Raises ValueError naming the problem; returns ``(t,
    y_teach)`` as float64 NumPy arrays."""
    t = np.asarray(t, np.float64)
    y = np.asarray(y_teach, np.float64)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"t must have shape (T,) with T >= 2, got {t.shape}")
    if y.shape != (len(t), spec.num_joints):
        raise ValueError(
            f"y_teach must have shape (T, J) = ({len(t)}, {spec.num_joints}), "
            f"got {y.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("t and y_teach must be finite")
    if period is not None:
        span = float(t[-1] - t[0] + np.median(np.diff(t)))  # T samples of dt
        if not (math.isfinite(period) and 0 < period <= span / 2 * (1 + 1e-9)):
            raise ValueError(
                f"period must be positive and at most half the record ({span:.4g} s), "
                f"for two cycles; got {period}"
            )
    peak = float(np.max(np.abs(y)))
    if peak > spec.M1:
        raise ValueError(
            f"y_teach reaches {peak:.4g}, beyond the network's output clip M1 = "
            f"{spec.M1:.4g} (Eq. 7), so it cannot be fitted: are the angles in "
            "radians?"
        )
    if config.fitness in _SIMULATED and not np.allclose(
        t, np.arange(len(t)) * spec.dt, rtol=0, atol=1e-6 * max(1.0, t[-1])
    ):
        raise ValueError(
            f"fitness={config.fitness!r} needs sample times t_k = k * spec.dt "
            f"(dt = {spec.dt} s); resample the trajectory "
            "(onn_jax.gaits.resample) or use fitness='closed_form'"
        )
    k = config.fisher_samples
    rows = 3 * spec.neurons_per_joint + 2
    if k is not None and not (config.estimator == "exact" and rows <= k <= len(t)):
        raise ValueError(
            f"fisher_samples = {k} needs estimator='exact' and {rows} <= "
            f"fisher_samples <= T = {len(t)} (the rows of a joint's Fisher block)"
        )
    if not ng._is_shallow(spec):
        raise ValueError(
            "train needs a coupling graph in which no joint leader follows another "
            "joint (each d then touches one joint); this spec has a deeper chain"
        )
    return t, y


class _Progress(NamedTuple):
    """Everything a resumed run needs: swarms, key, position in the stage loop."""

    states: SwarmState
    key: Array
    stage: int
    done: int
    iterations: int
    best_seen: np.ndarray
    since: int
    started: bool
    history: np.ndarray
    history_stage: tuple[str, ...]
    elapsed: float


def _host(x) -> np.ndarray:
    """A replicated (or local) array on the host, also when it spans processes."""
    if getattr(x, "is_fully_addressable", True):
        return np.asarray(x)
    return np.asarray(x.addressable_shards[0].data)


def shard_swarms(states: SwarmState, devices=None) -> SwarmState:
    """Place the particle axis (axis 1 of ``(J, S, ...)`` fields) across ``devices``."""
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    devices = jax.devices() if devices is None else devices
    size = states.position.shape[1]
    if size % len(devices):
        raise ValueError(
            f"num_particles = {size} must be a multiple of the {len(devices)} devices "
            "to shard the swarm"
        )
    mesh = Mesh(np.asarray(devices), ("p",))

    def place(x, spec):
        sharding = NamedSharding(mesh, spec)
        if jax.process_count() == 1:
            return jax.device_put(x, sharding)
        # Several processes: every one holds the same full array (same key, same
        # data), and each contributes the shards of its own devices.
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda i: host[i])

    particle = {"position", "velocity", "pbest", "pbest_fitness"}
    return SwarmState(
        **{
            name: place(value, P(None, "p") if name in particle else P())
            for name, value in states._asdict().items()
        }
    )


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed: unreadable, or another run's."""


def _fingerprint(spec, config, hp, t, y, bounds, key) -> str:
    """What a checkpoint must match to be resumed: the settings, the data, the box
    and the run's key (so a resume under another seed is refused)."""
    digest = hashlib.sha256()
    digest.update(repr((spec, config, tuple(float(x) for x in hp))).encode())
    for array in (t, y, *bounds, jax.random.key_data(key)):
        digest.update(np.ascontiguousarray(np.asarray(array)).tobytes())
    return digest.hexdigest()


def save_checkpoint(path: str, progress: _Progress, fingerprint: str, start: float):
    """Write the training state to ``path`` atomically: a temporary file of its own
    beside it (two writers never share one), then a rename."""
    arrays = {f"state_{k}": np.asarray(v) for k, v in progress.states._asdict().items()}
    counters = (
        progress.stage,
        progress.done,
        progress.iterations,
        progress.since,
        int(progress.started),
    )
    folder, name = os.path.split(os.path.abspath(path))
    with tempfile.NamedTemporaryFile(
        "wb", dir=folder, prefix=f".{name}.", suffix=".tmp", delete=False
    ) as f:
        try:
            np.savez(
                f,
                **arrays,
                key=np.asarray(jax.random.key_data(progress.key)),
                counters=np.array(counters, np.int64),
                best_seen=progress.best_seen,
                history=progress.history,
                history_stage=np.array(progress.history_stage, dtype=str),
                elapsed=np.float64(progress.elapsed + time.perf_counter() - start),
                fingerprint=np.array(fingerprint),
            )
        except BaseException:
            os.unlink(f.name)
            raise
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(f.name, 0o666 & ~umask)  # as open() would make it, not private
    os.replace(f.name, path)


def load_checkpoint(path: str, fingerprint: str | None = None) -> _Progress:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises :class:`CheckpointError` if it is unreadable (truncated, empty, not a
    checkpoint) or, given ``fingerprint``, belongs to another run (other spec,
    config, hyperparameters, data or key). Nothing in it is unpickled.
    """
    try:
        with open(path, "rb") as handle, np.load(handle, allow_pickle=False) as data:
            found = str(data["fingerprint"])
            states = SwarmState(
                **{k: jnp.asarray(data[f"state_{k}"]) for k in SwarmState._fields}
            )
            stage, done, iterations, since, started = (int(x) for x in data["counters"])
            progress = _Progress(
                states,
                jax.random.wrap_key_data(jnp.asarray(data["key"])),
                stage,
                done,
                iterations,
                np.asarray(data["best_seen"]),
                since,
                bool(started),
                np.asarray(data["history"]),
                tuple(str(x) for x in data["history_stage"]),
                float(data["elapsed"]),
            )
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as err:
        if isinstance(err, (FileNotFoundError, IsADirectoryError, PermissionError)):
            raise
        raise CheckpointError(
            f"checkpoint {path} is unreadable (truncated, empty or not a checkpoint: "
            f"{type(err).__name__}); remove it to start afresh"
        ) from None
    if fingerprint is not None and found != fingerprint:
        raise CheckpointError(
            f"checkpoint {path} belongs to another run (the spec, config, "
            "hyperparameters, data or key differ): remove it to start afresh"
        )
    return progress


def assemble_params(spec: NetworkSpec, gbest: Array) -> ONNParams:
    """Network parameters from the joints' best ``z_j`` ``(J, 3 N + 2)``."""
    n, b = spec.neurons_per_joint, 3 * spec.neurons_per_joint + 1
    gbest = jnp.asarray(gbest)
    neurons = gbest[:, : 3 * n].reshape(spec.num_joints, n, 3)
    edge_of = spec.incoming_edge()
    rows = [edge_of.index(e) for e in range(spec.num_edges)]
    d = gbest[np.asarray(rows, np.int32), b] if rows else jnp.zeros(0, gbest.dtype)
    return ONNParams(
        w=neurons[..., 0],
        v1=neurons[..., 1],
        v2=neurons[..., 2],
        bias=gbest[:, b - 1],
        d=d.reshape(spec.num_edges),
    )


@functools.partial(jax.jit, static_argnums=(0, 1))
def _final_fit(spec, simulated, gbest, t, y):
    """The network of the joints' best positions ``gbest (J, 3 N + 2)`` and its
    per-joint RMSE ``(J,)``, simulated (Eq. 1-3) or closed form (Eq. 11)."""
    # One compiled call: op by op, these few dozen small ops cost a GPU a launch each.
    params = assemble_params(spec, gbest)
    if simulated:
        return params, network._simulate_sse_single(spec, t.shape[0], params, None, y)
    return params, closed_form_fitness(spec, params, t, y)


def train(
    key: Array,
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
        from Python. Both take the same steps with the same keys.
      checkpoint: path of an ``.npz`` file for the full training state, written
        atomically every ``checkpoint_every`` iterations (at chunk ends), at the end,
        and on Ctrl-C (KeyboardInterrupt is re-raised after saving).
      checkpoint_every: iterations between checkpoints (0: only at the end and on
        Ctrl-C).
      shard: split every swarm's particle axis over all local devices
        (``jax.sharding``: a 1-D Mesh named ``"p"`` and NamedSharding); jit
        propagates it, and the global best is a reduction across the shards. The
        particle count must divide evenly. Results equal the unsharded run.
      resume: continue from ``checkpoint`` if it exists. The run then continues
        bit for bit as the uninterrupted one; a checkpoint of another run (other
        spec, config, hyperparameters or data) is refused.

    Returns:
      :class:`TrainResult`.
    """
    t, y = validate_inputs(spec, t, y_teach, config, period)
    hp = _loop_hyperparams(config, hp)
    if shard and config.ng_kernel == "auto":
        # The Pallas kernel is not written for a swarm split over devices; the XLA
        # path's partitioning is the one tests/test_sharding.py checks.
        config = dataclasses.replace(config, ng_kernel="xla")
    start = time.perf_counter()
    on_device = callback is None and checkpoint is None
    if on_device and not shard:
        # The whole run, from the swarms' draw to the final network, in one program.
        inputs = _program_inputs(spec, config, hp, t, y, period)
        params, per_joint, run = _train_program(spec, config, key, *inputs)
        return _result(params, per_joint, *run, time.perf_counter() - start)
    # One transfer for the four, not a dispatch each.
    host = jax.device_put(_prepare(spec, config, t, y, period))
    bounds, t_j, y_j, has_edge, start_j = host
    fingerprint = None
    if checkpoint is not None:
        fingerprint = _fingerprint(spec, config, hp, t, y, bounds, key)
    if resume and checkpoint is not None and os.path.exists(checkpoint):
        progress = load_checkpoint(checkpoint, fingerprint)
    else:
        key, k_init = jax.random.split(key)
        first = _first_mask(spec, config)
        dynamic = (k_init, bounds, t_j, y_j, first, has_edge, start_j)
        draw = compile_checked(
            _init_swarms,
            (spec, _compiled_part(config), config.num_particles),
            dynamic,
            scale=config.num_particles,
            what="particles a joint",
        )
        states = draw(*dynamic)
        progress = _Progress(
            states,
            key,
            0,
            0,
            0,
            states.gbest_fitness,  # read on the host when a stage starts
            0,
            False,
            np.zeros((0, spec.num_joints), np.float32),
            (),
            0.0,
        )
    if shard:
        if checkpoint is not None and jax.process_count() > 1:
            raise ValueError("checkpoints of a multi-process run are not supported yet")
        progress = progress._replace(states=shard_swarms(progress.states))
    if on_device:
        progress = _device_loop(spec, config, hp, bounds, t_j, y_j, has_edge, progress)
    else:
        progress = _host_loop(
            spec, config, hp, bounds, t_j, y_j, has_edge, progress, callback,
            checkpoint, checkpoint_every, fingerprint, start,
        )  # fmt: skip
    params, per_joint = _final_fit(
        spec, config.fitness in _SIMULATED, _host(progress.states.gbest), t_j, y_j
    )
    return _result(
        params,
        np.asarray(per_joint),
        progress.iterations,
        progress.history,
        progress.history_stage,
        progress.elapsed + time.perf_counter() - start,
    )


def _prepare(spec, config, t, y, period):
    """:func:`train`'s host work before its loop, from the validated ``t (T,)`` and
    ``y (T, J)``, all NumPy: the search box (:func:`joint_bounds` of the harmonic
    fits' bands) and, as float32, ``t``, ``y``, which joints have an incoming edge
    ``(J,)`` and the start of each swarm's particle 0 ``(J, 3 N + 2)``
    (:func:`harmonic_start`; NaN where it is drawn like the others)."""
    period = _period_in_use(t, y, period)
    bounds = _box(spec, y, frequency_bands(spec, config, t, y, period))
    has_edge = (np.asarray(spec.incoming_edge()) >= 0).astype(np.float32)
    start = np.full(bounds.lower.shape, np.nan, np.float32)  # NaN rows: drawn
    if config.init == "harmonic" and period is not None:
        start = harmonic_start(spec, t, y, period, bounds).astype(np.float32)
    return bounds, t.astype(np.float32), y.astype(np.float32), has_edge, start


def _pack(tree):
    """A pytree of host arrays and scalars as two flat NumPy buffers, float32 and
    int32: ``(layout, (floats, ints))``, undone by :func:`_unpack` inside a jitted
    function (``layout`` static). A jitted call then transfers two arrays, not one a
    leaf, which is cheaper than a transfer a leaf (bench_train_overhead.py)."""
    leaves, treedef = jax.tree.flatten(tree)
    leaves = [np.asarray(x) for x in leaves]
    is_int = tuple(bool(np.issubdtype(x.dtype, np.integer)) for x in leaves)
    buffers = tuple(
        np.concatenate(
            [x.ravel() for x, i in zip(leaves, is_int, strict=True) if i == want]
            + [np.zeros(0, dtype)]
        ).astype(dtype)
        for want, dtype in ((False, np.float32), (True, np.int32))
    )
    return (treedef, tuple(x.shape for x in leaves), is_int), buffers


def _unpack(layout, buffers):
    """The pytree of :func:`_pack` from its ``buffers`` (float32, int32)."""
    treedef, shapes, is_int = layout
    offset = [0, 0]
    leaves = []
    for shape, i in zip(shapes, is_int, strict=True):
        size = math.prod(shape)
        leaves.append(buffers[i][offset[i] : offset[i] + size].reshape(shape))
        offset[i] += size
    return jax.tree.unflatten(treedef, leaves)


def _result(params, per_joint, iterations, history, history_stage, wall_time):
    """The :class:`TrainResult`; ``per_joint (J,)`` a host array."""
    return TrainResult(
        params=params,
        rmse=float(np.sqrt(np.mean(per_joint**2))),  # overall_rmse, on the host
        rmse_per_joint=per_joint,
        history=history,
        history_stage=history_stage,
        iterations=iterations,
        wall_time=wall_time,
    )


def _first_mask(spec, config) -> np.ndarray:
    """The mask of the first stage (of every coordinate without stages): the
    coordinates that the swarms' draw spreads (:func:`onn_jax.pso.swarm_draw`)."""
    return _stage_mask(spec, config.stages[0][0] if config.stages else "all")


def _loop_args(spec, config):
    """What :func:`_run_stages` needs of ``config`` beyond the data: the stages with
    iterations, its static ``(config, chunk, capacity)`` and its arrays ``(masks
    (S, J, 3 N + 2), budgets (S,), (target_rmse, patience, stall_tol))``. A stage of
    no iterations only sets the velocities to zero, as the next stage does again, so
    it is left out (with none left, the loop gets one stage of no iterations)."""
    stages = [(name, int(budget)) for name, budget in config.stages if budget > 0]
    if stages:
        masks = np.stack([_stage_mask(spec, name) for name, _ in stages])
        budgets = np.asarray([budget for _, budget in stages], np.int32)
    else:  # one stage of no iterations: the loop needs arrays to index
        masks = np.zeros((1, *_stage_mask(spec, "all").shape), np.float32)
        budgets = np.zeros(1, np.int32)
    rules = (
        np.float32(config.target_rmse),
        np.int32(min(config.patience, 2**31 - 1)),
        np.float32(config.stall_tol),
    )
    static = (_compiled_part(config), config.chunk, int(budgets.sum()) + config.chunk)
    return stages, static, (masks, budgets, rules)


def _loop_history(stages, iterations, history, rows):
    """The iterations that :func:`_run_stages` ran, its ``history (capacity, J)`` cut
    to them and each row's stage name, from ``rows (capacity,)`` (indices into
    ``stages``), all on the host."""
    iterations = int(iterations)
    names = tuple(stages[i][0] for i in np.asarray(rows)[:iterations])
    return iterations, np.asarray(history)[:iterations], names


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3, 4, 5, 6))
def _train_jit(
    spec, config, chunk, capacity, num_particles, simulated, layout, key, buffers
):
    """The swarms' draw, :func:`_run_stages` and :func:`_final_fit`, compiled whole,
    from :func:`_program_args`' ``buffers``. Returns the final parameters and one
    float32 buffer: the per-joint RMSE ``(J,)``, the history ``(capacity, J)``, and
    the iterations ``(1,)`` and history's stages ``(capacity,)`` as int32 bits
    (:func:`_program_out`: one read back, not four)."""
    hp, bounds, t, y, first_mask, arrays, has_edge, start = _unpack(layout, buffers)
    key, k_init = jax.random.split(key)
    states = _init_swarms(
        spec, config, num_particles, k_init, bounds, t, y, first_mask, has_edge, start
    )
    out = _run_stages(
        spec, config, chunk, capacity, key, states, hp, bounds, t, y, *arrays,
        has_edge,
    )  # fmt: skip
    params, per_joint = _final_fit(spec, simulated, out.states.gbest, t, y)
    bits = jax.lax.bitcast_convert_type(
        jnp.concatenate([out.iterations[None], out.history_stage]), jnp.float32
    )
    return params, jnp.concatenate([per_joint, out.history.ravel(), bits])


def _program_out(num_joints, capacity, flat: np.ndarray):
    """``(per_joint (J,), iterations, history (capacity, J), history_stage
    (capacity,))`` from :func:`_train_jit`'s read-back buffer."""
    per_joint, history, bits = np.split(flat, [num_joints, num_joints * (capacity + 1)])
    ints = bits.view(np.int32)
    return per_joint, ints[0], history.reshape(capacity, num_joints), ints[1:]


def _program_args(spec, config, hp, host):
    """What :func:`_train_jit` takes beyond the key, from ``hp`` and
    :func:`_prepare`'s ``host`` arrays: ``(stages, static, layout, buffers)``, the
    host arrays packed in two buffers (:func:`_pack`)."""
    stages, static, arrays = _loop_args(spec, config)
    bounds, t, y, has_edge, start = host
    layout, buffers = _pack(
        (hp, bounds, t, y, _first_mask(spec, config), arrays, has_edge, start)
    )
    return stages, static, layout, buffers


# _program_inputs' last few results, least recently used first.
_PROGRAM_INPUTS: collections.OrderedDict = collections.OrderedDict()
_PROGRAM_INPUTS_KEPT = 8


def _program_inputs(spec, config, hp, t, y, period):
    """:func:`_program_args` for the validated ``t (T,)`` and ``y (T, J)`` with its
    buffers on the device: ``(stages, static, layout, buffers)``.

    The last :data:`_PROGRAM_INPUTS_KEPT` are kept, keyed by the inputs' values, so
    that a sweep over seeds pays the harmonic fits, the packing and the copy to the
    device once: on a GPU these are a visible share of a short run
    (bench_train_overhead.py: ``prep_ms``, ``device_put_packed_ms``). The buffers are
    uncommitted, so they follow the
    default device as NumPy arguments would."""
    tag = (spec, config, period, _value_tag(hp), _value_tag((t, y)))
    kept = _PROGRAM_INPUTS.pop(tag, None)
    if kept is None:
        host = _prepare(spec, config, t, y, period)
        stages, static, layout, buffers = _program_args(spec, config, hp, host)
        kept = (stages, static, layout, jax.device_put(buffers))
    _PROGRAM_INPUTS[tag] = kept  # now the most recently used
    while len(_PROGRAM_INPUTS) > _PROGRAM_INPUTS_KEPT:
        _PROGRAM_INPUTS.popitem(last=False)
    return kept


def _value_tag(tree) -> tuple:
    """A hashable tag of a pytree's leaves' values: dtype, shape and bytes each."""
    leaves = (np.asarray(x) for x in jax.tree.leaves(tree))
    return tuple((x.dtype.str, x.shape, x.tobytes()) for x in leaves)


def _train_program(spec, config, key, stages, static, layout, buffers):
    """A fresh :func:`train` run, without callback or checkpoint, as one compiled
    call (:func:`_train_jit`) and one read back, from :func:`_program_inputs`: the
    final parameters, the per-joint RMSE ``(J,)`` as NumPy and ``(iterations,
    history, history_stage)``."""
    simulated = config.fitness in _SIMULATED
    program = compile_checked(
        _train_jit,
        (spec, *static, config.num_particles, simulated, layout),
        (key, buffers),
        scale=config.num_particles,
        what="particles a joint",
    )
    params, flat = program(key, buffers)
    per_joint, *ran = _program_out(spec.num_joints, static[2], np.asarray(flat))
    return params, per_joint, _loop_history(stages, *ran)


def _device_loop(spec, config, hp, bounds, t, y, has_edge, progress) -> _Progress:
    """:func:`train`'s stages on the device (:func:`_run_stages`) from the swarms in
    ``progress`` (a fresh start: sharded swarms)."""
    stages, static, arrays = _loop_args(spec, config)
    dynamic = (progress.key, progress.states, hp, bounds, t, y, *arrays, has_edge)
    program = compile_checked(
        _run_stages,
        (spec, *static),
        dynamic,
        scale=config.num_particles,
        what="particles a joint",
    )
    out = program(*dynamic)
    ran = (_host(x) for x in (out.iterations, out.history, out.history_stage))
    iterations, history, names = _loop_history(stages, *ran)
    return progress._replace(
        states=out.states,
        key=out.key,
        stage=len(config.stages),
        iterations=iterations,
        history=history,
        history_stage=names,
    )


def _host_loop(
    spec, config, hp, bounds, t_j, y_j, has_edge, progress, callback, checkpoint,
    checkpoint_every, fingerprint, start,
) -> _Progress:  # fmt: skip
    """:func:`train`'s stages chunk by chunk from the host, for callbacks and
    checkpoints; the same steps and keys as :func:`_device_loop`."""
    last_saved = progress.iterations
    # On the device once, not a transfer every chunk.
    masks = {name: jnp.asarray(_stage_mask(spec, name)) for name, _ in config.stages}
    try:
        while progress.stage < len(config.stages):
            name, budget = config.stages[progress.stage]
            mask = masks[name]
            if not progress.started:  # a stage starts at rest from the current bests
                states = progress.states
                progress = progress._replace(
                    states=states._replace(velocity=jnp.zeros_like(states.velocity)),
                    best_seen=_host(states.gbest_fitness),
                    since=0,
                    started=True,
                )
            if progress.done >= budget:
                progress = progress._replace(
                    stage=progress.stage + 1, done=0, started=False
                )
                continue
            length = min(config.chunk, budget - progress.done)
            key, k = jax.random.split(progress.key)
            dynamic = (k, progress.states, hp, bounds, t_j, y_j, mask, has_edge)
            chunk = compile_checked(
                _run_chunk,
                (spec, _compiled_part(config), length),
                dynamic,
                scale=config.num_particles,
                what="particles a joint",
            )
            states, chunk_hist = chunk(*dynamic)
            chunk_hist = _host(chunk_hist)
            best = chunk_hist[-1]
            best_seen, since = progress.best_seen, progress.since + length
            if np.any(best < best_seen - config.stall_tol):
                best_seen, since = np.minimum(best, best_seen), 0
            progress = _Progress(
                states,
                key,
                progress.stage,
                progress.done + length,
                progress.iterations + length,
                best_seen,
                since,
                True,
                np.concatenate([progress.history, chunk_hist]),
                progress.history_stage + (name,) * length,
                progress.elapsed,
            )
            if np.all(best <= config.target_rmse) or since >= config.patience:
                progress = progress._replace(
                    stage=progress.stage + 1, done=0, started=False
                )
            if callback is not None:
                callback(name, progress.iterations, float(np.sqrt(np.mean(best**2))))
            due = (
                checkpoint_every
                and progress.iterations - last_saved >= checkpoint_every
            )
            if checkpoint is not None and due:
                save_checkpoint(checkpoint, progress, fingerprint, start)
                last_saved = progress.iterations
    except KeyboardInterrupt:
        if checkpoint is not None:
            save_checkpoint(checkpoint, progress, fingerprint, start)
        raise
    if checkpoint is not None:
        save_checkpoint(checkpoint, progress, fingerprint, start)
    return progress


class SweepResult(NamedTuple):
    """One row per run: the swarm's final overall RMSE ``(K,)``, per joint ``(K, J)``,
    the first iteration at which the overall best RMSE reached the target (-1: never),
    and the overall best-RMSE history ``(K, iterations)``."""

    rmse: np.ndarray
    rmse_per_joint: np.ndarray
    iterations_to_target: np.ndarray
    history: np.ndarray


@functools.partial(jax.jit, static_argnums=(0, 1))
def _sweep_jit(spec, config, keys, hps, bounds, t, y, masks, has_edge, start):
    def one(key, hp):
        key, k_init = jax.random.split(key)
        states = _init_swarms(
            spec, config, config.num_particles, k_init, bounds, t, y, masks[0],
            has_edge, start,
        )  # fmt: skip
        hist = []
        for (_, budget), mask in zip(config.stages, masks, strict=True):
            states = states._replace(velocity=jnp.zeros_like(states.velocity))
            key, k = jax.random.split(key)
            states, h = _run_chunk(
                spec, config, budget, k, states, hp, bounds, t, y, mask, has_edge
            )
            hist.append(h)
        return states.gbest_fitness, jnp.concatenate(hist)

    return jax.vmap(one)(keys, hps)


def sweep(
    keys: Array,
    spec: NetworkSpec,
    t: np.ndarray,
    y_teach: np.ndarray,
    hps: PSOHyperparams,
    config: TrainConfig = TrainConfig(),
    *,
    target_rmse: float = 0.05,
    period: float | None = None,
) -> SweepResult:
    """Many independent NG-PSO trainings in one compiled call (vmap over runs).

    Args:
      keys: ``(K,)`` PRNG keys, one a run.
      spec, t, y_teach, config, period: as :func:`train`; every stage runs its full
        budget (no early stop), so all runs stay in lock step.
      hps: :class:`onn_jax.pso.PSOHyperparams` whose fields are ``(K,)`` arrays (or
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
    hps = _loop_hyperparams(config, hps)
    masks = tuple(_stage_mask(spec, name) for name, _ in config.stages)
    # One transfer for the box, the data and the masks, as train's host loop does.
    (bounds, t_j, y_j, has_edge, start), masks = jax.device_put(
        (_prepare(spec, config, t, y, period), masks)
    )
    dynamic = (keys, hps, bounds, t_j, y_j, masks, has_edge, start)
    program = compile_checked(
        _sweep_jit,
        (spec, config),
        dynamic,
        scale=num,
        what=f"runs of {config.num_particles} particles a joint",
    )
    final, hist = program(*dynamic)
    per_joint = np.asarray(final)
    overall = np.sqrt(np.mean(np.asarray(hist) ** 2, axis=-1))  # (K, iterations)
    reached = overall <= target_rmse
    first = np.where(reached.any(axis=1), reached.argmax(axis=1) + 1, -1)
    return SweepResult(
        rmse=np.sqrt(np.mean(per_joint**2, axis=-1)),
        rmse_per_joint=per_joint,
        iterations_to_target=first,
        history=overall,
    )
