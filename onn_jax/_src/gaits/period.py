"""The period of a recorded gait: a difference function with cumulative-mean
normalisation, computed by FFT, then the best single-period harmonic fit.

An autocorrelation peak-picker takes a multiple of the period whenever the stride is
not a whole number of samples: the autocorrelation at lag ``P`` is then a hair below
its value at ``2 P``. The standard remedy is that of de Cheveigne and Kawahara's YIN
pitch tracker. With ``x (n, J)`` the joints, each less its mean,

    d(tau)  = sum_j sum_{t < n - tau} (x_j(t) - x_j(t + tau))^2 / (n - tau)
    d'(tau) = d(tau) tau / sum_{k=1..tau} d(k),        d'(0) = 1,

so ``d'`` is about 1 where the signal does not repeat and near 0 at its period and at
every multiple. The estimate is the smallest lag whose dip of ``d'`` falls below an
absolute ``threshold``, not the deepest, which rules out the multiples; pooling the
joints rules out the fractions of a gait, whose legs are half a period apart (at half
a period the left leg looks like the right, not like itself). ``d`` comes from one FFT
a joint: ``d(tau) = S(n - tau) + S(n) - S(tau) - 2 r(tau)`` with ``S`` the cumulative
energy and ``r`` the autocorrelation, ``O(n log n)``.

The lag is refined to a fraction of a sample by a parabola through the dip, then the
period by the least-squares fit of a bias and harmonics at that period
(:func:`onn_jax.fitness.harmonic_fit`): the period whose fit has the smallest error,
within a sample of the lag. For a recording whose strides vary that is the best single
period, the one the yardstick of training uses. The confidence is ``1 - d'`` at the
chosen lag: 1 for an exactly periodic signal, near 0 for noise.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.fft
import scipy.optimize
import scipy.signal

from onn_jax._src.fitness import harmonic_design


class Period(NamedTuple):
    """A detected period (s, None if nothing repeats), its confidence in ``[0, 1]``
    and the record's length in periods."""

    seconds: float | None
    confidence: float
    cycles: float


# Longer records are low-pass filtered and decimated to at most this many samples
# before the search: the period of a gait needs no more, and the search stays fast.
MAX_SAMPLES = 1 << 16


def _uniform(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    """``x`` on a uniform grid of the median step, and that step."""
    dt = float(np.median(np.diff(t)))
    steps = np.diff(t)
    if np.all(np.abs(steps - dt) <= 1e-6 * dt):
        return x, dt
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return np.stack([np.interp(grid, t, col) for col in x.T], axis=1), dt


def normalised_difference(x: np.ndarray, max_lag: int) -> np.ndarray:
    """``d'(tau)`` for ``tau = 0..max_lag`` of the demeaned ``x (n, J)`` (module
    docstring), by FFT."""
    n = len(x)
    size = scipy.fft.next_fast_len(2 * n)
    spectrum = scipy.fft.rfft(x, size, axis=0)
    r = scipy.fft.irfft(np.abs(spectrum) ** 2, size, axis=0)[: max_lag + 1].sum(axis=1)
    energy = np.concatenate([[0.0], np.cumsum(np.sum(x * x, axis=1))])  # S(k)
    lags = np.arange(max_lag + 1)
    d = energy[n - lags] + energy[n] - energy[lags] - 2.0 * r
    d = np.maximum(d, 0.0) / (n - lags)
    out = np.ones(max_lag + 1)
    total = np.cumsum(d[1:])
    positive = total > 0
    out[1:][positive] = d[1:][positive] * lags[1:][positive] / total[positive]
    return out


def _harmonic_error(t, x, period, harmonics):
    design = harmonic_design(t, period, harmonics)
    coef, *_ = np.linalg.lstsq(design, x, rcond=None)
    return float(np.mean((design @ coef - x) ** 2))


def estimate_period(
    t,
    values,
    *,
    threshold: float = 0.2,
    min_cycles: float = 2.0,
    harmonics: int = 8,
) -> Period:
    """The period of ``values (T,)`` or ``(T, J)`` sampled at times ``t (T,)``.

    Args:
      t: sample times (s), increasing; a non-uniform grid is interpolated onto its
        median step.
      values: the signal, one column a joint (pooled after removing their means).
      threshold: the largest ``d'`` (module docstring) that counts as a repeat.
      min_cycles: the search covers periods up to the record's length over this.
      harmonics: harmonics of the fit that refines the period (at most a quarter of
        the samples a period).

    Returns:
      :class:`Period`; ``seconds`` is None when nothing repeats within the record,
      and the confidence is then 0 or the best ``1 - d'`` found.
    """
    t = np.asarray(t, np.float64)
    x = np.asarray(values, np.float64).reshape(len(t), -1)
    if len(t) < 8 or not np.all(np.diff(t) > 0):
        return Period(None, 0.0, 0.0)
    x, dt = _uniform(t, x)
    x = x - x.mean(axis=0)
    if len(x) > MAX_SAMPLES:
        q = math.ceil(len(x) / MAX_SAMPLES)
        x = scipy.signal.resample_poly(x, 1, q, axis=0)  # anti-aliased
        x = x - x.mean(axis=0)
        dt *= q
    n = len(x)
    if not np.any(x):
        return Period(None, 0.0, 0.0)
    max_lag = min(n - 2, int(n / min_cycles) + 1)
    if max_lag < 3:
        return Period(None, 0.0, 0.0)
    dn = normalised_difference(x, max_lag + 1)
    inner = np.arange(2, max_lag + 1)
    minima = inner[(dn[inner] <= dn[inner - 1]) & (dn[inner] <= dn[inner + 1])]
    if minima.size == 0:
        return Period(None, 0.0, 0.0)
    below = minima[dn[minima] < threshold]
    if below.size == 0:
        best = minima[np.argmin(dn[minima])]
        return Period(None, float(max(0.0, 1.0 - dn[best])), 0.0)
    lag = int(below[0])
    a, b, c = dn[lag - 1], dn[lag], dn[lag + 1]
    curve = a - 2 * b + c
    shift = 0.5 * (a - c) / curve if curve > 0 else 0.0
    estimate = (lag + float(np.clip(shift, -0.5, 0.5))) * dt
    confidence = float(np.clip(1.0 - b, 0.0, 1.0))
    grid = np.arange(n) * dt
    per_period = estimate / dt
    h = int(max(1, min(harmonics, per_period // 4)))
    found = scipy.optimize.minimize_scalar(
        lambda p: _harmonic_error(grid, x, p, h),
        bounds=(estimate - dt, estimate + dt),
        method="bounded",
        options={"xatol": 1e-6 * estimate},
    )
    period = float(found.x) if found.success else estimate
    return Period(period, confidence, n * dt / period)
