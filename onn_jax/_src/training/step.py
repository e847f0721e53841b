"""One NG-PSO iteration of every joint's swarm (Eq. 8-9 with Algorithm 1's bookkeeping).

Each joint's swarm (:mod:`onn_jax.pso`) is asked for its moved positions with the
natural-gradient term of Eq. 8 as its direction, all joints are scored together, and
each swarm is told its fitness:

    v <- w v + c1 r1 (pbest - p) + c2 r2 (gbest - p) + c3 NG(p),   p <- p + v

The fitness of joint j's particle is the RMSE of its output against the joint's
trajectory: Eq. 11 in closed form (laid out for the backend, :mod:`backend`),
or Eq. 1-3 simulated, with particle i of every joint's swarm together network i.
``NG`` is the exact per-joint natural gradient (XLA or the fused Pallas kernel), the
sampled eNAC estimate, or none, given to the swarm as the Gauss-Newton step
``x = NG / (2 sigma^2)`` (so ``c3`` counts steps, in the swarm as in ``train``), each
particle's shrunk to a trust region, ``|x| <= trust_region (upper - lower)`` in every
coordinate.
A stage's frozen coordinates get ``v_max = 0`` (:func:`onn_jax.pso.frozen`).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import Array

from onn_jax._src import backend, pso
from onn_jax._src import natural_gradient as ng
from onn_jax._src.dynamics import simulated_rmse
from onn_jax._src.fitness import (
    closed_form_fitness,
    rmse,
    time_blocked_mean_square,
)
from onn_jax._src.fused import joint_natural_gradient_fused, simulate_fitness_fused
from onn_jax._src.network import (
    NetworkSpec,
    joint_layout,
    joint_output,
    joints_to_params,
)
from onn_jax._src.training.config import Settings
from onn_jax._src.training.problem import Problem


def swarm_fitness(spec: NetworkSpec, settings: Settings, problem: Problem, positions):
    """Every joint's fitness ``(J, S)`` for positions ``(J, S, 3 N + 2)``: the RMSE of
    Eq. 11 (closed form) or of Eq. 1-3 (simulated)."""
    t, y, has_edge = problem.t, problem.y, problem.has_edge
    lay = joint_layout(spec)
    if settings.fitness == "closed_form" and not backend.particles_minor():
        # Time minor, (J, S, T): XLA's CPU backend vectorises along it.
        def particle(y_j, has, z):
            out = joint_output(spec, z, t, shift=z[lay.d] * has)
            return rmse(out - y_j)

        def joint(y_j, has, p):
            return jax.vmap(functools.partial(particle, y_j, has))(p)

        return jax.vmap(joint)(y.T, has_edge, positions)
    if settings.fitness == "closed_form":
        # Time major, (T, J, S): the particles on the GPU's minor, fastest axis.
        shift = positions[..., lay.d] * has_edge[:, None]

        def err(t_b, y_b):  # (B, J, S)
            out = joint_output(spec, positions, t_b[:, None, None], shift=shift)
            return out - y_b[:, :, None]

        # No barrier: fused with its square root this fitness compiles quickly, and a
        # barrier would cost a kernel launch an iteration.
        return jnp.sqrt(time_blocked_mean_square(err, t, y, barrier=False))
    # Particle i of every joint's swarm make network i; simulate all S networks.
    params = jax.vmap(functools.partial(joints_to_params, spec), in_axes=1)(positions)
    if settings.fitness == "fused":
        return simulate_fitness_fused(spec, params, y).T  # (J, S)
    # The squared error is summed inside the scan: no (S, T, J) trajectory is stored.
    fn = functools.partial(simulated_rmse, spec, t.shape[0])
    return jax.vmap(fn, in_axes=(0, None, None))(params, None, y).T  # (J, S)


def direction(spec, settings: Settings, t, y_j, active, has, span, key, positions):
    """The natural-gradient term of Eq. 8 for one joint's swarm ``positions (S, 3 N +
    2)``, ``(S, 3 N + 2)``: the estimator's Gauss-Newton step ``F^-1 grad J / (2
    sigma^2)`` for each particle, shrunk to the trust region. ``active`` is the
    stage's mask."""
    d = joint_layout(spec).d
    # A root joint's d coordinate is inert in the fitness: zero it here too.
    positions = positions.at[:, d].multiply(has)
    if settings.estimator == "exact" and settings.ng_kernel == "fused":
        tt, yy, weight = ng.sampled_steps(key, t, y_j, settings.fisher_samples)
        step = joint_natural_gradient_fused(
            spec, positions, yy, tt, settings.sigma, settings.damping, active, weight
        )
    elif settings.estimator == "exact":
        estimate = ng.joint_exact_direction(
            spec, t, y_j, settings.sigma, settings.damping, active,
            settings.fisher_samples,
        )  # fmt: skip
        step = estimate(key, positions)
    else:
        estimate = ng.joint_enac_direction(
            spec, t, y_j, settings.sigma, settings.num_episodes, active
        )
        step = estimate(key, positions)
    # F^-1 grad J = 2 sigma^2 x: divided out, the direction is the Gauss-Newton step
    # x itself, so that c3 = 1 adds one step to the velocity whatever sigma is.
    step = step / (2 * settings.sigma**2)
    if settings.trust_region is None:
        return step
    # A Gauss-Newton step far from a minimum can be enormous: shrink each particle's
    # step so that no coordinate moves more than trust_region of its box.
    scale = settings.trust_region / (jnp.max(jnp.abs(step) / span, -1) + 1e-30)
    return step * jnp.minimum(1.0, scale)[:, None]


def iteration_keys(num_joints: int, keys: Array) -> Array:
    """The keys of :func:`iteration` for the iteration keys ``keys (L,)``: ``(L, J,
    2)``, each joint's PSO and natural-gradient keys. Derived for a whole chunk at
    once, before its scan: inside, each split was a few small kernels an iteration."""

    def one(k):
        return jax.vmap(jax.random.split)(jax.random.split(k, num_joints))

    return jax.vmap(one)(keys)


def iteration(spec, settings: Settings, hp, problem: Problem, mask, states, keys):
    """One NG-PSO iteration of every joint's swarm: ``states`` (a
    :class:`onn_jax.pso.SwarmState` with a leading joint axis) moved under the stage
    ``mask (J, 3 N + 2)`` with the keys ``(J, 2)`` of :func:`iteration_keys`."""

    def ask(k, state, bnd, y_j, m, has):
        step = None
        if settings.estimator != "none":
            span = bnd.upper - bnd.lower
            step = direction(
                spec, settings, problem.t, y_j, m, has, span, k[1], state.position
            )
        return pso.ask(k[0], state, pso.frozen(hp, m), bnd, step)

    positions, moved = jax.vmap(ask)(
        keys, states, problem.bounds, problem.y.T, mask, problem.has_edge
    )
    fitness = swarm_fitness(spec, settings, problem, positions)
    return jax.vmap(pso.tell)(moved, positions, fitness)


def init_swarms(key, spec, settings: Settings, problem: Problem):
    """Every joint's swarm of ``settings.num_particles`` drawn uniformly in its box,
    particle 0 at ``problem.start`` where that is not NaN, scored, at rest."""
    keys = jax.random.split(key, spec.num_joints)
    draw = functools.partial(pso.draw, num_particles=settings.num_particles)
    position = jax.vmap(lambda k, b: draw(k, bounds=b))(keys, problem.bounds)
    start = problem.start.astype(position.dtype)
    first = jnp.where(jnp.isnan(start), position[:, 0], start)
    position = position.at[:, 0].set(first)
    fitness = swarm_fitness(spec, settings, problem, position)
    return jax.vmap(pso.init)(position, fitness)


def final_fit(spec, settings: Settings, problem: Problem, gbest):
    """The network of the joints' best positions ``gbest (J, 3 N + 2)`` and its
    per-joint RMSE ``(J,)``, simulated (Eq. 1-3) or closed form (Eq. 11)."""
    params = joints_to_params(spec, gbest)
    if settings.simulated:
        return params, simulated_rmse(spec, problem.t.shape[0], params, None, problem.y)
    return params, closed_form_fitness(spec, params, problem.t, problem.y)
