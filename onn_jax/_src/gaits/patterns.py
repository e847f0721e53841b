"""Pattern suite of the method comparison: walking joints and random periodic signals.

Walking patterns are the six joints of :func:`onn_jax.gaits.nao_walk` at several
(step length, step period) settings, steady-state cycles only. Random patterns are
multi-harmonic periodic signals

    y(t) = offset + A sum_{h in H} a_h sin(2 pi h f0 t + phi_h) / max|...|

with fundamental ``f0`` drawn log-uniformly in ``freq_range`` (Hz), harmonic numbers
``H`` (always including 1) drawn from ``1..max_harmonic``, ``a_h`` uniform in [0.2, 1]
divided by ``h``, phases uniform, peak amplitude ``A`` uniform in ``amplitude_range``.
Everything is drawn from ``numpy.random.default_rng(seed)``: one seed, one suite.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from onn_jax._src.gaits.walk import nao_walk, steady_cycles
from onn_jax._src.network import BIPED_JOINTS

WALKING_SETTINGS = (  # (step length m, step period s): slow to fast
    (0.02, 0.60),
    (0.03, 0.50),
    (0.04, 0.50),
    (0.05, 0.45),
    (0.06, 0.40),
)


@dataclasses.dataclass(frozen=True)
class Pattern:
    """One teaching signal ``y (T,)`` at times ``t (T,)`` (s), with its period (s)."""

    name: str
    kind: str  # "walking" or "random"
    t: np.ndarray
    y: np.ndarray
    period: float
    harmonics: tuple[int, ...] = ()


def pattern_suite(
    seed: int = 0,
    *,
    walking_settings=WALKING_SETTINGS,
    num_random: int = 70,
    max_harmonic: int = 4,
    max_components: int = 3,
    freq_range: tuple[float, float] = (0.5, 2.0),
    amplitude_range: tuple[float, float] = (0.2, 1.0),
    num_cycles: int = 3,
    dt: float = 0.01,
) -> list[Pattern]:
    """``len(walking_settings) * 6 + num_random`` named patterns (100 by default)."""
    if not 1 <= max_components <= max_harmonic:
        raise ValueError(
            f"need 1 <= max_components <= max_harmonic, got {max_components}, "
            f"{max_harmonic}"
        )
    lo, hi = freq_range
    if not 0 < lo <= hi:
        raise ValueError(f"freq_range must satisfy 0 < low <= high, got {freq_range}")
    patterns = []
    for length, period in walking_settings:
        gait = nao_walk(
            step_length=length, step_period=period, dt=dt, num_cycles=num_cycles
        )
        t, joints = steady_cycles(gait)
        speed = length / period
        for j, name in enumerate(BIPED_JOINTS):
            patterns.append(
                Pattern(
                    f"walk_{speed:.3f}mps_{name}",
                    "walking",
                    t,
                    joints[:, j],
                    gait.period,
                )
            )
    rng = np.random.default_rng(seed)
    for i in range(num_random):
        f0 = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        extra = (
            rng.choice(
                np.arange(2, max_harmonic + 1),
                rng.integers(0, max_components),
                replace=False,
            )
            if max_harmonic > 1
            else np.array([], int)
        )
        harmonics = tuple(sorted({1, *(int(h) for h in extra)}))
        period = 1.0 / f0
        t = np.arange(round(num_cycles * period / dt)) * dt
        y = np.zeros_like(t)
        for h in harmonics:
            a = rng.uniform(0.2, 1.0) / h
            y += a * np.sin(2 * np.pi * h * f0 * t + rng.uniform(0, 2 * np.pi))
        y *= rng.uniform(*amplitude_range) / np.max(np.abs(y))
        y += rng.uniform(-0.3, 0.3)
        patterns.append(Pattern(f"random_{i:03d}", "random", t, y, period, harmonics))
    return patterns
