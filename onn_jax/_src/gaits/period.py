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
period over the whole record. A record of ``c`` cycles fits well only within about
``P / c`` of its period (past that the phase drifts a cycle over the record), so on a
long record a search one sample wide holds many side lobes. Where ``P / 4 c`` is under a
sample the estimate first follows the fundamental's phase: with ``omega = 2 pi / P``
and blocks ``b`` of one period,

    z_bj = sum_{t in b} x_j(t) exp(-i omega t),
    Delta_b = arg sum_j z_{b+1,j} conj(z_bj),

the phase ``phi_b = sum_{b' < b} Delta_b'`` grows by ``(omega' - omega)`` a second
where ``omega'`` is the true frequency; the least-squares slope of ``phi`` against the
blocks' times corrects ``omega``. The period is then that of the least-squares fit of a
bias and harmonics (:func:`onn_jax.fitness.harmonic_fit`) with the smallest error
within ``min(dt, P / 4 c)`` of the estimate: for a recording whose strides vary that is
the best single period, the one the yardstick of training uses. The confidence is
``1 - d'`` at the chosen lag: 1 for an exactly periodic signal, near 0 for noise.

The lag search runs on the record's first :data:`MAX_SAMPLES` samples, where a period
up to half of them repeats; a longer period is searched on the whole record low-pass
filtered and decimated to that many samples. The phase and the fit use every sample.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.optimize
import scipy.signal


class Period(NamedTuple):
    """A detected period (s, None if nothing repeats), its confidence in ``[0, 1]``
    and the record's length in periods."""

    seconds: float | None
    confidence: float
    cycles: float


# The lag search runs on at most this many samples (module docstring): the period of a
# gait needs no more, and the search stays fast.
MAX_SAMPLES = 1 << 16
# Rows of the harmonic fit's design matrix built at once, to bound its memory.
_CHUNK = 1 << 15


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


def _harmonic_error(x: np.ndarray, dt: float, period: float, harmonics: int) -> float:
    """The mean squared residual of the least-squares fit of a bias and ``harmonics``
    harmonics of ``period`` to ``x (n, J)`` sampled every ``dt``: the normal
    equations summed over chunks of rows (the design of a long record would not fit
    in memory; over whole cycles it is near orthogonal, so they are well
    conditioned)."""
    cols = 1 + 2 * harmonics
    gram = np.zeros((cols, cols))
    cross = np.zeros((cols, x.shape[1]))
    h = np.arange(1, harmonics + 1)
    theta = 2 * np.pi * dt / period
    base = np.exp(1j * theta * np.outer(np.arange(_CHUNK), h))  # (chunk, h)
    for start in range(0, len(x), _CHUNK):
        rows = x[start : start + _CHUNK]
        powers = base[: len(rows)] * np.exp(1j * theta * start * h)
        design = np.concatenate(
            [np.ones((len(rows), 1)), powers.real, powers.imag], axis=1
        )
        gram += design.T @ design
        cross += design.T @ rows
    coef = scipy.linalg.lstsq(gram, cross)[0]
    energy = float(np.sum(x * x))
    return (energy - float(np.sum(coef * cross))) / x.size


def _phase_period(x: np.ndarray, dt: float, period: float) -> float:
    """``period`` corrected by the fundamental's phase across blocks of one period
    (module docstring)."""
    m = max(2, round(period / dt))
    blocks = len(x) // m
    if blocks < 3:
        return period
    omega = 2 * np.pi / period
    k = np.arange(m)
    kernel = np.exp(-1j * omega * dt * k)  # (m,)
    z = np.einsum("k,bkj->bj", kernel, x[: blocks * m].reshape(blocks, m, -1))
    z = z * np.exp(-1j * omega * dt * m * np.arange(blocks))[:, None]  # block origins
    step = np.angle(np.sum(z[1:] * np.conj(z[:-1]), axis=1))  # (blocks - 1,)
    phi = np.concatenate([[0.0], np.cumsum(step)])
    centre = (np.arange(blocks) - (blocks - 1) / 2) * m * dt
    slope = float(np.sum(centre * (phi - phi.mean())) / np.sum(centre * centre))
    corrected = omega + slope
    return 2 * np.pi / corrected if corrected > 0 else period


def _coarse_lag(x: np.ndarray, min_cycles: float, threshold: float):
    """``(lag, d' at it)`` of the smallest repeating lag of ``x (n, J)`` (module
    docstring), refined by a parabola, or ``(None, best 1 - d')``."""
    n = len(x)
    max_lag = min(n - 2, int(n / min_cycles) + 1)
    if max_lag < 3:
        return None, 0.0
    dn = normalised_difference(x, max_lag + 1)
    inner = np.arange(2, max_lag + 1)
    minima = inner[(dn[inner] <= dn[inner - 1]) & (dn[inner] <= dn[inner + 1])]
    if minima.size == 0:
        return None, 0.0
    below = minima[dn[minima] < threshold]
    if below.size == 0:
        best = minima[np.argmin(dn[minima])]
        return None, float(max(0.0, 1.0 - dn[best]))
    lag = int(below[0])
    a, b, c = dn[lag - 1], dn[lag], dn[lag + 1]
    curve = a - 2 * b + c
    shift = 0.5 * (a - c) / curve if curve > 0 else 0.0
    return lag + float(np.clip(shift, -0.5, 0.5)), float(np.clip(1.0 - b, 0.0, 1.0))


def _refine(x: np.ndarray, dt: float, estimate: float, harmonics: int) -> float:
    """:func:`refine_period` of the demeaned ``x (n, J)`` on a grid of step ``dt``."""
    n = len(x)
    # The fit's main lobe is about P / c wide: a quarter of it, or a sample if less.
    width = min(dt, estimate * estimate / (4 * n * dt))
    if width < dt:
        estimate = _phase_period(x, dt, estimate)
    h = int(max(1, min(harmonics, estimate / dt // 4)))
    found = scipy.optimize.minimize_scalar(
        lambda p: _harmonic_error(x, dt, p, h),
        bounds=(estimate - width, estimate + width),
        method="bounded",
        options={"xatol": 1e-7 * estimate},
    )
    return float(found.x) if found.success else estimate


def refine_period(t, values, period: float, harmonics: int = 8) -> float:
    """The period near ``period`` (s) that the whole record confirms: the
    fundamental's phase across the record where it is long, then the least-squares
    fit of a bias and ``harmonics`` harmonics with the smallest error within
    ``min(dt, P / 4 c)`` (module docstring). ``t (T,)`` increasing, ``values (T,)``
    or ``(T, J)``."""
    t = np.asarray(t, np.float64)
    x = np.asarray(values, np.float64).reshape(len(t), -1)
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"period must be positive and finite, got {period}")
    x, dt = _uniform(t, x)
    return _refine(x - x.mean(axis=0), dt, period, harmonics)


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
    n = len(x)
    if not np.any(x):
        return Period(None, 0.0, 0.0)
    head = x[:MAX_SAMPLES] - x[:MAX_SAMPLES].mean(axis=0)
    lag, confidence = _coarse_lag(head, min_cycles, threshold)
    estimate = None if lag is None else lag * dt
    if estimate is None and n > MAX_SAMPLES:  # a period longer than half the head
        q = math.ceil(n / MAX_SAMPLES)
        small = scipy.signal.resample_poly(x, 1, q, axis=0)  # anti-aliased
        lag, confidence = _coarse_lag(small - small.mean(axis=0), min_cycles, threshold)
        estimate = None if lag is None else lag * dt * q
    if estimate is None:
        return Period(None, confidence, 0.0)
    period = _refine(x, dt, estimate, harmonics)
    return Period(period, confidence, n * dt / period)
