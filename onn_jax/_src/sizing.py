"""Choosing the network's size from the data: how many O-neurons a joint needs.

Neuron k of a joint learns harmonic k + 1 of the period (Fig. 9), so a joint of N
neurons can reach, at best, the least-squares fit of a bias and N harmonics,

    e_j(N) = min over c, a_h, b_h of rms_t( y_j(t) - c
             - sum_{h=1..N} a_h cos(h omega t) + b_h sin(h omega t) ),

``omega = 2 pi / period`` (:func:`onn_jax.fitness.harmonic_fit`). Joint j needs

    N_j = min { N <= N_max : e_j(N) <= tolerance },

or, when no N up to the cap meets the tolerance (noise, or a stride that varies),
the smallest N with ``e_j(N) <= (1 + plateau) e_j(N_max)``: further harmonics buy
less than ``plateau`` of the error. The network gets ``N = max_j N_j`` (every joint of
a :class:`~onn_jax.NetworkSpec` has the same N) and a frequency range that
holds N harmonic bands, ``v1_max >= (N + 1/2) omega``, with the Euler step shortened
(dt divided by a whole number) so that Eq. 2 stays stable, ``T2 v1_max^2 dt < 1``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from onn_jax._src.fitness import harmonic_fit
from onn_jax._src.network import NetworkSpec


def neurons_needed(
    t, y, period: float, *, tolerance: float = 0.02, max_neurons: int = 8,
    plateau: float = 0.1,
) -> np.ndarray:  # fmt: skip
    """Each joint's ``N_j`` ``(J,)`` for ``y (T, J)`` at times ``t (T,)`` (see the
    module docstring); ``tolerance`` in the unit of ``y`` (rad), one for all joints
    or one a joint ``(J,)``. The default, 0.02
    rad (about 1 degree), is finer than the error of joint angles measured with
    skin markers; ``plateau`` 0.1: a harmonic that removes less than a tenth of what
    the cap's fit leaves is not worth a neuron."""
    if not (period > 0 and math.isfinite(period)):
        raise ValueError(f"period must be positive, got {period}")
    tolerance = np.asarray(tolerance, np.float64)
    if not np.all(tolerance > 0):
        raise ValueError(f"tolerance must be positive, got {tolerance}")
    if int(max_neurons) != max_neurons or max_neurons < 1:
        raise ValueError(f"max_neurons must be a positive integer, got {max_neurons}")
    y = np.asarray(y, np.float64).reshape(len(t), -1)
    # A period of P / dt samples holds harmonics below its Nyquist frequency only.
    per_period = period / float(np.median(np.diff(t)))
    most = max(1, math.floor((per_period - 1) / 2))
    if max_neurons > most:
        raise ValueError(
            f"max_neurons must be at most {most}: a period of {per_period:.4g} samples "
            f"holds harmonics up to {most} (its Nyquist frequency), got {max_neurons}"
        )
    errors = np.stack(
        [harmonic_fit(t, y, period, n)[1] for n in range(1, max_neurons + 1)]
    )  # (N_max, J)
    floor = (1 + plateau) * errors[-1]
    good = (errors <= tolerance) | (errors <= floor)
    return good.argmax(axis=0) + 1  # the first N that is good enough


def sized_spec(
    spec: NetworkSpec, t, y, period: float, **kwargs
) -> tuple[NetworkSpec, np.ndarray]:
    """``spec`` with ``N = max_j N_j`` neurons a joint (:func:`neurons_needed`, which
    ``kwargs`` go to), ``v1_max`` raised to hold N harmonic bands and ``dt`` shortened
    for Euler's stability if needed. Returns ``(spec, N_j (J,))``."""
    per_joint = neurons_needed(t, y, period, **kwargs)
    n = int(per_joint.max())
    v1_max = max(spec.v1_max, (n + 0.5) * 2 * math.pi / period * (1 + 1e-6))
    # Eq. 2's Euler step needs T2 v1_max^2 dt < 1; keep a 10% margin.
    divisor = max(1, math.ceil(spec.T2 * v1_max**2 * spec.dt / 0.9))
    sized = dataclasses.replace(
        spec, neurons_per_joint=n, intra_edges=None, v1_max=v1_max,
        dt=spec.dt / divisor,
    )  # fmt: skip
    return sized, per_joint
