"""The method comparison of the paper's Table II and Fig. 14, on the pattern suite.

Learners, one interface: ``learner(key, batch, config) -> LearnerRun``. Each learns
every pattern of a :class:`PatternBatch` from one seed, reports its training error
after every epoch, is frozen, runs on, and reports its testing error.

- ``onn_ngpso``: an O-neuron network of ``N`` neurons a pattern trained by NG-PSO
  (exact natural gradient, :func:`onn_jax.train`) from swarms drawn uniformly in
  their boxes, as in the paper; ``onn_pso`` the same with ``c3 = 0`` (plain PSO);
  ``onn_ng`` natural gradient only (``w = c1 = c2 = 0``, ``c3 = 1``: every particle
  takes Gauss-Newton steps on its own).
- ``onn_ngpso_lsq``: ``onn_ngpso`` with the library's default start, particle 0 of
  each swarm at the least-squares harmonic fit (``TrainConfig(init="harmonic")``);
  ``onn_ngpso_auto`` the same with the neurons a pattern chosen from the data
  (:func:`sizing.neurons_needed` with a tolerance of half the acceptable
  error; the network takes the largest count), so it has more parameters.
- ``evosax_pso``: evosax's PSO with its defaults on the same fitness and box.
- ``pcpg``: adaptive Hopf oscillators (:mod:`baselines.pcpg`).
- ``cds_ods``: adaptive-frequency pool and rhythmic DMP
  (:mod:`baselines.cds_ods`).

The criteria, precisely (``A`` is a pattern's amplitude ``(max - min) / 2``):

- epoch: one swarm iteration (every particle scores the ``train_cycles`` sampled
  cycles) for the swarm learners; one period of the teaching signal presented in
  real time for the online learners.
- training error after an epoch: the RMSE (in the pattern's unit) of the learner's
  current output against the teaching signal: the global best's RMSE for a swarm,
  the RMSE over the epoch's steps for an online learner.
- acceptable error: ``rel_threshold * A``. A run converges if its training error
  reaches it within the budget; its convergence time is the first such epoch.
- convergence rate: share of (pattern, seed) runs that converge.
- average training error: the training error averaged over all epochs of the budget.
- average testing error: after all parameters are frozen, the RMSE over
  ``test_cycles`` further periods against the teaching signal continued
  periodically (the frozen generator runs on from where training stopped).

Each criterion is computed over the patterns for each seed; tables report the mean
and the standard deviation across seeds.

Every learner gets the same prior: the pattern's period ``P``, and its ``N``
oscillators or neurons start (or, for the swarms, search) with oscillator ``k`` in
the band ``[(k + 0.5), (k + 1.5)] 2 pi / P``. The swarm learners work in time
normalised by the period (the open-loop network is a function of ``v1 t``, so this
is exact), which lets one compiled call train every pattern, one swarm each.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from onn_jax._src.baselines.cds_ods import CDSODSConfig, cds_ods_init, cds_ods_learn
from onn_jax._src.baselines.online import PeriodicTable, periodic_table, teach
from onn_jax._src.baselines.pcpg import PCPGConfig, pcpg_init, pcpg_learn
from onn_jax._src.experiments.methods import METHODS
from onn_jax._src.fitness import rmse

# The paper's Table II (its units; epochs for the time).
PAPER_TABLE = {
    "pcpg": {"time": 7.5, "rate": 0.35, "train": 66.38, "test": 21379.10},
    "cds_ods": {"time": 14.5, "rate": 0.45, "train": 82.97, "test": 69.54},
    "onn_ngpso": {"time": 45.0, "rate": 0.93, "train": 1321.8, "test": 10.212},
}


@dataclasses.dataclass(frozen=True)
class CompareConfig:
    """Static settings of the comparison.

    Attributes:
      seeds: random initialisations of every pattern.
      num_oscillators: ``N`` oscillators (PCPG, the CDS pool) or neurons (ONN).
      rel_threshold: acceptable RMSE as a fraction of the pattern's amplitude.
      online_epochs, steps_per_period: budget (periods) and RK4 steps a period of
        the online learners.
      swarm_epochs, num_particles: budget (iterations) and swarm size of the swarm
        learners; their first ``bias_epochs`` iterations train the bias only
        (Algorithm 1's first stage).
      samples_per_period, train_cycles: the sampled record the swarms score.
      test_cycles: periods of the frozen run.
      pcpg, cds_ods: the baselines' settings. The defaults are the best of a small
        grid on a separate tuning suite (``experiments/tune_baselines.py``, pattern
        seed 1; the comparison uses seed 0): PCPG with ``eps = 6, eta = 2`` (the
        literature's 0.9 and 0.5 are set for signals of unit amplitude; joint
        angles are a few tenths of a radian) and CDS-ODS with ``K = 5`` (at ``K =
        20`` two pool oscillators lock near the fundamental and bias it).
    """

    seeds: int = 5
    num_oscillators: int = 3
    rel_threshold: float = 0.1
    online_epochs: int = 300
    steps_per_period: int = 400
    swarm_epochs: int = 300
    bias_epochs: int = 20
    num_particles: int = 64
    samples_per_period: int = 100
    train_cycles: int = 2
    test_cycles: int = 10
    methods: tuple[str, ...] = METHODS
    pcpg: PCPGConfig = PCPGConfig(eps=6.0, eta=2.0)  # noqa: RUF009 - frozen
    cds_ods: CDSODSConfig = CDSODSConfig(coupling=5.0)  # noqa: RUF009 - frozen

    def __post_init__(self):
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ValueError(f"unknown methods {unknown}: choose from {METHODS}")
        for name in (
            "seeds",
            "num_oscillators",
            "online_epochs",
            "steps_per_period",
            "num_particles",
            "samples_per_period",
            "train_cycles",
            "test_cycles",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.bias_epochs < self.swarm_epochs:
            raise ValueError(
                f"swarm_epochs = {self.swarm_epochs} must exceed bias_epochs = "
                f"{self.bias_epochs}, the bias-only iterations it begins with"
            )
        if not self.rel_threshold > 0:
            raise ValueError(
                f"rel_threshold must be positive, got {self.rel_threshold}"
            )
        if self.pcpg.num_oscillators != self.num_oscillators:
            object.__setattr__(
                self,
                "pcpg",
                dataclasses.replace(self.pcpg, num_oscillators=self.num_oscillators),
            )
        if self.cds_ods.num_oscillators != self.num_oscillators:
            object.__setattr__(
                self,
                "cds_ods",
                dataclasses.replace(self.cds_ods, num_oscillators=self.num_oscillators),
            )


class PatternBatch(NamedTuple):
    """Patterns as periodic tables ``(P, n)`` with names, kinds and amplitudes."""

    table: PeriodicTable
    amplitude: np.ndarray  # (P,)
    names: tuple[str, ...]
    kinds: tuple[str, ...]


def pattern_batch(patterns) -> PatternBatch:
    """Stack :class:`onn_jax.gaits.Pattern` s into one batch."""
    if not patterns:
        raise ValueError("patterns is empty")
    tables = [periodic_table(p.t, p.y, p.period) for p in patterns]
    table = PeriodicTable(*(jnp.stack(x) for x in zip(*tables, strict=True)))
    amplitude = np.array([(np.max(p.y) - np.min(p.y)) / 2 for p in patterns])
    return PatternBatch(
        table,
        amplitude,
        tuple(p.name for p in patterns),
        tuple(p.kind for p in patterns),
    )


class LearnerRun(NamedTuple):
    """One seed of one learner: training error after every epoch ``(P, E)``, testing
    error ``(P,)`` (the pattern's unit), the wall time (s) of the call and the
    parameters it learns a pattern (0: not stated)."""

    curve: np.ndarray
    test_error: np.ndarray
    wall_time: float
    num_params: int = 0


def initial_frequencies(key, num_patterns: int, n: int, period) -> jnp.ndarray:
    """``(P, N)``: oscillator ``k`` uniform in ``[(k + 0.5), (k + 1.5)] 2 pi / P``."""
    u = jax.random.uniform(key, (num_patterns, n))
    return (jnp.arange(n) + 0.5 + u) * (2 * jnp.pi / jnp.asarray(period)[:, None])


# -- online learners -----------------------------------------------------------


@functools.partial(jax.jit, static_argnums=(0, 1))
def _online_batch(config: CompareConfig, method: str, table, omega0):
    kw = {"steps_per_period": config.steps_per_period}
    if method == "pcpg":
        init = pcpg_init

        def learn(state, tab, **k):
            return pcpg_learn(config.pcpg, state, tab, **k)
    else:

        def init(om):
            return cds_ods_init(config.cds_ods, om)

        def learn(state, tab, **k):
            return cds_ods_learn(config.cds_ods, state, tab, **k)

    def one(tab, om):
        state, t_end, curve = learn(init(om), tab, epochs=config.online_epochs, **kw)
        _, _, test = learn(
            state, tab, t0=t_end, epochs=config.test_cycles, learn=False, **kw
        )
        return curve, rmse(test)

    return jax.vmap(one)(table, omega0)


def _online(config: CompareConfig, method: str, key, batch: PatternBatch):
    n_pat = batch.amplitude.shape[0]
    omega0 = initial_frequencies(key, n_pat, config.num_oscillators, batch.table.period)
    start = time.perf_counter()
    curve, test = _online_batch(config, method, batch.table, omega0)
    curve, test = np.asarray(curve), np.asarray(test)
    n = config.num_oscillators
    # PCPG: omega, alpha and phi a oscillator (phi_0 fixed) and the offset; CDS-ODS:
    # omega and alpha a pool oscillator, the offset and the DMP's kernel weights.
    learned = 3 * n if method == "pcpg" else 2 * n + 1 + config.cds_ods.num_kernels
    return LearnerRun(curve, test, time.perf_counter() - start, learned)


def learn_pcpg(key, batch: PatternBatch, config: CompareConfig) -> LearnerRun:
    """PCPG on every pattern of ``batch`` from ``key``."""
    return _online(config, "pcpg", key, batch)


def learn_cds_ods(key, batch: PatternBatch, config: CompareConfig) -> LearnerRun:
    """CDS-ODS on every pattern of ``batch`` from ``key``."""
    return _online(config, "cds_ods", key, batch)


# -- swarm learners ------------------------------------------------------------


def _normalised_record(batch: PatternBatch, config: CompareConfig, cycles, start=0):
    """Times ``(T,)`` in periods and the patterns' values there ``(T, P)``."""
    k = config.samples_per_period
    tau = start + np.arange(cycles * k) / k
    y = jax.vmap(lambda tab: teach(tab, jnp.asarray(tau) * tab.period)[0])(batch.table)
    return tau.astype(np.float32), np.asarray(y).T


def _onn_spec(num_patterns: int, config: CompareConfig, neurons: int | None = None):
    from onn_jax._src.network import NetworkSpec

    # In periods the bands reach (N + 1.5) 2 pi; dt only bounds Euler's stability
    # check here (the fitness is the closed form).
    neurons = config.num_oscillators if neurons is None else neurons
    v1_max = (neurons + 2) * 2 * math.pi
    return NetworkSpec(
        num_joints=num_patterns,
        neurons_per_joint=neurons,
        dt=0.1 / (0.2 * v1_max**2),
        v1_max=v1_max,
    )


def sized_neurons(batch: PatternBatch, config: CompareConfig) -> int:
    """The neurons ``onn_ngpso_auto`` gives every pattern: the largest of the
    patterns' :func:`sizing.neurons_needed`, each with a tolerance of half
    its acceptable error (the other half is left to training)."""
    from onn_jax._src.sizing import neurons_needed

    tau, y = _normalised_record(batch, config, config.train_cycles)
    tolerance = 0.5 * config.rel_threshold * batch.amplitude
    return int(neurons_needed(tau, y, 1.0, tolerance=tolerance).max())


def _learn_onn(ablation_name: str, init: str = "random", auto=False):
    def learner(key, batch: PatternBatch, config: CompareConfig) -> LearnerRun:
        from onn_jax._src.network import closed_form
        from onn_jax._src.training.config import TrainConfig, ablation
        from onn_jax._src.training.driver import train

        n_pat = batch.amplitude.shape[0]
        spec = _onn_spec(n_pat, config, sized_neurons(batch, config) if auto else None)
        tau, y = _normalised_record(batch, config, config.train_cycles)
        cfg = TrainConfig(
            num_particles=config.num_particles,
            stages=(
                ("bias", config.bias_epochs),
                ("neurons", config.swarm_epochs - config.bias_epochs),
            ),
            estimator="exact",
            patience=10**9,
            chunk=50,
            init=init,
        )
        cfg, hp = ablation(ablation_name, cfg)
        start = time.perf_counter()
        res = train(key, spec, tau, y, cfg, hp, period=1.0)
        tau_test, y_test = _normalised_record(
            batch, config, config.test_cycles, start=config.train_cycles
        )
        out = np.asarray(closed_form(spec, res.params, jnp.asarray(tau_test)))
        test = rmse(out - y_test, axis=0)
        curve = np.asarray(res.history).T  # (P, E)
        learned = 3 * spec.neurons_per_joint + 1  # w, v1, v2 a neuron and the bias
        return LearnerRun(curve, test, time.perf_counter() - start, learned)

    return learner


learn_onn_ngpso = _learn_onn("ng-pso")
learn_onn_pso = _learn_onn("pso")
learn_onn_ng = _learn_onn("ng-only")
learn_onn_ngpso_lsq = _learn_onn("ng-pso", init="harmonic")
learn_onn_ngpso_auto = _learn_onn("ng-pso", init="harmonic", auto=True)


@functools.lru_cache(maxsize=8)
def _evosax_batch(config: CompareConfig, num_patterns: int):
    """The compiled evosax run for ``num_patterns`` patterns (built once)."""
    from evosax.algorithms import PSO

    from onn_jax._src.network import joint_output

    spec = _onn_spec(num_patterns, config)
    dim = 3 * config.num_oscillators + 1  # no coupling edge: the shift is inert
    size = config.num_particles
    es = PSO(population_size=size, solution=jnp.zeros(dim))
    params = es.default_params

    def score(z, t, y_j):
        return rmse(joint_output(spec, z, t, shift=0.0) - y_j)

    def one(k, lo, hi, tau, y_j, tau_test, y_t):
        def fitness(pop):
            # Positions outside the box are scored where they are clipped to, as an
            # evosax user would bound an unconstrained strategy.
            return jax.vmap(lambda z: score(jnp.clip(z, lo, hi), tau, y_j))(pop)

        k_init, k_es, k_run = jax.random.split(k, 3)
        pop = jax.random.uniform(k_init, (size, dim), minval=lo, maxval=hi)
        state = es.init(k_es, pop, fitness(pop), params)

        def body(state, kk):
            k_ask, k_tell = jax.random.split(kk)
            pop, state = es.ask(k_ask, state, params)
            state, _ = es.tell(k_tell, pop, fitness(pop), state, params)
            return state, state.best_fitness

        state, curve = jax.lax.scan(
            body, state, jax.random.split(k_run, config.swarm_epochs)
        )
        best = jnp.clip(state.best_solution, lo, hi)
        return curve, score(best, tau_test, y_t)

    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, None, 0, None, 0)))


def learn_evosax_pso(key, batch: PatternBatch, config: CompareConfig) -> LearnerRun:
    """evosax's PSO (its default hyperparameters), one swarm a pattern, vmapped."""
    from onn_jax._src.training.problem import joint_bounds

    n_pat = batch.amplitude.shape[0]
    n = config.num_oscillators
    tau, y = _normalised_record(batch, config, config.train_cycles)
    tau_test, y_test = _normalised_record(
        batch, config, config.test_cycles, start=config.train_cycles
    )
    bands = [((k + 0.5) * 2 * math.pi, (k + 1.5) * 2 * math.pi) for k in range(n)]
    box = joint_bounds(_onn_spec(n_pat, config), y, bands)
    dim = 3 * n + 1
    run = _evosax_batch(config, n_pat)
    start = time.perf_counter()
    curve, test = run(
        jax.random.split(key, n_pat),
        box.lower[:, :dim],
        box.upper[:, :dim],
        jnp.asarray(tau),
        jnp.asarray(y.T),
        jnp.asarray(tau_test),
        jnp.asarray(y_test.T),
    )
    curve, test = np.asarray(curve), np.asarray(test)  # the read back ends the run
    return LearnerRun(curve, test, time.perf_counter() - start, dim)


LEARNERS: dict[str, Callable] = {
    "onn_ngpso": learn_onn_ngpso,
    "onn_pso": learn_onn_pso,
    "onn_ng": learn_onn_ng,
    "onn_ngpso_lsq": learn_onn_ngpso_lsq,
    "onn_ngpso_auto": learn_onn_ngpso_auto,
    "evosax_pso": learn_evosax_pso,
    "pcpg": learn_pcpg,
    "cds_ods": learn_cds_ods,
}
assert tuple(LEARNERS) == METHODS, "a learner for each method, in the table's order"

EPOCH_UNIT = {
    "onn_ngpso": "swarm iteration",
    "onn_pso": "swarm iteration",
    "onn_ng": "swarm iteration",
    "onn_ngpso_lsq": "swarm iteration",
    "onn_ngpso_auto": "swarm iteration",
    "evosax_pso": "swarm iteration",
    "pcpg": "period presented",
    "cds_ods": "period presented",
}


# -- the harness -----------------------------------------------------------------


class Comparison(NamedTuple):
    """Every learner's runs ``{method: [LearnerRun per seed]}`` and the batch."""

    runs: dict
    batch: PatternBatch
    config: CompareConfig


def compare(
    key, patterns, config: CompareConfig = CompareConfig(), progress=None
) -> Comparison:
    """Run every method of ``config.methods`` on ``patterns`` for ``config.seeds``
    seeds drawn from ``key``. ``progress(method, seed_index, run)`` is called before
    each run with ``run=None`` (the first seed of a method compiles) and after it
    with its :class:`LearnerRun`."""
    batch = pattern_batch(patterns)
    keys = jax.random.split(key, config.seeds)
    runs = {}
    for method in config.methods:
        runs[method] = []
        for s in range(config.seeds):
            if progress is not None:
                progress(method, s, None)
            # The same key for every method: seed s draws each one's start.
            run = LEARNERS[method](keys[s], batch, config)
            runs[method].append(run)
            if progress is not None:
                progress(method, s, run)
    return Comparison(runs, batch, config)
