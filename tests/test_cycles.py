"""Whole cycles and the ensemble cycle of a recording; a constant offset is the
bias's to learn."""

import math

import jax
import numpy as np
import pytest

import onn_jax as oj
from onn_jax.fitness import harmonic_fit
from onn_jax.gaits import (
    Trajectory,
    TrajectoryError,
    cycle_starts,
    ensemble_cycle,
    trim_cycles,
)
from onn_jax.training import TrainConfig, train


def cycle(s):
    """One cycle of a gait-like joint at phase ``s`` in [0, 1): the fundamental
    ``sin(2 pi s)`` (phase zero at s = 0) and two harmonics."""
    x = 2 * math.pi * s
    return 0.4 * np.sin(x) + 0.12 * np.sin(2 * x + 0.8) + 0.05 * np.cos(3 * x)


def record(period=1.1, start=0.37, seconds=5.0, rate=100.0, noise=0.0, seed=0):
    t = np.arange(round(seconds * rate)) / rate
    s = (t + start * period) / period  # the record begins at phase `start`
    y = np.stack([cycle(s), 0.5 * cycle(s + 0.5), 0.2 * cycle(s)], 1)
    y = y + noise * np.random.default_rng(seed).standard_normal(y.shape)
    return Trajectory(t, y, ("a", "b", "c"), period, 1.0)


def test_cycle_starts_are_the_fundamentals_phase_zero():
    """The record begins 0.37 cycles in: the first start is 0.63 periods later, and
    the others follow a period apart, up to the last whole cycle."""
    traj = record()
    starts = cycle_starts(traj)
    np.testing.assert_allclose(starts[0], 0.63 * 1.1, atol=1e-9)
    np.testing.assert_allclose(np.diff(starts), 1.1, atol=1e-9)
    assert starts[-1] <= traj.t[-1] + 1e-9 and starts[-1] + 1.1 > traj.t[-1]


def test_trimming_keeps_the_whole_cycles_only():
    traj = record()
    whole = trim_cycles(traj)
    k = len(cycle_starts(traj)) - 1  # whole cycles: 3 of the 4.5 recorded
    assert k == 3
    assert len(whole.t) == pytest.approx(k * 1.1 * 100, abs=1)
    assert whole.t[0] == 0.0 and whole.period == 1.1
    # It starts at phase zero: the first sample is within one step of cycle(0).
    step_change = 0.4 * 2 * math.pi / 1.1 * 0.01 + 0.2
    assert abs(whole.values[0, 0] - cycle(0.0)) < step_change


def test_the_ensemble_cycle_averages_the_noise_away():
    """Exact cycles: the mean equals the cycle to linear interpolation's error,
    h^2 / 8 max|y''| with h the sample step; with noise of sigma 0.05 between
    cycles the mean's error is about sigma / sqrt(K) (K = 9 whole cycles here)."""
    exact = record(seconds=11.0)
    mean = ensemble_cycle(exact)
    m = (len(mean.t) - 1) // 2  # two cycles and the closing sample
    assert m == 110 and mean.period == 1.1 and mean.t[-1] == pytest.approx(2.2)
    truth = np.stack([cycle(mean.t[:m] / 1.1), 0.5 * cycle(mean.t[:m] / 1.1 + 0.5),
                      0.2 * cycle(mean.t[:m] / 1.1)], 1)  # fmt: skip
    curvature = (2 * math.pi / 1.1) ** 2 * (0.4 + 4 * 0.12 + 9 * 0.05)
    bound = 0.01**2 / 8 * curvature + 1e-12
    np.testing.assert_allclose(mean.values[:m], truth, atol=bound)
    np.testing.assert_array_equal(mean.values[m : 2 * m], mean.values[:m])  # again
    np.testing.assert_array_equal(mean.values[-1], mean.values[0])  # closed
    noisy = ensemble_cycle(record(seconds=11.0, noise=0.05, seed=1))
    err = np.sqrt(np.mean((noisy.values[:m] - truth) ** 2))
    assert err < 2 * 0.05 / math.sqrt(9)  # a chi-square of 330 values: 2x is ample
    assert err > 0.5 * 0.05 / math.sqrt(9)  # and it is an average, not a copy


def test_too_short_or_without_a_period_is_a_clear_error():
    with pytest.raises(TrajectoryError, match="no whole cycle"):
        trim_cycles(record(seconds=1.0))
    with pytest.raises(TrajectoryError, match="no period"):
        trim_cycles(Trajectory(np.arange(10.0), np.zeros((10, 1)), ("a",)))
    with pytest.raises(ValueError, match="repeats"):
        ensemble_cycle(record(), repeats=0)


def test_a_constant_offset_is_learnt_by_the_bias():
    """A joint recorded around 1.4 rad (a hip measured from the vertical, say)
    trains as well as the same joint around 0: the harmonic fit and the bias's box
    move with the offset."""
    spec = oj.NetworkSpec.biped()
    traj = record(seconds=4.4)
    y = np.concatenate([traj.values, traj.values[:, ::-1]], 1)
    shifted = y + np.array([1.4, 0, 0, -0.9, 0, 0])
    _, opt = harmonic_fit(traj.t, y, 1.1, 3)
    small = TrainConfig(num_particles=16, stages=(("bias", 10), ("neurons", 60)))
    for data in (y, shifted):
        r = train(jax.random.key(0), spec, traj.t, data, small, period=1.1)
        assert np.all(r.rmse_per_joint < 0.02), r.rmse_per_joint
    assert np.allclose(opt, harmonic_fit(traj.t, shifted, 1.1, 3)[1], atol=1e-12)
