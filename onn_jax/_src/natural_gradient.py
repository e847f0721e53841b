"""Natural policy gradients for the Gaussian policy of Eq. 10: exact and sampled (eNAC).

For ``pi(u | t) = N(u; g_theta(t), sigma^2)`` and the return ``R = -sum_k (u_k -
y_k)^2`` (:mod:`policy`), with ``J = d g / d theta`` (``T x d``, from
``jax.jacfwd``), the episode's Fisher matrix and the gradient of the expected return are
exactly

    F = J^T J / sigma^2,        grad J(theta) = 2 J^T (y_teach - g),

so the natural gradient (docs/natural-gradient.md) is a Gauss-Newton step scaled by
``2 sigma^2``:

    g_NG = F^-1 grad J = 2 sigma^2 (J^T J)^-1 J^T (y_teach - g).              (exact)

It is solved by Cholesky on ``F + damping I`` (Tikhonov). Where ``F`` is singular and
undamped, the factorisation drops the dependent columns (:func:`psd_solve`) and gives
an exact basic solution, so no NaN leaves the solve.

Episodic natural actor-critic (Algorithm 2; Peters & Schaal 2008). Sample M episodes
``u_m = g + sigma eps_m``, form ``psi_m = sum_k grad log pi(u_mk | t_k) = J^T eps_m /
sigma`` (Eq. 13) and ``R_m``, and regress

    R_m ~ psi_m^T g_NG + J0,        [g_NG; J0] = lstsq([psi, 1], R)   (M >= d + 1).

The same solution in closed form, with sums over episodes ``F = sum psi psi^T``,
``g = sum psi R``, ``phi = sum psi``, ``rbar = sum R``:

    Q    = (1/M) (1 + phi^T (M F - phi phi^T)^-1 phi)
    b    = Q (rbar - phi^T F^-1 g)
    g_NG = F^-1 (g - phi b).

The printed Q line of Algorithm 2, ``(1 + phi^T (F phi phi^T)^-1 phi)``, inverts a
rank-one matrix and cannot be computed; the line above is the corrected one (the b and
g_NG lines are as printed). The sampled estimate converges to the exact one at about
``1/sqrt(M)``.

Costs (per particle, T steps, J joints, d parameters): the Jacobian takes d forward-mode
passes over the T J outputs (``O(d T J N)``), ``J^T J`` costs ``O(T J d^2)`` and the
Cholesky ``O(d^3)``. The biped's open-loop outputs of joint j depend only on joint j's
``3 N + 1`` parameters and the ``d`` of the edge into it, so ``J`` is mostly zeros:
:func:`network_natural_gradient` solves one small block per joint instead. The
matrix-free ``solver="cg"`` needs only Fisher-vector products (a jvp and a vjp each),
for large d. eNAC adds ``O(M T J)`` sampling and ``O(M d^2)`` for the regression.

Every product of these sums and solves is asked for in full float32
(``precision=HIGHEST``). JAX's default lets a recent NVIDIA GPU run float32 dot
products on TF32 tensor cores, with 10 bits of mantissa, and the Gauss-Newton matrix
of a joint is nearly singular: at TF32 the two paths of the exact estimator (this
module's and the fused kernel's, which sums in float32) parted completely.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from onn_jax._src.dynamics import time_grid
from onn_jax._src.linalg import matmul as _mm
from onn_jax._src.linalg import psd_solve
from onn_jax._src.network import (
    NetworkSpec,
    closed_form_unbatched,
    flat_to_joints,
    joint_output,
    joints_to_flat,
    unravel_params,
)
from onn_jax._src.policy import episode_return

__all__ = [
    "ENACResult",
    "check_damping",
    "check_policy_inputs",
    "enac_closed_form",
    "enac_estimate",
    "enac_natural_gradient",
    "enac_regression",
    "exact_natural_gradient",
    "is_shallow",
    "joint_enac_direction",
    "joint_exact_direction",
    "joint_natural_gradient",
    "mean_and_jacobian",
    "network_natural_gradient",
    "psd_solve",  # from linalg, where it now lives
    "sampled_steps",
    "stratified_steps",
]


class ENACResult(NamedTuple):
    """eNAC estimate: natural gradient ``(..., d)`` and baseline ``J0`` ``(...)``."""

    natural_gradient: Array
    baseline: Array


def mean_and_jacobian(mean_fn, theta):
    """``g = mean_fn(theta)`` and its Jacobian ``(size of g, d)`` by ``jax.jacfwd``."""
    g = mean_fn(theta)
    jac = jax.jacfwd(mean_fn)(theta)
    return g, jac.reshape(-1, theta.shape[-1])


def _exact_single(mean_fn, theta, y_teach, sigma, damping):
    g, jac = mean_and_jacobian(mean_fn, theta)
    grad = 2.0 * _mm(jac.T, (y_teach - g).reshape(-1))
    eye = jnp.eye(theta.shape[-1], dtype=jac.dtype)
    fisher = _mm(jac.T, jac) / sigma**2 + damping * eye
    return psd_solve(fisher, grad)


def enac_regression(psi: ArrayLike, returns: ArrayLike) -> ENACResult:
    """Least squares ``R ~ [psi, 1] [g_NG; J0]``; ``psi: (M, d)``, ``returns: (M,)``."""
    psi, returns = jnp.asarray(psi), jnp.asarray(returns)
    design = jnp.concatenate([psi, jnp.ones_like(psi[:, :1])], axis=1)
    sol = jnp.linalg.lstsq(design, returns)[0]
    return ENACResult(sol[:-1], sol[-1])


def enac_closed_form(psi: ArrayLike, returns: ArrayLike) -> ENACResult:
    """Algorithm 2 with the corrected Q (module docstring); equals the regression."""
    psi, returns = jnp.asarray(psi), jnp.asarray(returns)
    m = psi.shape[0]
    fisher = _mm(psi.T, psi)
    grad = _mm(psi.T, returns)
    phi = jnp.sum(psi, axis=0)
    rbar = jnp.sum(returns)
    centred = m * fisher - jnp.outer(phi, phi)
    q = (1.0 + _mm(phi, psd_solve(centred, phi))) / m
    baseline = q * (rbar - _mm(phi, psd_solve(fisher, grad)))
    return ENACResult(psd_solve(fisher, grad - phi * baseline), baseline)


def enac_estimate(mean_fn, num_episodes, key, theta, y_teach, sigma) -> ENACResult:
    """One particle's eNAC estimate (Algorithm 2) from ``num_episodes`` episodes
    ``u = g + sigma eps`` around ``g = mean_fn(theta)``; unchecked, for use under jit
    (:func:`enac_natural_gradient` is the checked, batched entry point)."""
    g, jac = mean_and_jacobian(mean_fn, theta)
    eps = jax.random.normal(key, (num_episodes,) + g.shape, g.dtype)
    u = g + sigma * eps
    # sum_k (u_k - g_k) / sigma^2 grad g_k = J^T eps / sigma, for every episode at once.
    psi = _mm(eps.reshape(num_episodes, -1), jac) / sigma
    returns = jax.vmap(episode_return, in_axes=(0, None))(u, y_teach)
    return enac_regression(psi, returns)


# -- validation and batching


def check_policy_inputs(mean_fn, theta, y_teach, sigma):
    if not callable(mean_fn):
        raise TypeError(f"mean_fn must be callable, got {type(mean_fn).__name__}")
    theta = jnp.asarray(theta)
    if theta.ndim < 1 or not jnp.issubdtype(theta.dtype, jnp.floating):
        raise ValueError(
            f"theta must be a float vector (d,) or a batch (..., d), got {theta.shape} "
            f"{theta.dtype}"
        )
    sigma_value = float(sigma)
    if not (math.isfinite(sigma_value) and sigma_value > 0):
        raise ValueError(f"sigma must be positive and finite, got {sigma}")
    one = jax.ShapeDtypeStruct(theta.shape[-1:], theta.dtype)
    mean_shape = jax.eval_shape(mean_fn, one).shape
    if len(mean_shape) not in (1, 2):
        raise ValueError(
            f"mean_fn(theta) must have shape (T,) or (T, J), got {mean_shape}"
        )
    y_teach = jnp.asarray(y_teach, theta.dtype)
    if y_teach.shape != mean_shape:
        raise ValueError(
            f"y_teach must have the shape of mean_fn(theta), {mean_shape}; got "
            f"{y_teach.shape}"
        )
    for name, value in (("theta", theta), ("y_teach", y_teach)):
        if not isinstance(value, jax.core.Tracer) and not np.all(np.isfinite(value)):
            raise ValueError(f"{name} contains NaN or inf")
    return theta, y_teach, sigma_value


def _per_particle(fn, theta, batch_size, *args):
    """``fn(theta_i, *args_i)`` for every particle of ``theta (..., d)``.

    ``args`` are ``(value, batched)`` pairs. With ``batch_size`` the batch is flattened
    and walked by ``lax.map`` in chunks of that many particles (vmapped inside a chunk),
    which bounds the memory of per-particle Jacobians; otherwise one vmap.
    """
    batch = theta.shape[:-1]
    if not batch:
        return fn(theta, *(value for value, _ in args))
    size = math.prod(batch)
    flat = [theta.reshape(size, -1)]
    flat += [
        value.reshape((size,) + value.shape[len(batch) :]) for value, b in args if b
    ]

    def one(xs):
        it = iter(xs[1:])
        return fn(xs[0], *(next(it) if b else value for value, b in args))

    if batch_size is None or batch_size >= size:
        out = jax.vmap(one)(flat)
    else:
        out = jax.lax.map(one, flat, batch_size=batch_size)
    return jax.tree.map(lambda x: x.reshape(batch + x.shape[1:]), out)


def _cg_single(mean_fn, theta, y_teach, sigma, damping, tol, maxiter):
    """Matrix-free CG on ``(J^T J / sigma^2 + damping I) x = 2 J^T r`` by jvp/vjp."""
    g, jvp = jax.linearize(mean_fn, theta)
    vjp = jax.linear_transpose(jvp, theta)

    def fisher_vp(v):
        return vjp(jvp(v))[0] / sigma**2 + damping * v

    rhs = 2.0 * vjp(y_teach - g)[0]
    return jax.scipy.sparse.linalg.cg(fisher_vp, rhs, tol=tol, maxiter=maxiter)[0]


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _exact_jit(mean_fn, solver, batch_size, cg_maxiter, theta, y_teach, sigma, damping):
    if solver == "cholesky":
        fn = functools.partial(_exact_single, mean_fn)
    else:

        def fn(th, y, s, lam):
            return _cg_single(mean_fn, th, y, s, lam, 1e-6, cg_maxiter)

    return _per_particle(
        fn, theta, batch_size, (y_teach, False), (sigma, False), (damping, False)
    )


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _enac_jit(mean_fn, num_episodes, batch_size, keys, theta, y_teach, sigma):
    def fn(th, k, y, s):
        return enac_estimate(mean_fn, num_episodes, k, th, y, s)

    return _per_particle(
        fn, theta, batch_size, (keys, True), (y_teach, False), (sigma, False)
    )


def _check_batch_size(batch_size):
    if batch_size is not None and (
        isinstance(batch_size, bool) or int(batch_size) != batch_size or batch_size < 1
    ):
        raise ValueError(
            f"batch_size must be a positive integer or None, got {batch_size!r}"
        )
    return None if batch_size is None else int(batch_size)


def check_damping(damping):
    if not (math.isfinite(float(damping)) and float(damping) >= 0):
        raise ValueError(f"damping must be >= 0 and finite, got {damping}")
    return float(damping)


# -- public estimators


def exact_natural_gradient(
    mean_fn,
    theta: ArrayLike,
    y_teach: ArrayLike,
    sigma: float,
    damping: float = 0.0,
    *,
    solver: str = "cholesky",
    batch_size: int | None = None,
    cg_maxiter: int | None = None,
) -> Array:
    """Exact natural gradient ``F^-1 grad J`` of the Gaussian policy (module docstring).

    Args:
      mean_fn: pure function ``theta (d,) -> mean trajectory (T,) or (T, J)``; it is a
        static argument of the compiled solve, so pass the same function object to
        avoid recompiles.
      theta: ``(d,)`` or a swarm ``(..., d)`` (one gradient per particle).
      y_teach: teaching signal, the shape of ``mean_fn(theta)``.
      sigma: exploration standard deviation, > 0.
      damping: Tikhonov term added to ``F``, >= 0.
      solver: ``"cholesky"`` forms ``J`` by ``jax.jacfwd`` (``O(T J d)`` memory, best
        for small d); ``"cg"`` is matrix-free conjugate gradients on Fisher-vector
        products by jvp/vjp (``O(T J + d)`` memory, for large d; needs damping > 0
        unless ``J`` has full column rank).
      batch_size: particles per chunk for a swarm (``lax.map``); None vmaps the whole
        swarm at once.
      cg_maxiter: iteration cap of ``"cg"`` (default: JAX's, ``10 d``).

    Returns:
      ``2 sigma^2 (J^T J + sigma^2 damping I)^-1 J^T (y_teach - g)``, shaped like theta.
    """
    theta, y_teach, sigma = check_policy_inputs(mean_fn, theta, y_teach, sigma)
    damping = check_damping(damping)
    if solver not in ("cholesky", "cg"):
        raise ValueError(f"solver must be 'cholesky' or 'cg', got {solver!r}")
    batch_size = _check_batch_size(batch_size)
    return _exact_jit(
        mean_fn, solver, batch_size, cg_maxiter, theta, y_teach, sigma, damping
    )


def enac_natural_gradient(
    key: Array,
    mean_fn,
    theta: ArrayLike,
    y_teach: ArrayLike,
    sigma: float,
    num_episodes: int,
    *,
    batch_size: int | None = None,
) -> ENACResult:
    """Sampled natural gradient by episodic natural actor-critic (Algorithm 2).

    Draws ``num_episodes`` episodes ``u = g + sigma eps`` for each particle, forms
    ``psi_m`` (Eq. 13 summed) and ``R_m`` and solves the regression for
    ``[g_NG; J0]``.

    Args:
      key: PRNG key; split into one key per particle for a swarm.
      mean_fn, theta, y_teach, sigma: as :func:`exact_natural_gradient`.
      num_episodes: ``M >= d + 1`` (the regression has ``d + 1`` unknowns); static.
      batch_size: particles per chunk for a swarm; each particle holds ``M T J``
        samples, so large swarms need chunks.

    Returns:
      ``ENACResult(natural_gradient (..., d), baseline (...))``.
    """
    theta, y_teach, sigma = check_policy_inputs(mean_fn, theta, y_teach, sigma)
    d = theta.shape[-1]
    if isinstance(num_episodes, bool) or int(num_episodes) != num_episodes:
        raise ValueError(f"num_episodes must be an integer, got {num_episodes!r}")
    if num_episodes < d + 1:
        raise ValueError(
            f"num_episodes must be >= d + 1 = {d + 1} for the eNAC regression, got "
            f"{num_episodes}"
        )
    batch = theta.shape[:-1]
    keys = jax.random.split(key, math.prod(batch)).reshape(batch) if batch else key
    batch_size = _check_batch_size(batch_size)
    return _enac_jit(
        mean_fn, int(num_episodes), batch_size, keys, theta, y_teach, sigma
    )


# -- the oscillatory network, exploiting its structure


def joint_natural_gradient(spec, z, y_j, t, sigma, damping, active, weight=1.0):
    """Exact natural gradient of one joint's output in its own coordinates.

    ``z = [w_0, v1_0, v2_0, ..., bias, D]`` (``3 N + 2``) with ``D`` the joint's phase
    shift (the ``d`` of its incoming edge), ``y_j (T,)``, ``t (T,)``. Coordinates with
    ``active`` 0 are held fixed: their Jacobian columns are dropped and their entries
    of the result are 0. ``weight`` multiplies both sums over time, ``F = weight J^T
    J / sigma^2 + damping I`` and ``grad = 2 weight J^T (y - g)``: with ``t`` a sample
    of K of an episode's T steps, ``weight = T / K`` makes them estimates of the whole
    episode's sums, so that ``damping`` keeps its meaning (:func:`stratified_steps`).
    """

    def f(zz):
        return joint_output(spec, zz, t)

    g = f(z)
    jac = jax.jacfwd(f)(z) * active
    gram = weight * _mm(jac.T, jac) / sigma**2
    # Inactive coordinates get a unit diagonal so that the block stays solvable.
    fisher = gram + jnp.diag(damping * active + (1.0 - active))
    return psd_solve(fisher, 2.0 * weight * _mm(jac.T, y_j - g))


def sampled_steps(key, t, y_j, fisher_samples):
    """``(t, y_j, weight)`` at ``fisher_samples`` stratified steps drawn with ``key``
    (:func:`stratified_steps`), ``weight = T / K``; all steps and weight 1 for None."""
    if fisher_samples is None:
        return t, y_j, 1.0
    steps = stratified_steps(key, t.shape[0], fisher_samples)
    return t[steps], y_j[steps], t.shape[0] / fisher_samples


def joint_exact_direction(spec, t, y_j, sigma, damping, active, fisher_samples=None):
    """The exact estimator as a swarm direction, ``direction(key, positions (S, 3 N +
    2)) -> (S, 3 N + 2)``: :func:`joint_natural_gradient` of every particle of one
    joint, against ``y_j (T,)`` at ``t (T,)``. With ``fisher_samples = K`` the
    Jacobian, Fisher and gradient are formed at K stratified steps drawn with
    ``key`` (:func:`stratified_steps`, sums scaled by ``T / K``); otherwise the key is
    unused."""

    def direction(key, positions):
        tt, yy, weight = sampled_steps(key, t, y_j, fisher_samples)

        def one(z):
            return joint_natural_gradient(
                spec, z, yy, tt, sigma, damping, active, weight
            )

        return jax.vmap(one)(positions)

    return direction


def joint_enac_direction(spec, t, y_j, sigma, num_episodes, active):
    """The sampled eNAC estimator (Algorithm 2) as a swarm direction,
    ``direction(key, positions (S, 3 N + 2)) -> (S, 3 N + 2)``: ``num_episodes``
    episodes a particle, the frozen coordinates (``active`` 0) held at the particle's
    values and their entries 0."""

    def direction(key, positions):
        def one(k, z):
            def mean(zz):
                return joint_output(spec, jnp.where(active > 0, zz, z), t)

            est = enac_estimate(mean, num_episodes, k, z, y_j, sigma)
            return est.natural_gradient * active

        keys = jax.random.split(key, positions.shape[0])
        return jax.vmap(one)(keys, positions)

    return direction


def stratified_steps(key: Array, num_steps: int, num_samples: int) -> Array:
    """``num_samples`` step indices ``(K,)`` of ``range(num_steps)``, one drawn
    uniformly from each of K equal strata (sorted, distinct).

    The sampled-time Gauss-Newton estimate uses them: ``J_K^T J_K T / K`` and ``J_K^T
    r_K T / K`` are unbiased for the episode's ``J^T J`` and ``J^T r``, and with one
    sample a stratum every part of the gait cycle is represented, so that the K-row
    Fisher block stays well conditioned (K >= 3 N + 2 rows for its rank). With ``K =
    T`` it returns every step and the estimate is the exact one.
    """
    if not 1 <= num_samples <= num_steps:
        raise ValueError(
            f"num_samples must be in [1, num_steps = {num_steps}], got {num_samples}"
        )
    edges = (np.arange(num_samples + 1) * num_steps) // num_samples
    lo, width = jnp.asarray(edges[:-1]), jnp.asarray(np.diff(edges))
    u = jax.random.uniform(key, (num_samples,))
    return lo + jnp.minimum((u * width).astype(jnp.int32), width - 1)


def is_shallow(spec) -> bool:
    """No inter-joint leader follows another joint: then each d touches one joint."""
    followers = {j for _, j in spec.inter_edges}
    return all(i not in followers for i, _ in spec.inter_edges)


def _structured_single(spec, theta, y_teach, t, sigma, damping):
    # Each joint's block in joint coordinates (D_j = d of the edge into j), its
    # natural gradient there, and back: the layouts' one linear map both ways.
    b = 3 * spec.neurons_per_joint + 1
    has_edge = jnp.asarray(np.asarray(spec.incoming_edge()) >= 0)

    def per_joint(z, y_j, has):
        active = jnp.where(has, 1.0, jnp.arange(b + 1) < b).astype(theta.dtype)
        return joint_natural_gradient(spec, z, y_j, t, sigma, damping, active)

    z = flat_to_joints(spec, theta)
    return joints_to_flat(spec, jax.vmap(per_joint)(z, y_teach.T, has_edge))


@functools.partial(jax.jit, static_argnums=(0, 1))
def _network_ng_jit(spec, batch_size, theta, y_teach, t, sigma, damping):
    if is_shallow(spec):
        fn = functools.partial(_structured_single, spec)
    else:

        def fn(th, y, tt, s, lam):
            def mean(th_):
                return closed_form_unbatched(spec, unravel_params(spec, th_), tt)

            return _exact_single(mean, th, y, s, lam)

    return _per_particle(
        fn,
        theta,
        batch_size,
        (y_teach, False),
        (t, False),
        (sigma, False),
        (damping, False),
    )


def network_natural_gradient(
    spec: NetworkSpec,
    theta: ArrayLike,
    y_teach: ArrayLike,
    sigma: float,
    damping: float = 0.0,
    *,
    t: ArrayLike | None = None,
    batch_size: int | None = None,
) -> Array:
    """Exact natural gradient for an open-loop network's Eq. 11 outputs, by structure.

    The mean is :func:`onn_jax.closed_form` of the flat parameters
    (:func:`onn_jax.ravel_params` layout). Joint j's outputs depend only on its own
    ``3 N + 1`` parameters and on the ``d`` of the edge into it, so when no joint
    leader itself follows another joint (the biped presets), ``F`` is block-diagonal
    with one ``(3 N + 2)``-sized block per joint: each block's Jacobian is a
    ``jax.jacfwd`` with ``3 N + 2`` tangents over ``T`` steps of ``N`` neurons, and the
    solve is a Cholesky of that block. Cost per particle ``O(J T (3N + 2)^2)``, against
    ``O(T J d^2)`` for the dense solve (d = 63 for the biped: about 6 times less
    Jacobian work and memory, and about 30 times less Fisher algebra). Deeper graphs use
    the dense solve. Matches :func:`exact_natural_gradient` on the same mean.

    Args:
      spec: the network.
      theta: flat parameters ``(..., P)``, ``P = spec.num_params``.
      y_teach: teaching signal ``(T, J)``.
      sigma, damping: as :func:`exact_natural_gradient`.
      t: sample times ``(T,)``; default ``time_grid(spec, T)``.
      batch_size: particles per chunk for a swarm (``lax.map``).

    Returns:
      ``(..., P)``.
    """
    theta = jnp.asarray(theta)
    if theta.ndim < 1 or theta.shape[-1] != spec.num_params:
        raise ValueError(
            f"theta must have shape (..., {spec.num_params}) for this spec, got "
            f"{theta.shape}"
        )
    y_teach = jnp.asarray(y_teach, theta.dtype)
    if y_teach.ndim != 2 or y_teach.shape[1] != spec.num_joints:
        raise ValueError(
            f"y_teach must have shape (T, {spec.num_joints}), got {y_teach.shape}"
        )
    t = time_grid(spec, y_teach.shape[0], theta.dtype) if t is None else jnp.asarray(t)
    if t.shape != (y_teach.shape[0],):
        raise ValueError(f"t must have shape ({y_teach.shape[0]},), got {t.shape}")

    def mean_shape_check(th):
        return closed_form_unbatched(spec, unravel_params(spec, th), t)

    check_policy_inputs(mean_shape_check, theta, y_teach, sigma)
    return _network_ng_jit(
        spec,
        _check_batch_size(batch_size),
        theta,
        y_teach,
        t.astype(theta.dtype),
        float(sigma),
        check_damping(damping),
    )
