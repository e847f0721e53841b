"""Imitation fitness: RMSE of the outputs against a reference, and a yardstick.

    rmse_j = sqrt(mean_k (y_jk - y_teach,jk)^2),   rmse = sqrt(mean_j rmse_j^2)

The yardstick for a trajectory of known period ``P`` is the least-squares fit of a bias
plus ``N`` harmonics per joint,

    y_j(t) ~ b_j + sum_{h=1..N} (a_jh cos(2 pi h t / P) + c_jh sin(2 pi h t / P)),

which a network of ``N`` O-neurons per joint can hardly beat (its neurons are nearly
sines, Eq. 5).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from onn_jax._src import backend, network
from onn_jax._src.dynamics import simulate_fitness
from onn_jax._src.network import (
    NetworkSpec,
    ONNParams,
    check_params,
    check_teaching_signal,
    closed_form_time_minor,
    unperturbed_output,
)

__all__ = [  # simulate_fitness and check_teaching_signal live beside the simulation
    "check_teaching_signal",
    "closed_form_fitness",
    "harmonic_design",
    "harmonic_fit",
    "harmonic_spectrum",
    "joint_rmse",
    "overall_rmse",
    "particle_minor_rmse",
    "rmse",
    "simulate_fitness",
    "time_blocked_mean_square",
]


def rmse(error, axis=None):
    """``sqrt(mean(error^2))`` over ``axis`` (None: every axis): the library's one RMSE.
    NumPy in, NumPy out (a float64 yardstick stays float64); a JAX array or tracer in,
    JAX out."""
    xp = jnp if isinstance(error, jax.Array) else np
    return xp.sqrt(xp.mean(xp.square(error), axis=axis))


def joint_rmse(outputs: Array, y_teach: Array) -> Array:
    """RMSE per joint: ``outputs (..., T, J)``, ``y_teach (T, J)``; ``(..., J)``."""
    return rmse(outputs - y_teach, axis=-2)


def overall_rmse(per_joint: Array) -> Array:
    """RMSE over all joints and steps from per-joint RMSEs ``(..., J)`` (each over the
    same steps): ``sqrt(mean_j rmse_j^2)``."""
    return rmse(per_joint, axis=-1)


def closed_form_fitness(
    spec: NetworkSpec, params: ONNParams, t: Array, y_teach: Array
) -> Array:
    """Per-joint RMSE of Eq. 11 against ``y_teach (T, J)``, ``batch + (J,)``.

    On the CPU the outputs are laid out ``(J, T)`` a particle, time minor, which XLA
    vectorises (several times faster than ``joint_rmse(closed_form(...))``). On other
    backends the particles are the minor axis, ``(T, J, P)``, as training's fitness
    lays them out: XLA's GPU backend compiles the time-minor and particle-major
    reductions of large swarms very slowly. Off the CPU the mean over T is summed
    :data:`TIME_BLOCK` steps a kernel (:func:`time_blocked_mean_square`); the compile
    times are in benchmarks/README.md.
    """
    batch = check_params(spec, params)

    if backend.particles_minor():
        flat = jax.tree.map(
            lambda x: jnp.reshape(x, (-1,) + jnp.shape(x)[len(batch) :]), params
        )
        return particle_minor_rmse(spec, flat, t, y_teach).reshape(
            batch + (spec.num_joints,)
        )
    y_t = jnp.asarray(y_teach).T  # (J, T): the time axis minor, as the outputs'

    def one(p):
        out = closed_form_time_minor(spec, p, t)
        return rmse(out - y_t, axis=-1)

    for _ in batch:
        one = jax.vmap(one)
    return one(params)


# Steps a reduction kernel of the particles-minor fitness sums at most: XLA's GPU
# backend compiles a one-kernel mean over many more steps of a large swarm very slowly,
# a scan over blocks of this size quickly (bench_fitness_compile.py).
TIME_BLOCK = 250


def time_blocked_mean_square(
    err, t, y_teach, block: int = TIME_BLOCK, *, barrier: bool = True
):
    """``mean_k err(t, y_teach)_k^2`` over the leading (time) axis, summed ``block``
    steps a kernel.

    ``err(t_b (B,), y_b (B, J)) -> (B, ...)`` is the error of the steps ``t_b``; the
    result has its trailing shape. Up to ``block`` steps this is one reduction; beyond,
    a ``lax.scan`` over the whole blocks plus one reduction of the remainder, which
    changes the float32 summation order only (relative differences of order 1e-7).
    With ``barrier`` an ``optimization_barrier`` keeps the sums out of the kernel of
    what follows them (the division, and the caller's epilogue).
    """
    steps = t.shape[0]
    if steps <= block:
        total = jnp.sum(err(t, y_teach) ** 2, axis=0)
        return (jax.lax.optimization_barrier(total) if barrier else total) / steps
    whole, rest = divmod(steps, block)
    cut = whole * block
    t_b = t[:cut].reshape(whole, block)
    y_b = y_teach[:cut].reshape((whole, block) + y_teach.shape[1:])

    def add(total, xs):
        return total + jnp.sum(err(*xs) ** 2, axis=0), None

    shape = jax.eval_shape(err, t_b[0], y_b[0])
    zero = jnp.zeros(shape.shape[1:], shape.dtype)
    total, _ = jax.lax.scan(add, zero, (t_b, y_b))
    if rest:
        total = total + jnp.sum(err(t[cut:], y_teach[cut:]) ** 2, axis=0)
    # The division and the callers' square root and transpose in a kernel of their own:
    # fused with the one-reduction form they made its compile very slow on a GPU, and
    # the blocked form's scan keeps them apart anyway.
    return (jax.lax.optimization_barrier(total) if barrier else total) / steps


def particle_minor_rmse(spec, params, t, y_teach):
    """:func:`closed_form_fitness` of a flat swarm ``params`` (leading axis P) with the
    particles the minor axis: outputs ``(T, J, P)``, RMSE ``(P, J)``."""
    shifts = jax.vmap(functools.partial(network.joint_shifts, spec))(params).T  # (J, P)

    def minor(x, k):  # (P, J, N) -> neuron k's (J, P)
        return x[:, :, k].T

    neurons = [
        (minor(params.w, k), minor(params.v1, k), minor(params.v2, k))
        for k in range(spec.neurons_per_joint)
    ]
    bias = params.bias.T

    def err(t_b, y_b):  # (B, J, P)
        out = unperturbed_output(neurons, bias, shifts, t_b[:, None, None], spec.M1)
        return out - y_b[:, :, None]

    t = jnp.asarray(t)
    return jnp.sqrt(time_blocked_mean_square(err, t, jnp.asarray(y_teach))).T


def harmonic_design(t, period: float, num_harmonics: int) -> np.ndarray:
    """The yardstick's design matrix ``(T, 1 + 2 N)``: a bias, then ``cos`` and
    ``sin`` of each harmonic ``h = 1..N`` of the period at the times ``t (T,)``."""
    t = np.asarray(t, np.float64)
    omega = 2 * np.pi / period
    cols = [np.ones_like(t)]
    for h in range(1, num_harmonics + 1):
        cols += [np.cos(h * omega * t), np.sin(h * omega * t)]
    return np.stack(cols, axis=1)


def harmonic_fit(t, y, period: float, num_harmonics: int):
    """Least-squares bias + harmonics fit; returns ``(fitted (T, J), rmse (J,))``."""
    y = np.asarray(y, np.float64).reshape(len(t), -1)
    design = harmonic_design(t, period, num_harmonics)
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    fitted = design @ coef
    return fitted, rmse(fitted - y, axis=0)


def harmonic_spectrum(t, y, period: float, num_harmonics: int = 8) -> np.ndarray:
    """Each joint's variance by harmonic of the period: ``(J, N)``, the share of
    joint j's variance (about its mean) that harmonic ``h`` of the least-squares fit
    carries, ``(a_jh^2 + c_jh^2) / 2 / var(y_j)``. What the first ``N`` columns leave
    out, ``1 - sum``, no network of ``N`` near-sinusoidal neurons a joint can reach.
    """
    y = np.asarray(y, np.float64).reshape(len(t), -1)
    design = harmonic_design(t, period, num_harmonics)
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    power = 0.5 * (coef[1::2] ** 2 + coef[2::2] ** 2)  # (N, J)
    var = np.var(y, axis=0)
    return np.where(var > 0, power / np.where(var > 0, var, 1.0), 0.0).T
