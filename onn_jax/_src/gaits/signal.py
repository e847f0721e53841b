"""The teaching signal of a training run: a recording (or a built-in gait) on the
network's time step, with its period and where that period came from.

A recording's period is detected on its own samples (:func:`load_trajectory`) before
it is cut to whole cycles, averaged into one mean cycle or resampled onto the network's
Euler step ``dt`` (and a record longer than :data:`MAX_SAMPLES` steps cut to its first
whole cycles within them); a period given by the user overrides it but must leave at
least two cycles in the record, since the search bands and the yardstick both need two.
"""

from __future__ import annotations

import dataclasses
import os
from typing import NamedTuple

import numpy as np

from onn_jax._src.gaits.cycles import ensemble_cycle, trim_cycles
from onn_jax._src.gaits.files import load_trajectory, resample
from onn_jax._src.gaits.walk import Gait, nao_walk, steady_cycles

# The most samples a recording's teaching signal keeps on the network's step: a longer
# record is cut to its first whole cycles within this many, and the source says so.
MAX_SAMPLES = 1 << 15


class TeachingSignal(NamedTuple):
    """``t (T,)`` s and ``y (T, J)`` rad on the network's step, the period in use (s),
    a description of the source, how the period was found (``"detected"``,
    ``"given"`` or ``"built-in gait"``), the detection's confidence (None unless
    detected), and the data's own period (s)."""

    t: np.ndarray
    y: np.ndarray
    period: float
    source: str
    period_source: str
    confidence: float | None
    data_period: float


def teaching_signal(
    dt: float,
    trajectory: str | os.PathLike | None = None,
    *,
    period: float | None = None,
    cycles: int = 2,
    whole_cycles: bool = False,
    ensemble: bool = False,
    gait: Gait | None = None,
) -> TeachingSignal:
    """The signal a network of Euler step ``dt`` (s) learns.

    Args:
      dt: the network's step; the record is resampled onto it.
      trajectory: a CSV or NPZ recording, or None for ``gait``.
      period: overrides the detected period (s); at most half the record.
      cycles: steady cycles of the built-in gait (without ``trajectory``).
      whole_cycles: drop the recording's partial first and last cycles.
      ensemble: the mean of the recording's whole cycles, repeated twice.
      gait: the built-in gait to use without ``trajectory`` (default
        :func:`onn_jax.gaits.nao_walk` at ``dt``).
    """
    if trajectory is not None:
        path = os.fspath(trajectory)
        if os.path.isdir(path):
            raise ValueError(f"trajectory {path} is a directory")
        if not os.path.exists(path):
            raise ValueError(f"trajectory: no such file {path}")
        traj = load_trajectory(path)  # its period, on its own samples
        source = path
        if ensemble or whole_cycles:
            traj = (ensemble_cycle if ensemble else trim_cycles)(traj, period)
            what = "the mean of its whole cycles" if ensemble else "whole cycles"
            source = f"{source} ({what})"
            cycles_left = round(len(traj.t) * traj.dt / traj.period)
            if not ensemble and cycles_left < 2:
                raise ValueError(
                    f"whole cycles: {path} holds {cycles_left} whole cycle of "
                    f"{traj.period:.4g} s, and training needs two; average the "
                    "cycles instead (ensemble, --ensemble), which repeats the mean "
                    "cycle, or keep the whole record"
                )
        fine = resample(traj, dt)
        if len(fine.t) > MAX_SAMPLES:
            # A periodic fit learns the rhythm from a few hundred cycles; more only
            # costs memory and time (two million rows asked for 46 GB).
            cycles = int(MAX_SAMPLES * dt / traj.period)
            keep = round(cycles * traj.period / dt)
            total = len(fine.t) * dt / traj.period
            fine = dataclasses.replace(fine, t=fine.t[:keep], values=fine.values[:keep])
            source = f"{source} (its first {cycles} of {total:.0f} cycles)"
        signal = TeachingSignal(
            fine.t, fine.values, traj.period, source, "detected",
            traj.period_confidence, traj.period,
        )  # fmt: skip
    else:
        if gait is None:
            gait = nao_walk(dt=dt, num_cycles=max(cycles, 1))
            source = "built-in NAO gait (nao_walk)"
        else:
            source = "built-in gait"
        t, y = steady_cycles(gait, cycles)
        signal = TeachingSignal(
            np.asarray(t), np.asarray(y), gait.period, source, "built-in gait", None,
            gait.period,
        )  # fmt: skip
    if period is not None:
        span = float(signal.t[-1] - signal.t[0] + np.median(np.diff(signal.t)))
        if period > span / 2 * (1 + 1e-9):
            raise ValueError(
                f"period {period:g} s is longer than half the record ({span:.3g} s): "
                "training needs at least two cycles"
            )
        signal = signal._replace(period=period, period_source="given", confidence=None)
    return signal


def say_period(signal: TeachingSignal) -> str:
    """One line: the period in use and where it came from."""
    if signal.period_source == "detected":
        how = f"detected on the file's samples, confidence {signal.confidence:.2f}"
    elif signal.period_source == "given":
        how = f"given; the data's own is {signal.data_period:.4f} s"
    else:
        how = "of the built-in gait"
    return f"period {signal.period:.4f} s ({how})"
