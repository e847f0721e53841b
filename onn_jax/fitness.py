"""Imitation fitness: RMSE of the outputs against a reference, and a yardstick.

    rmse_j = sqrt(mean_k (y_jk - y_teach,jk)^2),   rmse = sqrt(mean_j rmse_j^2)

The yardstick for a trajectory of known period ``P`` is the least-squares fit of a bias
plus ``N`` harmonics per joint,

    y_j(t) ~ b_j + sum_{h=1..N} (a_jh cos(2 pi h t / P) + c_jh sin(2 pi h t / P)),

which a network of ``N`` O-neurons per joint can hardly beat (its neurons are nearly
sines, Eq. 5).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from onn_jax import network
from onn_jax.network import (
    NetworkSpec,
    NeuronInputs,
    ONNParams,
    _closed_form_jt,
    check_params,
)


def joint_rmse(outputs: Array, y_teach: Array) -> Array:
    """RMSE per joint: ``outputs (..., T, J)``, ``y_teach (T, J)``; ``(..., J)``."""
    return jnp.sqrt(jnp.mean((outputs - y_teach) ** 2, axis=-2))


def overall_rmse(per_joint: Array) -> Array:
    """RMSE over all joints and steps from per-joint RMSEs ``(..., J)``."""
    return jnp.sqrt(jnp.mean(per_joint**2, axis=-1))


def closed_form_fitness(
    spec: NetworkSpec, params: ONNParams, t: Array, y_teach: Array
) -> Array:
    """Per-joint RMSE of Eq. 11 against ``y_teach (T, J)``, ``batch + (J,)``.

    On the CPU the outputs are laid out ``(J, T)``, time minor, which XLA vectorises
    (3.5 to 5 times ``joint_rmse(closed_form(...))``). On other backends they are
    ``(T, J)``, as :func:`onn_jax.closed_form`: XLA's GPU backend took 15 s to compile
    the time-minor reduction at 4096 particles and minutes at 262144 (H100), against
    under a second for this layout, which runs as fast there.
    """
    batch = check_params(spec, params)

    if jax.default_backend() == "cpu":
        y_t = jnp.asarray(y_teach).T  # (J, T): the time axis minor, as the outputs'

        def one(p):
            out = _closed_form_jt(spec, p, t)
            return jnp.sqrt(jnp.mean((out - y_t) ** 2, axis=-1))
    else:

        def one(p):
            return joint_rmse(network._closed_form_single(spec, p, t), y_teach)

    for _ in batch:
        one = jax.vmap(one)
    return one(params)


def check_teaching_signal(spec: NetworkSpec, y_teach) -> Array:
    """``y_teach`` as an array, or a ValueError naming the expected ``(T, J)``."""
    y_teach = jnp.asarray(y_teach)
    if y_teach.ndim != 2 or y_teach.shape[1] != spec.num_joints:
        raise ValueError(
            f"y_teach must have shape (T, {spec.num_joints}), got {y_teach.shape}"
        )
    return y_teach


def simulate_fitness(
    spec: NetworkSpec,
    params: ONNParams,
    y_teach: Array,
    inputs: NeuronInputs | None = None,
    *,
    unroll: int = 1,
) -> Array:
    """Per-joint RMSE of :func:`onn_jax.simulate` against ``y_teach (T, J)``,
    ``batch + (J,)``, without storing the trajectory.

    The squared errors ``(y_k - y_teach,k)^2`` of every step are summed in the
    ``lax.scan`` carry, so memory is that of the states, ``O(batch J N)``, against
    ``O(batch T J)`` for ``joint_rmse(simulate(...), y_teach)``; the values are the
    same (float32 sums over T steps, relative differences of order 1e-6). ``inputs``
    as :func:`onn_jax.simulate`, over the same ``T`` steps. ``unroll`` steps of the
    scan form one loop iteration (``lax.scan``'s ``unroll``): on a GPU that lets XLA
    fuse several steps into one kernel, on the CPU it was slower (1 is the default).
    """
    batch = check_params(spec, params)
    y_teach = check_teaching_signal(spec, y_teach)
    if isinstance(unroll, bool) or int(unroll) != unroll or unroll < 1:
        raise ValueError(f"unroll must be a positive integer, got {unroll!r}")
    num_steps = y_teach.shape[0]
    inputs, axes = network._check_inputs(spec, inputs, num_steps, batch)
    params = ONNParams(*(jnp.asarray(x) for x in params))
    y_teach = y_teach.astype(jnp.result_type(params.w))
    return network._simulate_fitness_jit(
        spec, num_steps, axes, int(unroll), params, inputs, y_teach
    )


def harmonic_fit(t, y, period: float, num_harmonics: int):
    """Least-squares bias + harmonics fit; returns ``(fitted (T, J), rmse (J,))``."""
    t = np.asarray(t, np.float64)
    y = np.asarray(y, np.float64).reshape(len(t), -1)
    omega = 2 * np.pi / period
    cols = [np.ones_like(t)]
    for h in range(1, num_harmonics + 1):
        cols += [np.cos(h * omega * t), np.sin(h * omega * t)]
    design = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    fitted = design @ coef
    return fitted, np.sqrt(np.mean((fitted - y) ** 2, axis=0))
