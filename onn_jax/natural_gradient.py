"""Natural policy gradients for the Gaussian policy of Eq. 10: exact and sampled (eNAC).

For ``pi(u | t) = N(u; g_theta(t), sigma^2)`` and the return ``R = -sum_k (u_k -
y_k)^2`` (:mod:`onn_jax.policy`), with ``J = d g / d theta`` (``T x d``, from
``jax.jacfwd``), the episode's Fisher matrix and the gradient of the expected return are
exactly

    F = J^T J / sigma^2,        grad J(theta) = 2 J^T (y_teach - g),

so the natural gradient (REFERENCES.md section 2) is a Gauss-Newton step scaled by
``2 sigma^2``:

    g_NG = F^-1 grad J = 2 sigma^2 (J^T J)^-1 J^T (y_teach - g).              (exact)

It is solved by Cholesky on ``F + damping I`` (Tikhonov); where that factorisation fails
(``F`` singular, no damping) the minimum-norm solution by pseudo-inverse is used
instead, so no NaN leaves the solve.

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
``3 N + 1`` parameters and the ``d`` values, so ``J`` is mostly zeros; exploiting that
is left to the structured solver (see the issue's note), and d = 63 keeps the dense form
cheap. eNAC adds ``O(M T J)`` sampling and ``O(M d^2)`` for the regression.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import Array
from jax.flatten_util import ravel_pytree
from jax.typing import ArrayLike

from onn_jax.policy import episode_return


class ENACResult(NamedTuple):
    """eNAC estimate: natural gradient ``(..., d)`` and baseline ``J0`` ``(...)``."""

    natural_gradient: Array
    baseline: Array


# -- solves
# ---------------------------------------------------------------------------------


def psd_solve(matrix: Array, rhs: Array) -> Array:
    """Solve ``matrix x = rhs`` for a symmetric positive semi-definite ``(d, d)``.

    Cholesky first; if it fails (a singular matrix gives non-finite factors), the
    minimum-norm least-squares solution from the pseudo-inverse.
    """
    chol = jnp.linalg.cholesky(matrix)
    x = jax.scipy.linalg.cho_solve((chol, True), rhs)
    return jax.lax.cond(
        jnp.all(jnp.isfinite(x)),
        lambda: x,
        lambda: jnp.linalg.pinv(matrix, hermitian=True) @ rhs,
    )


def _jacobian(mean_fn, theta):
    g = mean_fn(theta)
    jac = jax.jacfwd(mean_fn)(theta)
    return g, jac.reshape(-1, theta.shape[-1])


def _exact_single(mean_fn, theta, y_teach, sigma, damping):
    g, jac = _jacobian(mean_fn, theta)
    grad = 2.0 * jac.T @ (y_teach - g).reshape(-1)
    eye = jnp.eye(theta.shape[-1], dtype=jac.dtype)
    fisher = jac.T @ jac / sigma**2 + damping * eye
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
    fisher = psi.T @ psi
    grad = psi.T @ returns
    phi = jnp.sum(psi, axis=0)
    rbar = jnp.sum(returns)
    centred = m * fisher - jnp.outer(phi, phi)
    q = (1.0 + phi @ psd_solve(centred, phi)) / m
    baseline = q * (rbar - phi @ psd_solve(fisher, grad))
    return ENACResult(psd_solve(fisher, grad - phi * baseline), baseline)


def _enac_single(mean_fn, num_episodes, key, theta, y_teach, sigma):
    g, jac = _jacobian(mean_fn, theta)
    eps = jax.random.normal(key, (num_episodes,) + g.shape, g.dtype)
    u = g + sigma * eps
    # sum_k (u_k - g_k) / sigma^2 grad g_k = J^T eps / sigma, for every episode at once.
    psi = eps.reshape(num_episodes, -1) @ jac / sigma
    returns = jax.vmap(episode_return, in_axes=(0, None))(u, y_teach)
    return enac_regression(psi, returns)


# -- validation and batching
# ----------------------------------------------------------------


def _check(mean_fn, theta, y_teach, sigma):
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


def _over_batch(fn, num_batch_dims, in_axes):
    for _ in range(num_batch_dims):
        fn = jax.vmap(fn, in_axes=in_axes)
    return fn


@functools.partial(jax.jit, static_argnums=(0,))
def _exact_jit(mean_fn, theta, y_teach, sigma, damping):
    fn = functools.partial(_exact_single, mean_fn)
    return _over_batch(fn, theta.ndim - 1, (0, None, None, None))(
        theta, y_teach, sigma, damping
    )


@functools.partial(jax.jit, static_argnums=(0, 1))
def _enac_jit(mean_fn, num_episodes, keys, theta, y_teach, sigma):
    fn = functools.partial(_enac_single, mean_fn, num_episodes)
    return _over_batch(fn, theta.ndim - 1, (0, 0, None, None))(
        keys, theta, y_teach, sigma
    )


# -- public estimators
# -------------------------------------------------------------------------


def exact_natural_gradient(
    mean_fn, theta: ArrayLike, y_teach: ArrayLike, sigma: float, damping: float = 0.0
) -> Array:
    """Exact natural gradient ``F^-1 grad J`` of the Gaussian policy (module docstring).

    Args:
      mean_fn: pure function ``theta (d,) -> mean trajectory (T,) or (T, J)``; it is a
        static argument of the compiled solve, so pass the same function object to
        avoid recompiles.
      theta: ``(d,)`` or a swarm ``(..., d)`` (vmapped, one gradient per particle).
      y_teach: teaching signal, the shape of ``mean_fn(theta)``.
      sigma: exploration standard deviation, > 0.
      damping: Tikhonov term added to ``F``, >= 0.

    Returns:
      ``2 sigma^2 (J^T J + sigma^2 damping I)^-1 J^T (y_teach - g)``, shaped like theta.
    """
    theta, y_teach, sigma = _check(mean_fn, theta, y_teach, sigma)
    if not (math.isfinite(float(damping)) and float(damping) >= 0):
        raise ValueError(f"damping must be >= 0 and finite, got {damping}")
    return _exact_jit(mean_fn, theta, y_teach, sigma, float(damping))


def enac_natural_gradient(
    key: Array,
    mean_fn,
    theta: ArrayLike,
    y_teach: ArrayLike,
    sigma: float,
    num_episodes: int,
) -> ENACResult:
    """Sampled natural gradient by episodic natural actor-critic (Algorithm 2).

    Draws ``num_episodes`` episodes ``u = g + sigma eps`` for each particle, forms
    ``psi_m`` (Eq. 13 summed) and ``R_m`` and solves the regression for
    ``[g_NG; J0]``.

    Args:
      key: PRNG key; split into one key per particle for a swarm.
      mean_fn, theta, y_teach, sigma: as :func:`exact_natural_gradient`.
      num_episodes: ``M >= d + 1`` (the regression has ``d + 1`` unknowns); static.

    Returns:
      ``ENACResult(natural_gradient (..., d), baseline (...))``.
    """
    theta, y_teach, sigma = _check(mean_fn, theta, y_teach, sigma)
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
    return _enac_jit(mean_fn, int(num_episodes), keys, theta, y_teach, sigma)


# -- optax
# ------------------------------------------------------------------------------------


def natural_gradient_preconditioner(
    mean_fn, sigma: float = 1.0, damping: float = 1e-6
) -> optax.GradientTransformation:
    """An optax transformation mapping updates ``u`` to ``F(params)^-1 u``.

    ``F = J^T J / sigma^2 + damping I`` is the Fisher matrix of the Gaussian policy
    around ``mean_fn(params)`` (any params pytree; it is ravelled for the solve).
    Composed with a gradient of the loss ``sum (g - y)^2``,
    ``optax.chain(natural_gradient_preconditioner(f, sigma), optax.scale(-lr))`` steps
    by ``lr`` times the natural gradient of the expected return.
    """
    sigma = float(sigma)
    if not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be positive and finite, got {sigma}")
    if not (math.isfinite(damping) and damping >= 0):
        raise ValueError(f"damping must be >= 0 and finite, got {damping}")

    def init_fn(params):
        del params
        return optax.EmptyState()

    def update_fn(updates, state, params=None):
        if params is None:
            raise ValueError("natural_gradient_preconditioner needs params in update")
        flat_params, unravel_params = ravel_pytree(params)
        flat_updates, unravel_updates = ravel_pytree(updates)
        _, jac = _jacobian(lambda th: mean_fn(unravel_params(th)), flat_params)
        eye = jnp.eye(flat_params.shape[0], dtype=jac.dtype)
        fisher = jac.T @ jac / sigma**2 + damping * eye
        return unravel_updates(psd_solve(fisher, flat_updates)), state

    return optax.GradientTransformation(init_fn, update_fn)


# -- ablation: natural-gradient ascent, one particle
# -----------------------------------------


class AscentResult(NamedTuple):
    """Final parameters ``(d,)`` and the RMSE before each step and after the last,
    ``(num_steps + 1,)``."""

    theta: Array
    rmse: Array


def natural_gradient_ascent(
    key: Array | None,
    mean_fn,
    theta0: ArrayLike,
    y_teach: ArrayLike,
    sigma: float,
    learning_rate: float,
    num_steps: int,
    *,
    estimator: str = "exact",
    damping: float = 0.0,
    num_episodes: int | None = None,
) -> AscentResult:
    """Natural-gradient ascent ``theta <- theta + lr g_NG``, one particle (an ablation).

    ``learning_rate = 1 / (2 sigma^2)`` makes the exact step a full Gauss-Newton step.
    ``estimator`` is ``"exact"`` (``key`` may be None) or ``"enac"`` (``key`` required,
    ``num_episodes`` episodes per step). The loop is one ``lax.scan``.
    """
    theta0, y_teach, sigma = _check(mean_fn, theta0, y_teach, sigma)
    if theta0.ndim != 1:
        raise ValueError(f"theta0 must have shape (d,), got {theta0.shape}")
    if estimator not in ("exact", "enac"):
        raise ValueError(f"estimator must be 'exact' or 'enac', got {estimator!r}")
    if estimator == "enac":
        if key is None:
            raise ValueError("estimator='enac' needs a PRNG key")
        if num_episodes is None or num_episodes < theta0.shape[0] + 1:
            raise ValueError(f"num_episodes must be >= d + 1, got {num_episodes}")
    if int(num_steps) != num_steps or num_steps < 1:
        raise ValueError(f"num_steps must be a positive integer, got {num_steps!r}")
    key = jax.random.key(0) if key is None else key
    return _ascent_jit(
        mean_fn,
        estimator,
        int(num_steps),
        num_episodes,
        key,
        theta0,
        y_teach,
        sigma,
        float(learning_rate),
        float(damping),
    )


def _rmse(mean_fn, theta, y_teach):
    return jnp.sqrt(jnp.mean((mean_fn(theta) - y_teach) ** 2))


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _ascent_jit(
    mean_fn, estimator, num_steps, num_episodes, key, theta0, y, sigma, lr, damp
):
    def body(theta, k):
        if estimator == "exact":
            step = _exact_single(mean_fn, theta, y, sigma, damp)
        else:
            step = _enac_single(
                mean_fn, num_episodes, k, theta, y, sigma
            ).natural_gradient
        return theta + lr * step, _rmse(mean_fn, theta, y)

    theta, rmse = jax.lax.scan(body, theta0, jax.random.split(key, num_steps))
    return AscentResult(theta, jnp.append(rmse, _rmse(mean_fn, theta, y)))
