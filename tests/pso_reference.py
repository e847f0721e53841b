"""The swarm step of onn_jax 0.1 (``swarm_init``, ``swarm_step``), kept verbatim as
the reference that :func:`onn_jax.pso.ask` and :func:`onn_jax.pso.tell` must reproduce
(tests/test_pso.py). The original module docstring follows.

Natural-gradient particle swarm optimisation (Eq. 8-9, Algorithm 1), minimising.

For particle i with position p_i, velocity v_i, personal best pbest_i and the swarm's
best gbest, with r1, r2 uniform in [0, 1] drawn per particle and dimension,

    v_i <- w v_i + c1 r1 (pbest_i - p_i) + c2 r2 (gbest - p_i) + c3 NG(p_i)   (Eq. 8)
    p_i <- p_i + v_i                                                        (Eq. 9)

then velocity clamping ``|v| <= v_max (upper - lower)``, bounds handling per dimension
(clip, reflect or periodic) and Algorithm 1's bookkeeping: a particle whose new fitness
is lower than its personal best replaces it, and the lowest personal best is the global
best. Non-finite fitness counts as +inf, so NaN or inf never becomes a best.
``r1`` and ``r2`` share one 32-bit draw, 16 bits each (:func:`pso_coefficients`): on
multiples of ``2^-16`` in ``[0, 1)``.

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
    v_max: float | Array = 0.2  # velocity clamp, a fraction of (upper - lower)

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


def swarm_draw(key: Array, num_particles: int, bounds: Bounds, mask=None):
    """Initial positions uniform in the box and velocities uniform in ``+-0.1 span``,
    each ``(S, d)``; ``mask (d,)`` zeroes the frozen dimensions' velocities."""
    k1, k2 = jax.random.split(key)
    lo, hi = bounds.lower, bounds.upper
    shape = (num_particles, lo.shape[-1])
    position = jax.random.uniform(k1, shape, minval=lo, maxval=hi)
    velocity = 0.1 * (hi - lo) * jax.random.uniform(k2, shape, minval=-1.0, maxval=1.0)
    if mask is not None:
        velocity = velocity * mask
    return position, velocity


def swarm_init(
    key: Array, num_particles: int, bounds: Bounds, fitness_fn, mask=None
) -> SwarmState:
    """Algorithm 1's initialisation: :func:`swarm_draw`, personal bests at the start,
    the best of them global.

    ``fitness_fn(positions (S, d)) -> (S,)``, lower is better. ``mask (d,)`` of 0/1
    freezes the dimensions with 0 (their velocity stays 0).
    """
    position, velocity = swarm_draw(key, num_particles, bounds, mask)
    return swarm_from_positions(position, velocity, fitness_fn)


def swarm_from_positions(position, velocity, fitness_fn) -> SwarmState:
    """A swarm whose personal bests are the given positions."""
    fitness = _finite(fitness_fn(position))
    best = jnp.argmin(fitness)
    return SwarmState(
        position=position,
        velocity=velocity,
        pbest=position,
        pbest_fitness=fitness,
        gbest=position[best],
        gbest_fitness=fitness[best],
        iteration=jnp.zeros((), jnp.int32),
    )


def pso_coefficients(key: Array, shape, dtype=jnp.float32) -> tuple[Array, Array]:
    """Eq. 8's ``r1, r2`` of ``shape``, independent and uniform on the multiples of
    ``2^-16`` in ``[0, 1)``: the low and high 16 bits of one 32-bit draw each. The
    result is cast to ``dtype``; float16 and bfloat16 round a few values up to 1."""
    # Threefry was most of a PSO move on the CPU (two float draws a coordinate); one
    # draw halves it, and a 2^-16 grid is far finer than anything Eq. 8 resolves.
    return coefficients_from_bits(jax.random.bits(key, shape, jnp.uint32), dtype)


def coefficients_from_bits(bits: Array, dtype=jnp.float32) -> tuple[Array, Array]:
    """:func:`pso_coefficients` from the 32-bit draw ``bits`` (uint32, any shape)."""
    # In float32 first: 65535 overflows float16. A narrower dtype may round up to 1.
    low = ((bits & 0xFFFF).astype(jnp.float32) * 2.0**-16).astype(dtype)
    high = ((bits >> 16).astype(jnp.float32) * 2.0**-16).astype(dtype)
    return low, high


def velocity_update(
    hp: PSOHyperparams, r1, r2, position, velocity, pbest, gbest, ng, span
):
    """Eq. 8 and the velocity clamp, elementwise with broadcasting: ``w v + c1 r1
    (pbest - p) + c2 r2 (gbest - p) + c3 NG`` clipped to ``+-v_max span``, ``span``
    the box's width. ``ng`` is None for plain PSO. Shared by :func:`swarm_move` and
    the fused swarm kernel of :mod:`onn_jax.fused`, which calls it on one
    coordinate's vector of particles."""
    v = (
        hp.inertia * velocity
        + hp.c1 * r1 * (pbest - position)
        + hp.c2 * r2 * (gbest - position)
    )
    if ng is not None:
        v = v + hp.c3 * ng
    return jnp.clip(v, -hp.v_max * span, hp.v_max * span)


def swarm_move(
    key: Array,
    state: SwarmState,
    hp: PSOHyperparams,
    bounds: Bounds,
    ng_fn=None,
    mask=None,
) -> tuple[Array, Array]:
    """Eq. 8-9 with clamping and bounds: the new positions and velocities ``(S, d)``.

    The first half of :func:`swarm_step` (an ``ask``); :func:`swarm_tell` is the
    second. Split so that a fitness which needs several swarms' new positions at once
    (one network simulated from every joint's particle) can sit between them.
    """
    r1, r2 = pso_coefficients(key, state.position.shape, state.position.dtype)
    p = state.position
    ng = None if ng_fn is None else ng_fn(p)
    span = bounds.upper - bounds.lower
    v = velocity_update(
        hp, r1, r2, p, state.velocity, state.pbest, state.gbest, ng, span
    )
    if mask is not None:
        v = v * mask
    return _apply_bounds(bounds, p + v, v)


def swarm_tell(
    state: SwarmState, position: Array, velocity: Array, fitness: Array
) -> SwarmState:
    """Algorithm 1's bookkeeping for moved particles with fitness ``(S,)``.

    Non-finite fitness counts as ``+inf``, so it never becomes a personal or global
    best.
    """
    fitness = _finite(fitness)
    better = fitness < state.pbest_fitness
    pbest = jnp.where(better[:, None], position, state.pbest)
    pbest_fitness = jnp.where(better, fitness, state.pbest_fitness)
    best = jnp.argmin(pbest_fitness)
    improved = pbest_fitness[best] < state.gbest_fitness
    return SwarmState(
        position=position,
        velocity=velocity,
        pbest=pbest,
        pbest_fitness=pbest_fitness,
        gbest=jnp.where(improved, pbest[best], state.gbest),
        gbest_fitness=jnp.where(improved, pbest_fitness[best], state.gbest_fitness),
        iteration=state.iteration + 1,
    )


def swarm_step(
    key: Array,
    state: SwarmState,
    hp: PSOHyperparams,
    bounds: Bounds,
    fitness_fn,
    ng_fn=None,
    mask=None,
) -> SwarmState:
    """One iteration of Algorithm 1 (Eq. 8-9 with clamping, bounds and bookkeeping).

    ``fitness_fn(positions (S, d)) -> (S,)``, lower is better. ``ng_fn(positions (S,
    d)) -> (S, d)`` gives the natural-gradient term (ascent of the return, descent of
    the fitness); None skips it (plain PSO). ``mask (d,)`` freezes dimensions with 0:
    a training stage moves only its own parameters.
    """
    p, v = swarm_move(key, state, hp, bounds, ng_fn, mask)
    return swarm_tell(state, p, v, fitness_fn(p))
