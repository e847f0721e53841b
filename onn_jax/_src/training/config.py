"""Training settings: the user's :class:`TrainConfig`, and what it becomes inside.

A :class:`TrainConfig` holds everything :func:`onn_jax.train` is told. Inside, it is
split three ways: :class:`Settings`, what one NG-PSO iteration compiles (with the
backend's choices made, :meth:`TrainConfig.settings`); :class:`StopRules`, the
stopping tests as arrays, so that changing them does not recompile; and the stages
(each a coordinate mask and a budget, :func:`training.problem.stage_masks`).
The PSO's ``c3`` counts Gauss-Newton steps: the loop's direction is the step itself
(:func:`loop_hyperparams`), so ``c3`` means the same in :func:`onn_jax.pso.ask`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from onn_jax._src import fields

if TYPE_CHECKING:
    from jax import Array

    from onn_jax._src.pso import PSOHyperparams

# JAX is imported where it is used, not here: the command line builds its options from
# this module, and --help should not wait for JAX.

STAGES = ("bias", "neurons", "coupling")  # coupling: the edges' phase shifts d


_field = fields.field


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
        (:func:`fused.simulate_fitness_fused`, 10 times the scan there) and
        through the scan elsewhere, where Pallas would only interpret it; the choice
        made is in :attr:`TrainResult.settings`.
      trust_region: largest move of any coordinate by one Gauss-Newton step of the
        natural-gradient term, as a fraction of its box (None: no limit).
      fisher_samples: for the exact estimator, the number K of time steps (one per
        stratum, drawn afresh each iteration) at which the Jacobian, Fisher and
        gradient are formed (sums scaled by T / K); None: all T steps. The cost of
        the natural gradient falls by about T / K, the fitness still uses every
        step (:func:`natural_gradient.stratified_steps`).
      ng_kernel: for the exact estimator, ``"xla"`` (``jax.jacfwd`` and the Fisher
        solve, vmapped) or ``"fused"``: one Pallas kernel a joint that accumulates
        ``J^T J`` and ``J^T r`` over the steps without storing ``J`` and solves in
        registers (:func:`fused.joint_natural_gradient_fused`), on a GPU; on
        other backends, where Pallas would only interpret it, the XLA path.
        ``"auto"`` (the default) is ``"fused"`` for the exact estimator and
        ``"xla"`` otherwise, and ``"xla"`` in a sharded run (``train(...,
        shard=True)``): the kernel is not written for a swarm split over devices (no
        ``shard_map``). Both paths are correct float32 solves; the kernel's speed is
        in benchmarks/README.md.
    """

    num_particles: int = _field(
        64, "particles in each joint's swarm", flag="--particles", low=1
    )
    stages: tuple[tuple[str, int], ...] = _field(
        (("bias", 20), ("neurons", 300), ("coupling", 20)),
        "training stages in order, each with its iteration budget (bias, neurons, "
        "coupling or all)",
        flag="--stages",
        metavar="NAME:ITERS,...",
    )
    target_rmse: float = _field(
        0.0,
        "stop a stage once every joint's RMSE is at most this (rad; 0: never)",
        flag="--target",
        low=0,
    )
    patience: int = _field(
        60,
        "stop a stage after this many iterations in which no joint's best RMSE fell "
        "by more than 1e-5 rad",
        flag="--patience",
        low=1,
    )
    stall_tol: float = 1e-5
    estimator: str = _field(
        "exact",
        "natural-gradient term: exact, sampled eNAC, or none (plain PSO)",
        flag="--estimator",
        choices=("exact", "enac", "none"),
    )
    sigma: float = _field(
        0.1,
        "exploration standard deviation of the Gaussian policy (rad; in [1e-6, pi]: "
        "below, sigma^2 in the Fisher matrix underflows float32's range; above, the "
        "noise covers every angle)",
        flag="--sigma",
        low=1e-6,
        high=math.pi,
    )
    damping: float = 1e-3
    num_episodes: int = 64
    v1_range: tuple[float, float] | None = None
    harmonic_bands: bool = True
    init: str = _field(
        "harmonic",
        "swarm start: one particle a joint at the least-squares harmonic fit "
        "(harmonic), or all uniform in the box (random, as in the paper)",
        flag="--init",
        choices=("harmonic", "random"),
    )
    chunk: int = 20
    trust_region: float | None = 0.05
    fitness: str = _field(
        "closed_form",
        "Eq. 11 in closed form, or Eq. 1-3 simulated (fused: through the Pallas "
        "kernel on a GPU)",
        choices=("closed_form", "simulate", "fused"),
    )
    fisher_samples: int | None = _field(
        None,
        "form the exact estimator from K stratified time steps a generation (about "
        "T / K times cheaper; default: every step)",
        flag="--fisher-samples",
        low=1,
        metavar="K",
    )
    ng_kernel: str = _field(
        "auto",
        "exact estimator through XLA or, on a GPU, the fused Pallas kernel (auto: the "
        "kernel on a GPU)",
        flag="--ng-kernel",
        choices=("auto", "xla", "fused"),
    )

    def __post_init__(self):
        fields.check_all(self)
        for name, iters in self.stages:
            if name not in (*STAGES, "all"):
                raise ValueError(
                    f"unknown stage {name!r}: use bias, neurons, coupling or all"
                )
            if int(iters) != iters or not 0 <= iters <= fields.MAX_COUNT:
                raise ValueError(
                    f"stage {name!r} needs iterations in [0, {fields.MAX_COUNT}], "
                    f"got {iters}"
                )
        if self.ng_kernel == "fused" and self.estimator != "exact":
            raise ValueError(
                f"ng_kernel='fused' needs estimator='exact', got {self.estimator!r}"
            )
        if self.damping < 0 or self.chunk < 1:
            raise ValueError("damping must be >= 0 and chunk >= 1")
        if self.v1_range is not None and not 0 <= self.v1_range[0] < self.v1_range[1]:
            raise ValueError(
                f"v1_range must satisfy 0 <= low < high, got {self.v1_range}"
            )

    def settings(self, shard: bool = False) -> Settings:
        """The compiled part of this config with its backend choices made
        (:mod:`backend`): what one iteration compiles, and nothing else."""
        from onn_jax._src import backend

        fitness = self.fitness
        if fitness == "fused" and not backend.kernels_compiled():
            fitness = "simulate"
        kernel = self.ng_kernel
        if kernel == "auto":
            # The Pallas kernel is not written for a swarm split over devices; the XLA
            # path's partitioning is the one tests/test_sharding.py checks.
            kernel = "fused" if self.estimator == "exact" and not shard else "xla"
        if kernel == "fused" and not backend.kernels_compiled():
            kernel = "xla"
        # Settings' fields are a subset of this config's, copied by name.
        same = {f.name: getattr(self, f.name) for f in dataclasses.fields(Settings)}
        return Settings(**{**same, "fitness": fitness, "ng_kernel": kernel})

    def rules(self) -> StopRules:
        """The stopping rules as a pytree of arrays (:class:`StopRules`)."""
        return StopRules(
            np.float32(self.target_rmse),
            np.int32(min(self.patience, 2**31 - 1)),
            np.float32(self.stall_tol),
        )


def config_options(names=None) -> list[tuple[str, dataclasses.Field]]:
    """``(flag, field)`` of every :class:`TrainConfig` field the command line offers,
    in the order of the class (``names``: only these fields)."""
    return fields.options(TrainConfig, names)


@dataclasses.dataclass(frozen=True)
class Settings:
    """What one NG-PSO iteration compiles (:meth:`TrainConfig.settings`): the swarm
    size, the estimator and its constants, the fitness and kernel actually used
    (``fitness`` one of ``closed_form``, ``simulate``, ``fused``, the last only on a
    GPU; ``ng_kernel`` ``xla`` or ``fused``) and the iterations a chunk."""

    num_particles: int
    estimator: str
    sigma: float
    damping: float
    num_episodes: int
    trust_region: float | None
    fitness: str
    fisher_samples: int | None
    ng_kernel: str
    chunk: int

    @property
    def simulated(self) -> bool:
        """The fitness integrates Eq. 1-3 (on the grid ``k spec.dt``)."""
        return self.fitness != "closed_form"


class StopRules(NamedTuple):
    """When a stage stops, besides its budget: every joint's best RMSE at most
    ``target_rmse``, or ``patience`` iterations in which no joint's best fell by more
    than ``stall_tol``. Arrays, so that changing them does not recompile."""

    target_rmse: Array
    patience: Array
    stall_tol: Array

    @classmethod
    def never(cls) -> StopRules:
        """Every stage runs its whole budget (:func:`onn_jax.sweep`)."""
        return cls(np.float32(-np.inf), np.int32(2**31 - 1), np.float32(0.0))


# The default c3 of each estimator, in Gauss-Newton steps (see loop_hyperparams).
DEFAULT_C3 = {"exact": 0.5, "enac": 0.25, "none": 0.0}


def loop_hyperparams(config: TrainConfig, hp: PSOHyperparams | None = None):
    """``hp``, or by default the constriction preset with ``c3`` 0.5 for the exact
    estimator, 0.25 for eNAC and 0 for none.

    ``c3`` weighs the swarm's direction, and the direction the training loop gives is
    the Gauss-Newton step ``x = F^-1 grad J / (2 sigma^2)`` (:func:`onn_jax.training.
    direction`): ``c3 = 1`` adds one step to the velocity whatever sigma is, in
    :func:`onn_jax.pso.ask` as in ``train``. Fields may be batched (a sweep's).
    """
    if hp is None:
        from onn_jax._src.pso import PSOHyperparams

        hp = PSOHyperparams.constriction(c3=DEFAULT_C3[config.estimator])
        return hp
    import jax

    for name, value in hp._asdict().items():
        # NaN or inf here stops the swarm without a word (every move becomes NaN and
        # is masked); an abstract value under a caller's jit cannot be checked.
        try:
            values = np.asarray(value, np.float64)
        except jax.errors.TracerArrayConversionError:
            continue
        if not np.all(np.isfinite(values)):
            raise ValueError(f"hp.{name} must be finite, got {value}")
    return hp


# The training ablations of Table II, by the name the CLI and the comparison share.
ABLATIONS = ("ng-pso", "pso", "ng-only")


def ablation(
    name: str, config: TrainConfig, hp: PSOHyperparams | None = None, ng_c3=1.0
) -> tuple[TrainConfig, PSOHyperparams | None]:
    """``(config, hp)`` of one of :data:`ABLATIONS`:

    - ``ng-pso``: as given (NG-PSO; ``hp`` None is :func:`loop_hyperparams`' default);
    - ``pso``: plain PSO, no natural-gradient term (``estimator="none"``, ``c3 = 0``);
    - ``ng-only``: the natural gradient alone, ``w = c1 = c2 = 0`` and ``c3 = ng_c3``
      (Gauss-Newton steps): every particle of the swarm descends on its own from its
      start, with the same particles and fitness evaluations as NG-PSO.
    """
    if name not in ABLATIONS:
        raise ValueError(f"ablation must be one of {ABLATIONS}, got {name!r}")
    if name == "pso":
        config = dataclasses.replace(
            config, estimator="none", fisher_samples=None, ng_kernel="xla"
        )
        hp = loop_hyperparams(config, hp)._replace(c3=0.0)
    elif name == "ng-only":
        if config.estimator == "none":
            raise ValueError("ablation 'ng-only' needs estimator 'exact' or 'enac'")
        from onn_jax._src.pso import PSOHyperparams

        hp = PSOHyperparams(inertia=0.0, c1=0.0, c2=0.0, c3=ng_c3)
    return config, hp


ENGINES = ("mjx", "cpu")  # rollouts' physics: MuJoCo MJX, MuJoCo's C engine


@dataclasses.dataclass(frozen=True)
class WalkTrainConfig:
    """Settings of :func:`onn_jax.sim.train_walking`.

    Attributes:
      num_particles: swarm size.
      iterations: swarm iterations.
      horizon: rollout length (s).
      init_spread: initial particles uniform in ``theta* +- init_spread r``.
      estimator: ``"enac"`` (parameter-noise eNAC, ``num_episodes`` rollouts a
        particle and iteration) or ``"none"`` (plain PSO).
      num_episodes, sigma: eNAC episodes and noise (a fraction of ``r``).
      imitation_weight: ``lambda`` of the RMSE term (m/rad).
      engine: ``"mjx"`` or ``"cpu"`` (MuJoCo's C engine), as in
        :func:`onn_jax.sim.rollout`.
      reflex_range: half-width of the set-point reflex gains' box (network output
        units per sensor unit; 0 keeps the reflex fixed).
      pushes, push_force: score every particle as the mean over one unpushed
        rollout and ``pushes`` rollouts with random pushes up to ``push_force`` (N,
        0.1 s), one fixed set for the whole run (common random numbers, so that
        personal bests stay comparable); 0 pushes: a single unpushed rollout.
      starts, start_noise: and ``starts`` unpushed rollouts from the robot's pose
        with uniform noise ``+-start_noise`` on every joint coordinate and velocity
        (:meth:`onn_jax.sim.Start.noisy`), also one fixed set: a controller tuned
        to the one trajectory from the exact pose is not rewarded.

    The fields with a ``flag`` are the options of ``train --fitness mjx``.
    """

    num_particles: int = _field(
        16, "controllers a walking generation", flag="--walk-particles", low=1
    )
    iterations: int = _field(
        20, "walking generations", flag="--walk-iterations", low=0, metavar="N"
    )
    horizon: float = _field(
        10.0, "simulated time of each rollout (s)", flag="--walk-horizon", above=0
    )
    init_spread: float = _field(
        0.3, "initial spread in the box (a fraction of it)", low=0, high=1.0
    )
    estimator: str = _field(
        "none", "eNAC's natural gradient or none", choices=("enac", "none")
    )
    num_episodes: int = _field(8, "eNAC episodes a particle", low=2)
    sigma: float = _field(
        0.1, "eNAC's parameter noise (box units, in [1e-6, 1]: past 1 it leaves the "
        "box)", low=1e-6, high=1.0,
    )  # fmt: skip
    imitation_weight: float = _field(1.0, "weight of the imitation RMSE", low=0)
    engine: str = _field(
        "mjx", "physics engine: MJX or MuJoCo's C engine", flag="--engine",
        choices=ENGINES,
    )  # fmt: skip
    pushes: int = _field(
        0, "pushed rollouts a controller", flag="--walk-pushes", low=0, metavar="N"
    )
    push_force: float = _field(
        10.0, "largest push on the torso (N)", flag="--walk-push-force", low=0
    )
    reflex_range: float = _field(
        0.0,
        "box half-width of the set-point reflex (0: not trained)",
        flag="--walk-reflex-range",
        low=0,
    )
    starts: int = _field(
        0,
        "rollouts a controller from noisy standing starts",
        flag="--walk-starts",
        low=0,
        metavar="N",
    )
    start_noise: float = _field(
        0.01,
        "uniform noise of those starts (+- rad or m, and /s)",
        flag="--walk-start-noise",
        low=0,
    )

    def __post_init__(self):
        fields.check_all(self)

    @property
    def method(self) -> str:
        """``"NG-PSO"`` with the natural-gradient term (eNAC), else ``"PSO"``."""
        return "NG-PSO" if self.estimator == "enac" else "PSO"


CONTROL_METHODS = ("pso", "cma_es", "open_es")

# The control suite's tasks that onn_jax builds in (sim.tasks gives their rewards).
SUITE_TASKS = ("walker-stand", "walker-walk", "walker-run", "cheetah-run",
               "hopper-stand", "hopper-hop", "quadruped-walk",
               "quadruped-run", "swimmer-swimmer6", "swimmer-swimmer15")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """Settings of :func:`onn_jax.sim.train_control`: the swarm, its budget, the
    training starts and horizon, the estimator, the search box's half-widths and the
    physics engine; the fields with a flag are the options of ``onn-jax control``."""

    num_particles: int = _field(32, "particles of the swarm", flag="--particles", low=1)
    iterations: int = _field(
        10**6, "most swarm iterations (the time budget ends a run first)",
        flag="--iterations", low=0, metavar="N",
    )  # fmt: skip
    minutes: float = _field(
        10.0, "wall-clock budget of the search (min)", flag="--minutes", above=0
    )
    starts: int = _field(
        8, "training starts a particle, from the task's own starts", flag="--starts",
        low=1, metavar="K",
    )  # fmt: skip
    horizon: int | None = _field(
        None, "control steps of a training rollout (default: the episode's)",
        flag="--horizon", low=1, metavar="STEPS",
    )  # fmt: skip
    method: str = _field(
        "pso", "the search: PSO (NG-PSO with --estimator enac), or evosax's CMA-ES "
        "or OpenAI-ES (the peers extra)", flag="--method", choices=CONTROL_METHODS,
    )  # fmt: skip
    estimator: str = _field(
        "none", "PSO's natural-gradient term: eNAC, or none (plain PSO)",
        flag="--estimator", choices=("enac", "none"),
    )  # fmt: skip
    neighbours: int = _field(
        0, "PSO's neighbourhood: 0, the whole swarm's best (the paper's), or a ring "
        "of K particles a side whose best each particle follows",
        flag="--neighbours", low=0, metavar="K",
    )  # fmt: skip
    training_starts: str | None = _field(
        None, "'fresh': K new training starts every iteration; 'fixed': one set "
        "for the run (default: fresh for evosax's methods, fixed for PSO, whose "
        "personal bests must compare across iterations)", flag="--training-starts",
        choices=("fresh", "fixed"),
    )  # fmt: skip
    validation: int = _field(
        16, "held-aside starts that choose the controller returned (--choose-on "
        "validation)", flag="--validation", low=1, metavar="V",
    )  # fmt: skip
    choose_on: str = _field(
        "validation", "'validation': the controller returned is the search's "
        "candidate (evosax's mean each iteration, PSO's best each time it improves) "
        "that scores best on --validation held-aside starts; 'training': the best "
        "sample on the training starts (fixed training starts only)",
        flag="--choose-on", choices=("validation", "training"),
    )  # fmt: skip
    swarm: str = _field(
        "uniform", "PSO's first positions: 'uniform' in the box, or 'rhythmic' (each "
        "particle one rhythm: one fundamental and its harmonics for every joint, half "
        "of them a wave travelling along the joints, biases and feedback in a quarter "
        "of their range)", flag="--swarm", choices=("uniform", "rhythmic"),
    )  # fmt: skip
    family: float | None = _field(
        None, "PSO's share of the budget (iterations and minutes) spent in the gait "
        "family first (every joint one waveform at one frequency, shifted along the "
        "joints; a posture; one reflex a sensor), then the whole box from its bests "
        "(0: the whole box from the start, 1: the family alone; default 0.5 for "
        "PSO)", flag="--family", low=0.0, high=1.0, metavar="SHARE",
    )  # fmt: skip
    restart: int = _field(
        30, "evosax's methods: iterations without a better choice of controller "
        "after which the strategy starts again from the one chosen, at its initial "
        "standard deviation (0: never)", flag="--restart", low=0, metavar="N",
    )  # fmt: skip
    num_episodes: int = _field(8, "eNAC's perturbed rollouts a particle", low=2)
    es_sigma: float = _field(
        0.1, "the evosax strategies' initial standard deviation (box half-widths, in "
        "[1e-6, 2]: past 2 nearly every sample is clipped to the box's faces)",
        low=1e-6, high=2.0,
    )  # fmt: skip
    sigma: float = _field(
        0.05, "eNAC's parameter noise (box units, in [1e-6, 1]: past 1 it leaves the "
        "box)", low=1e-6, high=1.0,
    )  # fmt: skip
    amplitude: float = _field(
        1.0, "largest neuron amplitude (network output units)", flag="--amplitude",
        above=0,
    )  # fmt: skip
    bias: float = _field(1.0, "largest |bias| (network output units)", low=0)
    gain: float = _field(0.5, "largest |sensor gain| into the neurons", low=0)
    reflex: float = _field(
        1.0, "largest |set-point reflex gain|", flag="--reflex", low=0
    )
    min_frequency: float = _field(0.3, "lowest neuron frequency (Hz)", above=0)
    get_up: str = _field(
        "none", "a second mode that takes over the set points where a learnt gate of "
        "the sensors opens (a linear law for getting up), or none", flag="--get-up",
        choices=("none", "gate"),
    )  # fmt: skip
    gate: float = _field(5.0, "largest |gate weight| (per sensor unit) and |gate bias|",
                         above=0)  # fmt: skip
    engine: str = _field(
        "cpu", "physics engine of training: MJX or MuJoCo's C engine",
        flag="--engine", choices=ENGINES,
    )  # fmt: skip

    def __post_init__(self):
        fields.check_all(self)
        if self.estimator == "enac" and self.method != "pso":
            raise ValueError(
                f"estimator='enac' is PSO's term; method is {self.method!r}"
            )
        if self.neighbours and self.method != "pso":
            raise ValueError(f"neighbours is PSO's ring; method is {self.method!r}")
        if self.swarm != "uniform" and self.method != "pso":
            raise ValueError(
                f"swarm is PSO's first positions; method is {self.method!r}"
            )
        if self.family is not None and self.method != "pso":
            raise ValueError(f"family is PSO's first stage; method is {self.method!r}")
        if self.restart != 30 and self.method == "pso":
            raise ValueError(f"restart is evosax's methods'; method is {self.method!r}")
        if self.choose_on == "training" and self.fresh_starts:
            raise ValueError(
                "choose_on='training' needs fixed training starts: with fresh ones "
                "no two samples are scored on the same starts"
            )
        if self.training_starts == "fresh" and self.method == "pso":
            raise ValueError(
                "training_starts='fresh' is for evosax's methods: PSO's personal "
                "bests compare across iterations only on one set of starts"
            )

    @property
    def fresh_starts(self) -> bool:
        """Whether every iteration draws new training starts (``training_starts``,
        or the method's default)."""
        if self.training_starts is None:
            return self.method != "pso"
        return self.training_starts == "fresh"

    @property
    def family_share(self) -> float:
        """PSO's share of the budget in the gait family (``family``, or 0.5 for PSO
        by default; 0 for evosax's methods)."""
        if self.family is None:
            return 0.5 if self.method == "pso" else 0.0
        return self.family

    @property
    def label(self) -> str:
        """The method as tables name it: NG-PSO, PSO, CMA-ES or OpenAI-ES."""
        if self.method == "pso":
            return "NG-PSO" if self.estimator == "enac" else "PSO"
        return {"cma_es": "CMA-ES", "open_es": "OpenAI-ES"}[self.method]
