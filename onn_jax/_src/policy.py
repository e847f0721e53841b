"""Gaussian exploration policy of the natural actor-critic (Eq. 10, 13) and its reward.

The paper's Eq. 10 lacks the square and sigma^2; the policy meant
(docs/natural-gradient.md) is, independently at every step k and joint,

    pi(u | t) = N(u; g_theta(t), sigma^2)                                       (Eq. 10)
    grad_theta log pi(u | t) = (u - g_theta(t)) / sigma^2 grad_theta g_theta(t)  (Eq.
    13)

with ``g_theta`` the network's mean trajectory (Eq. 11). One step's reward and an
episode's return are

    r_k = -sum_joints (u_k - y_teach,k)^2,        R = sum_k r_k.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike


def gaussian_log_prob(u: ArrayLike, mean: ArrayLike, sigma: float) -> Array:
    """Log-density of an episode ``u`` under Eq. 10, summed over all its elements.

    ``u`` and ``mean`` have the same shape, ``(T,)`` or ``(T, J)``.
    """
    u, mean = jnp.asarray(u), jnp.asarray(mean)
    z = (u - mean) / sigma
    return jnp.sum(-0.5 * z * z - jnp.log(sigma) - 0.5 * math.log(2 * math.pi))


def grad_log_prob(mean_fn, theta: ArrayLike, u: ArrayLike, sigma: float) -> Array:
    """``psi = sum_k grad_theta log pi(u_k | t_k)`` by ``jax.grad`` (Eq. 13 summed).

    ``mean_fn(theta)`` is the mean trajectory with the shape of ``u``; ``theta``:
    ``(d,)``.
    """
    return jax.grad(lambda th: gaussian_log_prob(u, mean_fn(th), sigma))(theta)


def step_rewards(u: ArrayLike, y_teach: ArrayLike) -> Array:
    """``r_k = -sum_joints (u_k - y_teach,k)^2``, ``(T,)``; u is (T,) or (T, J)."""
    diff = jnp.asarray(u) - jnp.asarray(y_teach)
    sq = diff * diff
    return -(sq if sq.ndim == 1 else jnp.sum(sq, axis=tuple(range(1, sq.ndim))))


def episode_return(u: ArrayLike, y_teach: ArrayLike) -> Array:
    """``R = sum_k r_k``, a scalar."""
    return jnp.sum(step_rewards(u, y_teach))
