"""Training on recording-like gaits: the harmonic start and a fit near the least-squares
optimum on every seed, leader and follower joints alike."""

import math

import jax
import numpy as np
import pytest

import onn_jax as oj
from onn_jax._src.gaits.synthetic import gait_like
from onn_jax._src.training.config import TrainConfig
from onn_jax._src.training.driver import train
from onn_jax._src.training.problem import frequency_bands, harmonic_start, joint_bounds
from onn_jax.fitness import harmonic_fit
from onn_jax.gaits import estimate_period, recorded_walk, resample, source_of
from onn_jax.network import joints_to_params


def test_the_harmonic_start_is_the_least_squares_fit_as_neurons():
    """y = c + sum_h A_h sin(h omega t + phi_h) over whole cycles: the start is
    (A_h, h omega, phi_h) a neuron, c the bias and d = 0, to float64 rounding (the
    design's columns are orthogonal over whole cycles, so its condition number is
    sqrt(2) and the solve loses nothing)."""
    spec = oj.NetworkSpec.biped()
    period, n = 1.25, spec.neurons_per_joint
    t = np.arange(500) * 0.01  # four whole cycles
    rng = np.random.default_rng(0)
    amp = rng.uniform(0.05, 0.4, (6, n))
    phase = rng.uniform(-math.pi, math.pi, (6, n))
    phase[0, 0] = math.pi - 1e-9  # wraps to the box's other end only past pi
    bias = rng.uniform(-0.3, 0.3, 6)
    h = np.arange(1, n + 1)
    y = bias + np.einsum(
        "jh,tjh->tj", amp, np.sin(2 * math.pi / period * h * t[:, None, None] + phase)
    )
    bands = frequency_bands(spec, TrainConfig(), t, y, period)
    start = harmonic_start(spec, t, y, period, joint_bounds(spec, y, bands))
    neurons = start[:, : 3 * n].reshape(6, n, 3)
    np.testing.assert_allclose(neurons[..., 0], amp, rtol=1e-9)
    np.testing.assert_allclose(neurons[..., 1], 2 * math.pi / period * h + 0 * amp)
    # Box arithmetic is float32 (joint_bounds): phases agree to its rounding of pi.
    np.testing.assert_allclose(neurons[..., 2], phase, atol=4 * math.pi * 2**-24)
    np.testing.assert_allclose(start[:, 3 * n], bias, atol=1e-12)
    np.testing.assert_array_equal(start[:, 3 * n + 1], 0.0)


def test_the_harmonic_start_stays_in_its_box():
    """Amplitudes beyond the box are clipped to it, phases wrapped into it."""
    spec = oj.NetworkSpec.single_joint(2)
    t = np.arange(400) * 0.01
    y = (0.5 * np.sin(2 * math.pi * t + 3.0) + 0.1)[:, None]
    box = joint_bounds(spec, y, [(1.0, 20.0), (20.0, 40.0)])
    lower, upper = (np.asarray(x) for x in box[:2])
    tight = oj.pso.Bounds(
        lower, np.where(np.arange(lower.shape[1]) == 0, 0.2, upper), box[2]
    )
    start = harmonic_start(spec, t, y, 1.0, tight)
    assert start[0, 0] == pytest.approx(0.2)  # clipped: the fit's amplitude is 0.5
    assert start[0, 4] == pytest.approx(20.0)  # the second harmonic's band starts there
    assert np.all(start >= lower - 1e-6) and np.all(start <= np.maximum(upper, 0.2))


def test_zero_iterations_return_the_start_or_better():
    """With no iterations the result is the best of the drawn swarm, and with the
    harmonic start that is at most the start's own Eq. 11 RMSE (within the float32
    rounding of a mean over T steps); uniform draws are far worse."""
    t, y, _ = gait_like(100, 1.18, 4.2, 3, noise=0.005)
    period = estimate_period(t, y).seconds
    spec = oj.NetworkSpec.biped()
    none = TrainConfig(num_particles=8, stages=(("bias", 0),))
    seeded = train(jax.random.key(0), spec, t, y, none, period=period)
    bands = frequency_bands(spec, none, t, y, period)
    start = harmonic_start(spec, t, y, period, joint_bounds(spec, y, bands))
    params = joints_to_params(spec, start)
    own = np.sqrt(np.mean((np.asarray(oj.closed_form(spec, params, t)) - y) ** 2))
    assert seeded.rmse <= own * (1 + len(t) * 2**-24)
    _, opt = harmonic_fit(t, y, period, 3)
    # The O-function is within 2% of a sine: the start is near, not at, the optimum.
    assert seeded.rmse < 1.5 * np.sqrt(np.mean(opt**2))
    drawn = train(
        jax.random.key(0), spec, t, y, TrainConfig(num_particles=8,
        stages=(("bias", 0),), init="random"), period=period,
    )  # fmt: skip
    assert drawn.rmse > 3 * seeded.rmse
    with pytest.raises(ValueError, match="init"):
        TrainConfig(init="lsq")


@pytest.mark.slow
@pytest.mark.parametrize("jitter", (0.0, 0.02))
def test_default_training_reaches_the_optimum_on_every_seed(jitter):
    """The acceptance figure of a real recording: default ``train`` (64 particles, 3
    neurons a joint) within 1.25 times the bias + 3-harmonic least-squares optimum of
    the period in use on every seed, leaders and followers, and 1.10 at the median;
    with 2% stride jitter the optimum is the best single-period fit."""
    t, y, _ = gait_like(100, 1.05, 6.3, 12, noise=0.005, jitter=jitter)
    period = estimate_period(t, y).seconds
    spec = oj.NetworkSpec.biped()
    _, opt = harmonic_fit(t, y, period, 3)
    ratios = []
    for seed in range(3):
        r = train(jax.random.key(seed), spec, t, y, TrainConfig(), period=period)
        assert np.all(r.rmse_per_joint <= 1.25 * opt), (seed, r.rmse_per_joint / opt)
        ratios.append(r.rmse / np.sqrt(np.mean(opt**2)))
    assert np.median(ratios) <= 1.10, ratios


def test_recorded_walks_load_with_the_period_of_their_annotated_strides():
    """The detected period against the heel strikes that the dataset's annotators
    marked (gaitkit's ground truth): within 2% of the mean annotated stride of one
    side, where consecutive strikes of a side are a stride apart."""
    gaitkit = pytest.importorskip("gaitkit")
    for name in ("healthy", "parkinson"):
        rec = recorded_walk(name)
        truth = gaitkit.load_example(name)["ground_truth"]["hs_frames"]
        strides = [
            np.diff(frames).mean() / source_of(name)["fps"]
            for frames in truth.values()
            if len(frames) >= 2 and np.all(np.diff(frames) > 100)  # one a stride
        ]
        assert strides and any(abs(rec.period / s - 1) < 0.02 for s in strides), (
            name, rec.period, strides,
        )  # fmt: skip
        assert rec.values.shape[1] == 6 and np.all(np.abs(rec.values) < math.pi)
    with pytest.raises(ValueError, match="unknown recording"):
        recorded_walk("marathon")


def test_a_missing_gaitkit_is_one_clear_line(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "gaitkit", None)
    with pytest.raises(ImportError, match=r"onn-jax\[recordings\]"):
        recorded_walk("healthy")


@pytest.mark.slow
def test_default_training_on_a_recorded_walk_reaches_its_optimum():
    """A healthy adult's recorded walk (2.3 strides at 150 Hz, resampled to the
    network's step): every joint within 1.25 and the whole within 1.10 times the
    bias + 3-harmonic optimum, on two seeds."""
    pytest.importorskip("gaitkit")
    spec = oj.NetworkSpec.biped()
    rec = recorded_walk("healthy")
    walk = resample(rec, spec.dt)
    _, opt = harmonic_fit(walk.t, walk.values, rec.period, 3)
    for seed in range(2):
        r = train(jax.random.key(seed), spec, walk.t, walk.values, period=rec.period)
        assert np.all(r.rmse_per_joint <= 1.25 * opt), r.rmse_per_joint / opt
        assert r.rmse <= 1.10 * np.sqrt(np.mean(opt**2))


@pytest.mark.slow
def test_cli_trains_an_auto_sized_network_on_the_mean_cycle(tmp_path, capsys):
    """`onn-jax train --neurons auto --ensemble` on a recording-like file: the mean
    cycle, the network sized by the harmonic fits, both said and recorded."""
    import json

    from onn_jax import cli
    from onn_jax.gaits import Trajectory, save_trajectory

    t, y, _ = gait_like(100, 1.18, 4.3, 4, noise=0.005)
    path = str(tmp_path / "walk.csv")
    save_trajectory(path, Trajectory(t, y))
    out = str(tmp_path / "run")
    argv = ["train", "--trajectory", path, "--out", out, "--neurons", "auto",
            "--max-neurons", "4", "--ensemble", "--particles", "4",
            "--stages", "bias:2,neurons:4"]  # fmt: skip
    assert cli.main(argv) == 0
    said = capsys.readouterr().out
    assert "the mean of its whole cycles" in said and "--neurons auto" in said
    with open(f"{out}/metrics.json") as f:
        metrics = json.load(f)["config"]
    needed = metrics["neurons_needed"]
    assert len(needed) == 6 and metrics["neurons_per_joint"] == max(needed) <= 4
    # Eight harmonics of up to 0.3 rad: a joint needs more than one neuron.
    assert max(needed) > 1 and metrics["train_config"]["init"] == "harmonic"
