"""Natural-gradient steps on any mean trajectory: an optax transform and an ascent.

:func:`natural_gradient_preconditioner` maps an update ``u`` to ``F(params)^-1 u``
with the Gaussian policy's Fisher matrix ``F = J^T J / sigma^2 + damping I`` around
``mean_fn(params)`` (:mod:`onn_jax.natural_gradient`). The gradient of the loss
``sum (g - y)^2`` is ``2 J^T (g - y) = -grad J``, so the preconditioned gradient is
``-g_NG`` and ``optax.chain(natural_gradient_preconditioner(f, sigma),
optax.scale(-lr))`` steps by ``+lr g_NG``:

    theta <- theta + lr F^-1 grad J(theta)                          (NG ascent)

:func:`natural_gradient_ascent`, the one-particle ablation of the comparisons, runs
that chain for the exact estimator and the same step from eNAC for the sampled one.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax import Array
from jax.flatten_util import ravel_pytree
from jax.typing import ArrayLike

from onn_jax._src.fitness import rmse
from onn_jax._src.linalg import matmul, psd_solve
from onn_jax._src.natural_gradient import (
    check_damping,
    check_policy_inputs,
    enac_estimate,
    mean_and_jacobian,
)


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
    return _preconditioner(mean_fn, sigma, damping)


def _preconditioner(mean_fn, sigma, damping) -> optax.GradientTransformation:
    """:func:`natural_gradient_preconditioner` unchecked: ``sigma`` and ``damping``
    may be traced."""

    def init_fn(params):
        del params
        return optax.EmptyState()

    def update_fn(updates, state, params=None):
        if params is None:
            raise ValueError("natural_gradient_preconditioner needs params in update")
        flat_params, unravel_params = ravel_pytree(params)
        flat_updates, unravel_updates = ravel_pytree(updates)
        _, jac = mean_and_jacobian(lambda th: mean_fn(unravel_params(th)), flat_params)
        eye = jnp.eye(flat_params.shape[0], dtype=jac.dtype)
        fisher = matmul(jac.T, jac) / sigma**2 + damping * eye
        return unravel_updates(psd_solve(fisher, flat_updates)), state

    return optax.GradientTransformation(init_fn, update_fn)


# -- ablation: natural-gradient ascent, one particle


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
    theta0, y_teach, sigma = check_policy_inputs(mean_fn, theta0, y_teach, sigma)
    damping = check_damping(damping)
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
    return rmse(mean_fn(theta) - y_teach)


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _ascent_jit(
    mean_fn, estimator, num_steps, num_episodes, key, theta0, y, sigma, lr, damp
):
    def body(theta, k):
        if estimator == "exact":
            # The preconditioned gradient of sum (g - y)^2 is minus g_NG (module
            # docstring), so the chain's scale(-lr) steps by +lr g_NG.
            loss = jax.grad(lambda th: jnp.sum((mean_fn(th) - y) ** 2))(theta)
            update, _ = exact.update(loss, state, theta)
            return theta + update, _rmse(mean_fn, theta, y)
        step = enac_estimate(mean_fn, num_episodes, k, theta, y, sigma)
        return theta + lr * step.natural_gradient, _rmse(mean_fn, theta, y)

    exact = optax.chain(_preconditioner(mean_fn, sigma, damp), optax.scale(-lr))
    state = exact.init(theta0)
    theta, rmse = jax.lax.scan(body, theta0, jax.random.split(key, num_steps))
    return AscentResult(theta, jnp.append(rmse, _rmse(mean_fn, theta, y)))
