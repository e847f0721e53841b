"""Recordings as they come: whole cycles, and the ensemble cycle.

A cycle starts where the fundamental of the reference joint (the one whose first
harmonic is largest) passes phase zero: with the least-squares fit ``y_j(t) ~= c +
a cos(omega t) + b sin(omega t) + ...`` (8 harmonics) of the period ``P = 2 pi /
omega``, the fundamental is ``A sin(omega t + phi)``, ``phi = atan2(a, b)``, and the
cycle starts are ``t_k = (2 pi k - phi) / omega``. :func:`trim_cycles` keeps the
whole cycles between the first start in the record and the last whole one after it.

:func:`ensemble_cycle` maps each whole cycle onto the phase grid ``s_m = m / M``,
``m = 0..M-1`` (``M = round(P / dt)``), by linear interpolation at ``t_k + s_m P``, and
averages them, ``ybar(s_m) = (1 / K) sum_k y(t_k + s_m P)``: noise that is independent
between cycles falls as ``1 / sqrt(K)``. Strides that vary are cut at the single
period, so the mean blurs by their drift; give the mean stride as the period.
"""

from __future__ import annotations

import math

import numpy as np

from onn_jax._src.fitness import harmonic_design
from onn_jax._src.gaits.files import Trajectory, TrajectoryError


def cycle_starts(traj: Trajectory, period: float | None = None) -> np.ndarray:
    """Times ``t_k`` (s) of the cycle starts within the record, ``(K + 1,)`` for its
    ``K`` whole cycles (see the module docstring); ``period`` defaults to the one
    detected on the record (``traj.period``)."""
    period = _period(traj, period)
    t = np.asarray(traj.t, np.float64)
    # Eight harmonics, not one: over a span of partial cycles the harmonics are not
    # orthogonal, and those left out of the fit would leak into the fundamental.
    design = harmonic_design(t, period, 8)
    coef, *_ = np.linalg.lstsq(design, np.asarray(traj.values, np.float64), rcond=None)
    ref = int(np.argmax(np.hypot(coef[1], coef[2])))
    omega = 2 * math.pi / period
    phi = math.atan2(coef[1, ref], coef[2, ref])
    first = math.ceil((omega * t[0] + phi) / (2 * math.pi) - 1e-9)
    # A hair past the last sample still counts: the record ends one step after it.
    end = t[-1] + 1e-6 * (t[1] - t[0])
    last = math.floor((omega * end + phi) / (2 * math.pi))
    starts = (2 * math.pi * np.arange(first, last + 1) - phi) / omega
    if len(starts) < 2:
        raise TrajectoryError(
            f"the record ({t[-1] - t[0]:.3g} s) holds no whole cycle of {period:.4g} s "
            "after its first cycle start"
        )
    return starts


def trim_cycles(traj: Trajectory, period: float | None = None) -> Trajectory:
    """``traj`` cut to its whole cycles: the partial first and last cycles dropped,
    times restarted at 0. The period stays the record's."""
    starts = cycle_starts(traj, period)
    t = np.asarray(traj.t)
    keep = (t >= starts[0] - 1e-9) & (t < starts[-1] - 1e-9)
    if keep.sum() < 2:
        raise TrajectoryError("too few samples left after trimming to whole cycles")
    return Trajectory(
        t[keep] - t[keep][0],
        np.asarray(traj.values)[keep],
        traj.joint_names,
        _period(traj, period),
        traj.period_confidence,
    )


def ensemble_cycle(
    traj: Trajectory, period: float | None = None, *, repeats: int = 2
) -> Trajectory:
    """The mean of the record's whole cycles (see the module docstring), repeated
    ``repeats`` times (training needs two cycles), on ``M = round(P / dt)`` samples
    a cycle at ``dt = P / M``, and closed by the first sample again at ``repeats P``
    (``repeats M + 1`` samples): resampled onto another step, the record still
    spans its whole cycles."""
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be a positive integer, got {repeats}")
    period = _period(traj, period)
    starts = cycle_starts(traj, period)
    t, values = np.asarray(traj.t, np.float64), np.asarray(traj.values, np.float64)
    m = max(round(period / traj.dt), 2)
    phase = np.arange(m) / m
    at = starts[:-1, None] + phase * period  # (K, M)
    cycles = np.stack([np.interp(at, t, col) for col in values.T], -1)  # (K, M, J)
    mean = cycles.mean(axis=0)
    step = period / m
    return Trajectory(
        np.arange(m * repeats + 1) * step,
        np.concatenate([np.tile(mean, (repeats, 1)), mean[:1]]),
        traj.joint_names,
        period,
        traj.period_confidence,
    )


def _period(traj: Trajectory, period):
    period = traj.period if period is None else period
    if period is None or not (period > 0 and math.isfinite(period)):
        raise TrajectoryError(
            "no period: give one, or load the record with load_trajectory so that "
            "it is detected"
        )
    return float(period)
