"""Natural-gradient particle swarm optimisation (Eq. 8-9, Algorithm 1), minimising.

For particle i with position p_i, velocity v_i, personal best pbest_i and the swarm's
best gbest, with r1, r2 uniform in [0, 1] drawn per particle and dimension,

    v_i <- w v_i + c1 r1 (pbest_i - p_i) + c2 r2 (gbest - p_i) + c3 NG(p_i)   (Eq. 8)
    p_i <- p_i + v_i                                                        (Eq. 9)

The paper's swarm is fully connected (every particle follows ``gbest``). With a ring
of ``k`` neighbours a side (Kennedy's "lbest"), particle ``i`` follows instead the
best personal best among particles ``i - k .. i + k`` (indices mod ``S``): news of a
good region travels ``k`` places an iteration, so the swarm takes longer to gather
on the first good optimum it finds, which in many dimensions is often not the best.

then velocity clamping ``|v| <= v_max (upper - lower)``, bounds handling per dimension
(clip, reflect or periodic) and Algorithm 1's bookkeeping: a particle whose new fitness
is lower than its personal best replaces it, and the lowest personal best is the global
best. Non-finite fitness counts as +inf, so NaN or inf never becomes a best.
``r1`` and ``r2`` share one 32-bit draw, 16 bits each (:func:`pso_coefficients`): on
multiples of ``2^-16`` in ``[0, 1)``.

The strategy is an ask/tell pair in the manner of evosax: :func:`init` makes a swarm
at rest from scored positions (:func:`draw` gives uniform ones), :func:`ask` moves it
(Eq. 8-9, bounds) and returns the positions to score, :func:`tell` does the
bookkeeping. Nothing here knows what is optimised: a natural-gradient ``direction``
``(S, d)`` is an argument of :func:`ask`, and a coordinate is frozen by a zero
``v_max`` in that dimension (``hp.v_max`` may be a ``(d,)`` array).

The printed Eq. 8 has no inertia (w = 1), under which velocities grow without bound;
:meth:`PSOHyperparams.paper` keeps that form, and the default is Clerc's constriction
(w = 0.7298, c1 = c2 = 1.49618), inside Poli's stability region
``c1 + c2 < 24 (1 - w^2) / (7 - 5 w)``. ``NG(p)`` is any ascent direction of the
return, i.e. a descent direction of the fitness (the natural gradient of
:mod:`onn_jax.natural_gradient`); ``c3 = 0`` is plain PSO.

State and hyperparameters are separate pytrees (evosax style), so swarms can be vmapped
over seeds and settings; the key comes first and is split by the caller.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

CLIP, REFLECT, PERIODIC = 0, 1, 2


class PSOHyperparams(NamedTuple):
    """Hyperparameters of Eq. 8 (scalars or arrays, vmappable)."""

    inertia: float | Array = 0.7298
    c1: float | Array = 1.49618
    c2: float | Array = 1.49618
    c3: float | Array = 0.0
    # Velocity clamp, a fraction of (upper - lower); a (d,) array of them may hold some
    # dimensions still (0 there), which is how a training stage freezes coordinates.
    v_max: float | Array = 0.2

    @classmethod
    def paper(cls, c1: float = 2.0, c2: float = 2.0, c3: float = 0.0, v_max=0.2):
        """Eq. 8 as printed: no inertia weight (w = 1)."""
        return cls(1.0, c1, c2, c3, v_max)

    @classmethod
    def constriction(cls, c3: float = 0.0, v_max: float = 0.2):
        """Clerc's constriction: w = 0.7298, c1 = c2 = 1.49618 (the default)."""
        return cls(0.7298, 1.49618, 1.49618, c3, v_max)


def poli_stable(inertia: float, c1: float, c2: float) -> bool:
    """Poli's order-2 stability: ``|w| < 1``, ``c1 + c2 < 24 (1 - w^2) / (7 - 5 w)``."""
    return abs(inertia) < 1 and c1 + c2 < 24 * (1 - inertia**2) / (7 - 5 * inertia)


class Bounds(NamedTuple):
    """Box ``lower <= p <= upper`` (each ``(d,)``) and its handling per dimension,
    ``mode (d,)`` of CLIP, REFLECT or PERIODIC. A pytree: vmappable over swarms."""

    lower: Array
    upper: Array
    mode: Array

    @classmethod
    def box(cls, lower, upper, mode=CLIP) -> Bounds:
        """Validated bounds; ``mode`` is one value or one per dimension."""
        lower = np.asarray(lower, np.float32)
        upper = np.asarray(upper, np.float32)
        mode = np.broadcast_to(np.asarray(mode, np.int32), lower.shape)
        if lower.ndim != 1 or upper.shape != lower.shape:
            raise ValueError(
                f"lower and upper must be vectors of one length, got {lower.shape} and "
                f"{upper.shape}"
            )
        if not np.all(np.isfinite(lower) & np.isfinite(upper) & (lower < upper)):
            raise ValueError(
                "bounds must be finite with lower < upper in every dimension"
            )
        if not np.all(np.isin(mode, (CLIP, REFLECT, PERIODIC))):
            raise ValueError(f"mode must be CLIP, REFLECT or PERIODIC, got {mode}")
        return cls(jnp.asarray(lower), jnp.asarray(upper), jnp.asarray(mode))


class SwarmState(NamedTuple):
    """Positions and velocities ``(S, d)``, personal bests ``(S, d)`` and ``(S,)``,
    global best ``(d,)`` and ``()``, iteration count."""

    position: Array
    velocity: Array
    pbest: Array
    pbest_fitness: Array
    gbest: Array
    gbest_fitness: Array
    iteration: Array


def _finite(fitness):
    return jnp.where(jnp.isfinite(fitness), fitness, jnp.inf)


def _apply_bounds(bounds: Bounds, position, velocity):
    lo, hi, mode = bounds
    span = hi - lo
    clipped = jnp.clip(position, lo, hi)
    # Reflection folds the overshoot back inside (a triangle wave of period 2 span).
    folded = jnp.mod(position - lo, 2 * span)
    reflected = lo + jnp.where(folded > span, 2 * span - folded, folded)
    periodic = lo + jnp.mod(position - lo, span)
    outside = (position < lo) | (position > hi)
    # Inside the box a coordinate stays exactly where it is: the folds' arithmetic
    # would round it, and a frozen coordinate (velocity 0) would drift by an ulp or
    # so an iteration.
    out = jnp.where(
        outside,
        jnp.where(
            mode == CLIP, clipped, jnp.where(mode == REFLECT, reflected, periodic)
        ),
        position,
    )
    # A clipped or reflected coordinate loses (or turns) its velocity at the wall.
    velocity = jnp.where(outside & (mode == CLIP), 0.0, velocity)
    velocity = jnp.where(outside & (mode == REFLECT), -velocity, velocity)
    return out, velocity


def draw(key: Array, num_particles: int, bounds: Bounds) -> Array:
    """Positions ``(S, d)`` uniform in the box."""
    lo, hi = bounds.lower, bounds.upper
    return jax.random.uniform(key, (num_particles, lo.shape[-1]), minval=lo, maxval=hi)


def init(positions: Array, fitness: Array) -> SwarmState:
    """A swarm at rest at ``positions (S, d)`` with their ``fitness (S,)`` (lower is
    better): personal bests there, the best of them global, velocities zero.
    Non-finite fitness counts as ``+inf``."""
    fitness = _finite(fitness)
    best = jnp.argmin(fitness)
    return SwarmState(
        position=positions,
        velocity=jnp.zeros_like(positions),
        pbest=positions,
        pbest_fitness=fitness,
        gbest=positions[best],
        gbest_fitness=fitness[best],
        iteration=jnp.zeros((), jnp.int32),
    )


def pso_coefficients(key: Array, shape, dtype=jnp.float32) -> tuple[Array, Array]:
    """Eq. 8's ``r1, r2`` of ``shape``, independent and uniform on the multiples of
    ``2^-16`` in ``[0, 1)``: the low and high 16 bits of one 32-bit draw each. The
    result is cast to ``dtype``; float16 and bfloat16 round a few values up to 1."""
    # Threefry was most of a PSO move on the CPU (two float draws a coordinate); one
    # draw halves it, and a 2^-16 grid is far finer than anything Eq. 8 resolves.
    bits = jax.random.bits(key, shape, jnp.uint32)
    # In float32 first: 65535 overflows float16. A narrower dtype may round up to 1.
    low = ((bits & 0xFFFF).astype(jnp.float32) * 2.0**-16).astype(dtype)
    high = ((bits >> 16).astype(jnp.float32) * 2.0**-16).astype(dtype)
    return low, high


def _check_neighbours(neighbours) -> None:
    if neighbours is not None and (
        isinstance(neighbours, bool)
        or not isinstance(neighbours, int | np.integer)
        or neighbours < 1
    ):
        raise ValueError(
            f"neighbours must be None (the whole swarm) or a positive integer, got "
            f"{neighbours!r}"
        )


def neighbourhood_best(state: SwarmState, neighbours: int | None) -> Array:
    """Each particle's social attractor ``(S, d)``: the global best (``neighbours``
    None), or the best personal best among the ``neighbours`` particles on each side
    of it on the ring and itself (module docstring; ties go to the lowest offset)."""
    if neighbours is None:
        return jnp.broadcast_to(state.gbest, state.pbest.shape)
    _check_neighbours(neighbours)
    size = state.pbest.shape[0]
    offsets = np.arange(-int(neighbours), int(neighbours) + 1)
    members = jnp.asarray((np.arange(size)[:, None] + offsets) % size)  # (S, 2k + 1)
    pick = jnp.argmin(state.pbest_fitness[members], axis=1)
    return state.pbest[jnp.take_along_axis(members, pick[:, None], axis=1)[:, 0]]


def ask(
    key: Array,
    state: SwarmState,
    hp: PSOHyperparams,
    bounds: Bounds,
    direction: Array | None = None,
    neighbours: int | None = None,
) -> tuple[Array, SwarmState]:
    """Eq. 8-9 with the velocity clamp and the bounds: ``(positions (S, d), state)``.

    ``v <- clip(w v + c1 r1 (pbest - p) + c2 r2 (social - p) + c3 direction, +-v_max
    (upper - lower))``, ``p <- p + v``, then each dimension's handling (a clipped
    coordinate stops at the wall, a reflected one turns). ``social`` is ``gbest``, or
    with ``neighbours`` the ring's best (:func:`neighbourhood_best`). ``direction
    (S, d)`` is the natural-gradient term (a descent direction of the fitness); None
    is plain PSO. The returned state carries the new velocities; :func:`tell` takes
    the positions with their fitness.
    """
    p = state.position
    r1, r2 = pso_coefficients(key, p.shape, p.dtype)
    v = (
        hp.inertia * state.velocity
        + hp.c1 * r1 * (state.pbest - p)
        + hp.c2 * r2 * (neighbourhood_best(state, neighbours) - p)
    )
    if direction is not None:
        v = v + hp.c3 * direction
    limit = hp.v_max * (bounds.upper - bounds.lower)
    v = jnp.clip(v, -limit, limit)
    position, velocity = _apply_bounds(bounds, p + v, v)
    return position, state._replace(velocity=velocity)


def tell(state: SwarmState, positions: Array, fitness: Array) -> SwarmState:
    """Algorithm 1's bookkeeping for the moved ``positions (S, d)`` with ``fitness
    (S,)``: each personal best that improved, then the global best. Non-finite
    fitness counts as ``+inf``, so it never becomes a personal or global best."""
    fitness = _finite(fitness)
    better = fitness < state.pbest_fitness
    pbest = jnp.where(better[:, None], positions, state.pbest)
    pbest_fitness = jnp.where(better, fitness, state.pbest_fitness)
    best = jnp.argmin(pbest_fitness)
    improved = pbest_fitness[best] < state.gbest_fitness
    return SwarmState(
        position=positions,
        velocity=state.velocity,
        pbest=pbest,
        pbest_fitness=pbest_fitness,
        gbest=jnp.where(improved, pbest[best], state.gbest),
        gbest_fitness=jnp.where(improved, pbest_fitness[best], state.gbest_fitness),
        iteration=state.iteration + 1,
    )


def frozen(hp: PSOHyperparams, mask: Array) -> PSOHyperparams:
    """``hp`` with the dimensions where ``mask (d,)`` is 0 held still (``v_max`` 0
    there)."""
    return hp._replace(v_max=hp.v_max * mask)


class TellMetrics(NamedTuple):
    """What one :meth:`PSO.tell` saw, each ``()``: the swarm's best fitness so far,
    the generation's best finite fitness (inf if none is finite) and its mean finite
    fitness (NaN if none is), and how many personal bests improved."""

    best_fitness: Array
    generation_best: Array
    generation_mean: Array
    improved: Array


@dataclasses.dataclass(frozen=True, eq=False)
class PSO:
    """NG-PSO as a strategy object, in the manner of evosax: the static sizes and the
    box fixed at construction, the hyperparameters (:class:`PSOHyperparams`, a
    pytree: vmappable over settings) given to each call, and ``tell`` returning
    ``(state, metrics)``. Its methods are :func:`draw`, :func:`init`, :func:`ask` and
    :func:`tell`; a typical loop::

        pso = PSO(num_particles=32, bounds=Bounds.box(lower, upper))
        params = pso.default_params
        x = pso.draw(k0)
        state = pso.init(x, f(x))
        for key in keys:
            x, state = pso.ask(key, state, params)
            state, metrics = pso.tell(x, f(x), state)

    Attributes:
      num_particles: the swarm's size ``S``.
      bounds: the box and its handling per dimension, ``(d,)`` each.
      neighbours: None, every particle follows the swarm's best (the paper's); or
        ``k``, a ring of ``k`` neighbours a side (module docstring).
    """

    num_particles: int
    bounds: Bounds
    neighbours: int | None = None

    def __post_init__(self):
        if isinstance(self.num_particles, bool) or not (
            int(self.num_particles) == self.num_particles and self.num_particles >= 1
        ):
            raise ValueError(
                f"num_particles must be a positive integer, got {self.num_particles!r}"
            )
        if not isinstance(self.bounds, Bounds):
            raise ValueError("bounds must be a Bounds (Bounds.box(lower, upper))")
        _check_neighbours(self.neighbours)

    @property
    def num_dims(self) -> int:
        """The search space's dimension ``d``."""
        return int(self.bounds.lower.shape[-1])

    @property
    def default_params(self) -> PSOHyperparams:
        """Clerc's constriction, no natural-gradient term (plain PSO)."""
        return PSOHyperparams()

    def draw(self, key: Array) -> Array:
        """Positions ``(S, d)`` uniform in the box (:func:`draw`)."""
        return draw(key, self.num_particles, self.bounds)

    def init(self, positions: Array, fitness: Array) -> SwarmState:
        """A swarm at rest at ``positions (S, d)`` with their ``fitness (S,)``."""
        if positions.shape != (self.num_particles, self.num_dims):
            raise ValueError(
                f"positions must have shape (S, d) = ({self.num_particles}, "
                f"{self.num_dims}), got {positions.shape}"
            )
        return init(positions, fitness)

    def ask(
        self,
        key: Array,
        state: SwarmState,
        params: PSOHyperparams,
        direction: Array | None = None,
    ) -> tuple[Array, SwarmState]:
        """Eq. 8-9 with the clamp and the bounds (:func:`ask`): ``(positions (S, d),
        state)``; ``direction (S, d)`` is the natural-gradient term, weighed by
        ``params.c3``."""
        return ask(key, state, params, self.bounds, direction, self.neighbours)

    def tell(
        self, positions: Array, fitness: Array, state: SwarmState
    ) -> tuple[SwarmState, TellMetrics]:
        """Algorithm 1's bookkeeping (:func:`tell`), and what it saw."""
        new = tell(state, positions, fitness)
        finite = jnp.isfinite(fitness)
        count = jnp.sum(finite)
        mean = jnp.sum(jnp.where(finite, fitness, 0.0)) / count
        metrics = TellMetrics(
            best_fitness=new.gbest_fitness,
            generation_best=jnp.min(jnp.where(finite, fitness, jnp.inf)),
            generation_mean=jnp.where(count > 0, mean, jnp.nan),
            improved=jnp.sum(new.pbest_fitness < state.pbest_fitness),
        )
        return new, metrics
