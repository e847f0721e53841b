"""Synthetic recordings of walking: what a motion-capture trial looks like to a period
detector and to a fit, with its ground truth known.

Six joints, three a leg, the right leg half a cycle behind the left. Each cycle ``k``
lasts ``d_k = P (1 + jitter z_k)``, ``z_k`` standard normal, and within it the phase
runs linearly, ``theta(t) = 2 pi (k + (t - e_k) / d_k)`` from the cycle's start ``e_k``.
Joint ``j`` of a leg with phase offset ``s`` (0 or pi) is

    y_j(t) = 0.3 (sum_{h=1..H} A_jh sin(h (theta + s) + phi_jh)
                  + 0.5 exp(-((theta + s mod 2 pi) - 1)^2 / 0.0128)),

harmonics of random amplitudes ``A_jh ~ U(0.2, 1) / h`` and phases, plus a sharp
bump a cycle, like a heel strike; the record starts at a random phase, ends within a
cycle, and carries white noise of ``noise`` times each joint's range.
"""

from __future__ import annotations

import numpy as np


def gait_like(
    rate: float, period: float, cycles: float, seed: int, *, jitter: float = 0.0,
    noise: float = 0.01, harmonics: int = 8,
):  # fmt: skip
    """Six joints, three a leg, the right leg half a period behind the left: up to
    ``harmonics`` harmonics and a sharp heel-strike bump a cycle, a random start
    phase and a partial last cycle; each cycle's duration ``period (1 + jitter z)``.
    Returns ``(t, y, mean period)``, the mean being the record's time over its
    number of cycles."""
    rng = np.random.default_rng(seed)
    n = int(cycles * period * rate)
    t = np.arange(n) / rate
    durations = period * (1 + jitter * rng.standard_normal(int(cycles) + 3))
    edges = np.concatenate([[0.0], np.cumsum(durations)]) - rng.uniform(0, period)
    k = np.searchsorted(edges, t, side="right") - 1
    phase = 2 * np.pi * (k + (t - edges[k]) / durations[k])  # continuous, per cycle
    amps = rng.uniform(0.2, 1.0, (3, harmonics)) / np.arange(1, harmonics + 1)
    offsets = rng.uniform(0, 2 * np.pi, (3, harmonics))
    cols = []
    for shift in (0.0, np.pi):
        for j in range(3):
            ph = phase + shift
            h = np.arange(1, harmonics + 1)[:, None]
            y = (amps[j][:, None] * np.sin(h * ph + offsets[j][:, None])).sum(0)
            y = y + 0.5 * np.exp(-((np.mod(ph, 2 * np.pi) - 1.0) ** 2) / 0.0128)
            cols.append(0.3 * y)
    y = np.stack(cols, 1)
    y = y + noise * np.ptp(y, axis=0) * rng.standard_normal(y.shape)
    mean = (t[-1] - t[0]) * 2 * np.pi / (phase[-1] - phase[0])
    return t, y, mean
