"""Rounding-error bounds for the tests' float32 solves, from what numerics guarantee.

A joint's natural gradient solves ``F x = b`` with ``F = w J^T J / sigma^2 + D`` (``D``
the damping, or 1 on frozen coordinates) and ``b = 2 w J^T r``, ``J (K, d)`` and ``r =
y - g`` evaluated at ``K`` steps. Its *forward* error in float32 can be anything up to
``cond(F)`` times the rounding: with ``K = 24`` rows and damping 1e-3, ``cond(F)`` is
about 2e7 and ``cond(F) u`` is above 1, so two correct float32 implementations may
differ from float64, and from each other, by tens of percent. Its *backward* error does
not depend on the conditioning: the computed ``x`` solves a system within

    |dF| <= (K d + 3 d^2 + 2 d p) u ||F||,     |db| <= (K + 2 p) u 2 w ||J||_F ||g||_+

of the exact one, where ``u = 2^-24`` is float32's unit roundoff and ``||g||_+ = ||r|| +
||g||``. The terms are the Gram sum (``|fl(J^T J) - J^T J| <= gamma_K |J|^T |J|``, and
``|| |J| ||_2^2 <= ||J||_F^2 <= d ||J||_2^2``), the Cholesky solve (``|dF| <=
gamma_{3d+1} |R^T||R|`` and ``|| |R^T||R| ||_2 <= d ||F||_2``; Higham, *Accuracy and
Stability of Numerical Algorithms*, 2nd ed., Thm 10.4), the right-hand side's sum, and
the evaluation of ``J`` and ``g`` at phases ``|c| <= p`` rad (the phase is rounded to
``p u``, and every entry of ``J`` and ``g`` moves by at most that times its scale).

So the normwise backward error, measured in float64,

    eta = ||F x - b|| / (||F||_2 ||x|| + 2 w ||J||_F ||g||_+),

is at most ``(K d + 3 d^2 + K + 4 d p) u`` for any correct float32 implementation on any
machine; a wrong Jacobian entry or a wrong weight gives ``eta`` of order 1.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from onn_jax.network import joint_output

U32 = 2.0**-24  # float32 unit roundoff
U64 = 2.0**-53  # float64 unit roundoff


def _systems(spec, z, y, t, sigma, damping, active, weight):
    """:func:`joint_systems` in float64 for particles ``z (S, d)``, compiled once a
    spec and shape."""

    def one(zz):
        def f(q):
            return joint_output(spec, q, t)

        g = f(zz)
        jac = jax.jacfwd(f)(zz) * active
        fisher = weight * jac.T @ jac / sigma**2
        fisher = fisher + jnp.diag(damping * active + 1.0 - active)
        r = y - g
        scale = (
            2.0
            * weight
            * jnp.linalg.norm(jac)
            * (jnp.linalg.norm(r) + jnp.linalg.norm(g))
        )
        return fisher, 2.0 * weight * jac.T @ r, scale

    return jax.vmap(one)(z)


_systems_jit = jax.jit(_systems, static_argnums=0)


def joint_systems(spec, z, y, t, sigma, damping, active, weight=1.0):
    """The float64 systems ``(F (S, d, d), b (S, d), scale (S,), phase (S,))`` that
    :func:`onn_jax.natural_gradient.joint_natural_gradient` solves for the particles
    ``z (S, 3 N + 2)``: ``scale = 2 w ||J||_F (||r|| + ||g||)`` and the largest phase
    ``|c|`` (rad) at the steps ``t (K,)``."""
    n = spec.neurons_per_joint
    b = 3 * n + 1
    z = np.atleast_2d(np.asarray(z, np.float64))
    with jax.enable_x64(True):
        args = (
            np.asarray(x, np.float64) for x in (y, t, sigma, damping, active, weight)
        )
        out = _systems_jit(spec, z, *args)
        fisher, rhs, scale = (np.asarray(x) for x in out)
    t = np.asarray(t, np.float64)
    v1, v2 = z[:, 1 : 3 * n : 3], z[:, 2 : 3 * n : 3]
    v10 = v1[:, :1]
    ratio = v1 / np.where(np.abs(v10) < 1e-3, np.copysign(1e-3, v10), v10)
    phase = np.abs(
        t[None, :, None] * v1[:, None] + (v2 + ratio * z[:, b : b + 1])[:, None]
    ).max(axis=(1, 2))
    return fisher, rhs, scale, phase


def joint_system(spec, z, y, t, sigma, damping, active, weight=1.0):
    """:func:`joint_systems` for one particle ``z (3 N + 2,)``: ``(F, b, scale,
    phase)``."""
    fisher, rhs, scale, phase = joint_systems(
        spec, z, y, t, sigma, damping, active, weight
    )
    return fisher[0], rhs[0], float(scale[0]), float(phase[0])


def backward_error(fisher, rhs, scale, x) -> float:
    """Normwise backward error ``eta`` of ``x`` for ``F x = b`` (module docstring)."""
    x = np.asarray(x, np.float64)
    residual = np.linalg.norm(fisher @ x - rhs)
    return float(residual / (np.linalg.norm(fisher, 2) * np.linalg.norm(x) + scale))


def backward_bound(num_rows: int, d: int, phase: float, u: float = U32) -> float:
    """The largest ``eta`` a correct implementation can reach (module docstring)."""
    return (num_rows * d + 3 * d * d + num_rows + 4 * d * phase) * u


def assert_solves(spec, positions, got, y, t, sigma, damping, active, weight=1.0):
    """Every row of ``got (S, d)`` is a float32 natural gradient of the matching
    particle of ``positions (S, d)``: its backward error within the bound."""
    d = positions.shape[1]
    systems = joint_systems(spec, positions, y, t, sigma, damping, active, weight)
    for fisher, rhs, scale, phase, x in zip(*systems, np.asarray(got), strict=True):
        eta = backward_error(fisher, rhs, scale, x)
        bound = backward_bound(len(t), d, phase)
        assert eta <= bound, (eta, bound)


def forward_bound(fisher, rhs, scale, num_rows: int, phase: float, u: float) -> float:
    """First-order bound on the relative forward error ``||dx|| / ||x||`` of a solve
    of ``F x = b`` whose backward error is within :func:`backward_bound` (unit
    roundoff ``u``): ``cond(F)`` times it, the right-hand side's share scaled by
    ``scale / (||F|| ||x||)``."""
    x = np.linalg.solve(fisher, rhs)
    norm = np.linalg.norm(fisher, 2)
    ratio = 1.0 + scale / (norm * np.linalg.norm(x))
    eta = backward_bound(num_rows, fisher.shape[0], phase, u)
    return float(np.linalg.cond(fisher) * eta * ratio)


def phase_bound(params, t_max: float) -> float:
    """A bound on every neuron's phase ``|v1 t + v2 + (v1 / v1_0) D|`` (rad) up to
    ``t_max`` for a batch of :class:`onn_jax.ONNParams`, ``D`` at most the sum of the
    edges' ``|d|`` scaled by the largest frequency ratio (a generous bound)."""
    v1 = np.abs(np.asarray(params.v1, np.float64))
    ratio = v1.max() / max(v1.min(), 1e-3)
    shift = ratio * np.abs(np.asarray(params.d, np.float64)).sum(axis=-1).max()
    return float(v1.max() * t_max + np.abs(np.asarray(params.v2)).max() + ratio * shift)


def output_tolerance(params, t_max: float, u: float = U32) -> float:
    """How far two float32 evaluations of one output of Eq. 11 may differ: each
    neuron's phase is rounded to within ``p u`` and ``|dO/dc| <= 1``, a few more
    roundings in the O-function and the sum, so each side is within ``(sum_k |w_k|
    (p + 4) + N + 1) u`` of the exact output; twice that for the two sides."""
    w = np.abs(np.asarray(params.w, np.float64)).sum(axis=-1).max()
    n = np.shape(params.w)[-1]
    return float(2 * (w * (phase_bound(params, t_max) + 4) + n + 1) * u)


def rmse_tolerance(params, steps: int, t_max: float, u: float = U32):
    """``(rtol, atol)`` within which two float32 evaluations of one RMSE over
    ``steps`` samples agree: each side's mean of squares (positive terms) is within
    ``steps u`` relative of its exact sum, so its root within ``steps u / 2``, and the
    outputs' own difference moves the RMSE by at most its largest sample
    (:func:`output_tolerance`)."""
    return steps * u, output_tolerance(params, t_max, u)
