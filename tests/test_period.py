"""Period detection on gait-like recordings: the right period at any sample rate, never
a multiple or a fraction, fast on long records."""

import math

import jax
import numpy as np
import pytest

import onn_jax as oj
from onn_jax._src.gaits.synthetic import gait_like
from onn_jax.fitness import harmonic_spectrum
from onn_jax.gaits import (
    Trajectory,
    detect_period,
    estimate_period,
    load_trajectory,
    resample,
    save_trajectory,
)

RATES = (50, 60, 100, 120, 200, 250)


@pytest.mark.parametrize("rate", RATES)
def test_the_period_at_any_rate_within_half_a_percent(rate):
    """Strides that are not whole numbers of samples, 2 to 10 cycles, any start phase,
    a partial last cycle and 1% noise: within 0.5% every time."""
    for period in (1.18, 0.937, 1.3333):
        for cycles in (2.3, 3.7, 6.1, 10.4):
            for seed in range(2):
                t, y, truth = gait_like(rate, period, cycles, seed)
                found = estimate_period(t, y)
                assert found.seconds is not None, (rate, period, cycles, seed)
                err = abs(found.seconds / truth - 1)
                assert err < 0.005, (rate, period, cycles, seed, found)
                assert found.confidence > 0.8
                assert found.cycles == pytest.approx(len(t) / rate / found.seconds)


@pytest.mark.parametrize("rate", (50, 100, 250))
def test_with_stride_jitter_never_a_multiple_or_a_fraction(rate):
    """Cycle to cycle jitter of 2%: the strides have no single period, so the
    estimate can only match the record's mean stride to within what the jitter of
    its few cycles allows, about 2% / sqrt(cycles); and never a multiple or a
    fraction of it."""
    for period in (1.18, 0.937):
        for cycles in (2.3, 3.7, 6.1, 10.4):
            for seed in range(3):
                t, y, truth = gait_like(rate, period, cycles, seed, jitter=0.02)
                found = estimate_period(t, y)
                bound = 0.005 + 2 * 0.02 / math.sqrt(cycles)
                err = abs(found.seconds / truth - 1)
                assert err < bound, (rate, period, cycles, seed, found, truth)


def test_the_autocorrelation_octave_trap_at_100_hz():
    """A 1.18 s stride at 100 Hz is not a whole number of samples: the old argmax of
    the autocorrelation took twice the period; the difference function does not,
    and the file loader reports it."""
    t, y, truth = gait_like(100, 1.18, 6.0, 0, noise=0.0)
    found, confidence = detect_period(t, y)
    assert found == pytest.approx(truth, rel=1e-3) and confidence > 0.95


def test_a_single_joint_and_pure_sines():
    t = np.arange(0, 5.0, 0.01)
    for period in (0.5, 0.77, 1.0, 2.4):
        found = estimate_period(t, np.sin(2 * np.pi * t / period + 0.4))
        assert found.seconds == pytest.approx(period, rel=1e-4)


def test_noise_and_short_records_have_no_period():
    rng = np.random.default_rng(0)
    t = np.arange(0, 10.0, 0.01)
    found = estimate_period(t, rng.standard_normal((len(t), 6)))
    assert found.seconds is None or found.confidence < 0.8
    assert estimate_period(t[:5], np.sin(t[:5])).seconds is None
    # Not two whole cycles: 1.5 periods in the record.
    short = np.arange(0, 1.5, 0.01)
    assert estimate_period(short, np.sin(2 * np.pi * short)).seconds is None


def test_a_two_million_row_recording():
    """A long recording at 1 kHz with noise (the lag search by FFT: a loop over every
    lag would take hours here)."""
    t, y, truth = gait_like(1000, 1.18, 2000 / 1.18, 3, noise=0.01)
    assert len(t) >= 1_999_000
    found = estimate_period(t, y)
    assert found.seconds == pytest.approx(truth, rel=0.005)


def test_the_loader_detects_before_resampling_and_keeps_it(tmp_path):
    t, y, truth = gait_like(100, 1.18, 5.5, 1)
    path = tmp_path / "walk.csv"
    save_trajectory(path, Trajectory(t, y))
    traj = load_trajectory(path)
    assert traj.period == pytest.approx(truth, rel=0.005)
    assert traj.period_confidence > 0.8
    fine = resample(traj, 0.01 / 3)
    assert fine.period == traj.period


def test_resampling_down_filters_out_what_the_new_grid_cannot_hold():
    rate = 1000
    t = np.arange(0, 4.0, 1 / rate)
    slow = np.sin(2 * np.pi * t)
    fast = 0.5 * np.sin(2 * np.pi * 180 * t)  # above the 50 Hz Nyquist of dt = 0.01
    traj = Trajectory(t, np.stack([slow + fast] * 6, 1))
    coarse = resample(traj, 0.01)
    # Without the low-pass filter, the 180 Hz tone aliases to 20 Hz at full amplitude.
    inner = slice(20, -20)  # away from the filter's edges
    err = coarse.values[inner, 0] - np.sin(2 * np.pi * coarse.t[inner])
    assert np.abs(err).max() < 0.05


def test_the_spectrum_shares_each_joints_variance_among_harmonics():
    t, y, truth = gait_like(100, 1.18, 6.0, 2, noise=0.0)
    share = harmonic_spectrum(t, y, truth, 8)
    assert share.shape == (6, 8) and np.all(share >= 0)
    assert np.all(share.sum(axis=1) <= 1 + 1e-9) and np.all(share.sum(axis=1) > 0.9)


def test_train_refuses_a_period_it_cannot_use():
    spec = oj.NetworkSpec.biped()
    t, y, _ = gait_like(100, 1.0, 3.0, 0, harmonics=3)
    t = t - t[0]
    config = oj.TrainConfig(num_particles=2, stages=(("bias", 1),))
    for bad in (-1.0, float("nan"), 2.0):  # negative, not finite, over half the record
        with pytest.raises(ValueError, match="period must be positive"):
            oj.train(jax.random.key(0), spec, t, y, config, period=bad)


def test_the_cli_finds_the_period_of_a_100_hz_recording_and_judges_honestly(
    tmp_path, capsys
):
    """`onn-jax train --trajectory REC.csv` on a 100 Hz recording: the right period
    with no option given; with a wrong --period the ratio to the yardstick shows it,
    since the yardstick is the better of the fits at the period in use and at the
    data's own."""
    import argparse
    import json

    from onn_jax._src import cli
    from onn_jax._src.gaits.signal import say_period

    t, y, truth = gait_like(100, 1.18, 4.6, 4, harmonics=3, noise=0.002)
    path = tmp_path / "rec.csv"
    save_trajectory(path, Trajectory(t, y))
    spec = oj.NetworkSpec.biped()
    args = argparse.Namespace(trajectory=str(path), period=None, fitness="rmse")
    signal = cli.load_teaching_signal(args, spec)
    assert signal.period == pytest.approx(truth, rel=0.005)
    assert signal.period_source == "detected" and "confidence" in say_period(signal)
    out = tmp_path / "wrong"
    argv = ["train", "--trajectory", str(path), "--out", str(out), "--quiet",
            "--particles", "8", "--stages", "bias:2,neurons:10", "--estimator", "none",
            "--period", f"{2 * truth:.6f}"]  # fmt: skip
    assert cli.main(argv) == 0, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["period_source"] == "given"
    assert metrics["yardstick_period_s"] == pytest.approx(truth, rel=0.005)
    assert metrics["yardstick_at_period_in_use_rad"] > 2 * metrics["yardstick_rmse_rad"]
    assert metrics["ratio_to_yardstick"] > 2
    assert "is not the data's" in capsys.readouterr().out


def _exact_cycles(cycles: int, rate: int = 100, joints: int = 6):
    """``cycles`` exact 1 s cycles at ``rate`` Hz: two harmonics a joint."""
    t = np.arange(cycles * rate) / rate
    phase = 2 * np.pi * t
    y = np.stack(
        [
            0.3 * np.sin(phase + k) + 0.05 * np.sin(2 * phase + 2 * k)
            for k in range(joints)
        ],
        axis=1,
    )
    return t, y


@pytest.mark.parametrize("cycles", (700, 50_000))
def test_the_period_of_a_long_record_to_1e4(cycles):
    """700 cycles (70,000 rows, past the lag search's 65,536) and 50,000 cycles (5
    million rows): the fit over c cycles is good only within about P / c of the
    period, so a search one sample wide lands on a side lobe (it gave 0.9951 s for
    700 cycles); the fundamental's phase over the whole record does not."""
    t, y = _exact_cycles(cycles, joints=2)
    found = estimate_period(t, y)
    assert found.seconds == pytest.approx(1.0, rel=1e-4)
    assert found.cycles == pytest.approx(cycles, rel=1e-4)
    assert found.confidence > 0.99


def test_the_yardstick_refines_a_detectors_wrong_period():
    """Handed a data period 0.5% off (the old detector's error on long records), the
    yardstick still fits at the period the record confirms, so a fit at the wrong
    period does not look optimal."""
    from onn_jax._src.report import yardstick

    t, y = _exact_cycles(700)
    fits, best = yardstick(t, y, 0.9951, 0.9951, 3)
    assert best == pytest.approx(1.0, rel=1e-6)
    # The search stops within 1e-7 P: a phase drift of at most 2 pi 700e-7 rad by
    # the end, an RMSE under 0.35 * 2 pi * 7e-5 / sqrt(3) < 1e-4 rad.
    assert float(np.sqrt(np.mean(fits[best] ** 2))) < 1e-4
    assert float(np.sqrt(np.mean(fits[0.9951] ** 2))) > 0.1


def test_the_cli_fits_a_700_cycle_record_as_its_first_four_cycles(tmp_path, capsys):
    """The same search (seed, swarm, stages) on 700 exact cycles and on four of them:
    the period to 1e-6 and the RMSE the same up to float32 rounding of sums 175
    times longer, which can move the swarm's choices (1%)."""
    import json

    from onn_jax._src import cli

    rmse = {}
    for cycles in (4, 700):
        path = tmp_path / f"rec{cycles}.csv"
        save_trajectory(path, Trajectory(*_exact_cycles(cycles)))
        out = tmp_path / f"out{cycles}"
        argv = ["train", "--trajectory", str(path), "--out", str(out), "--quiet",
                "--particles", "8", "--stages", "bias:2,neurons:10",
                "--estimator", "none"]  # fmt: skip
        assert cli.main(argv) == 0, capsys.readouterr().err
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["period_s"] == pytest.approx(1.0, rel=1e-6)
        rmse[cycles] = metrics["rmse_rad"]
    assert rmse[700] == pytest.approx(rmse[4], rel=0.01)
