"""Choosing the neurons a joint from the data, and training the network so sized."""

import math

import jax
import numpy as np
import pytest

import onn_jax as oj
from onn_jax._src.sizing import neurons_needed, sized_spec
from onn_jax.fitness import harmonic_fit
from onn_jax.training import TrainConfig, train


def harmonics(t, period, counts, seed=0):
    """One joint a count: that many harmonics of decreasing amplitude (the last at
    0.05 rad, far above any tolerance used here), a bias."""
    rng = np.random.default_rng(seed)
    cols = []
    for n in counts:
        h = np.arange(1, n + 1)
        amp = np.linspace(0.3, 0.05, n)
        phase = rng.uniform(-math.pi, math.pi, n)
        w = 2 * math.pi / period
        cols.append(0.2 + (amp * np.sin(w * h * t[:, None] + phase)).sum(1))
    return np.stack(cols, 1)


def test_each_joint_gets_the_harmonics_its_signal_has():
    """Exact sums of 1, 2, 4 and 6 harmonics: the fit of fewer misses at least the
    last one (0.05 / sqrt 2 rad RMS), the fit of as many is exact, so the count is
    found whatever the tolerance between the two."""
    t = np.arange(600) * 0.01
    y = harmonics(t, 1.2, (1, 2, 4, 6))
    for tol in (1e-6, 1e-3, 0.03):
        assert neurons_needed(t, y, 1.2, tolerance=tol).tolist() == [1, 2, 4, 6]
    # The cap binds: the joint of 6 gets 4.
    assert neurons_needed(t, y, 1.2, tolerance=1e-3, max_neurons=4).tolist() == [
        1, 2, 4, 4,
    ]  # fmt: skip


def test_noise_above_the_tolerance_stops_at_the_plateau():
    """White noise of 0.02 rad: no fit reaches 0.01 rad, and each harmonic past the
    signal's own removes only its share of the noise, 2 of T samples' variance; the
    plateau rule stops at the signal's count rather than at the cap."""
    t = np.arange(600) * 0.01
    y = harmonics(t, 1.2, (2, 3))
    y = y + 0.02 * np.random.default_rng(1).standard_normal(y.shape)
    assert neurons_needed(t, y, 1.2, tolerance=0.01).tolist() == [2, 3]


def test_the_sized_network_holds_its_bands_and_a_stable_euler_step():
    t = np.arange(600) * 0.01
    y = np.tile(harmonics(t, 1.2, (1, 2, 6)), (1, 2))  # six joints
    spec, per_joint = sized_spec(oj.NetworkSpec.biped(), t, y, 1.2, tolerance=1e-3)
    assert per_joint.tolist() == [1, 2, 6, 1, 2, 6]
    assert spec.neurons_per_joint == 6
    assert spec.v1_max >= 6.5 * 2 * math.pi / 1.2
    assert spec.T2 * spec.v1_max**2 * spec.dt < 1
    ratio = 0.01 / spec.dt
    assert ratio == pytest.approx(round(ratio)) and round(ratio) > 1
    assert spec.inter_edges == oj.NetworkSpec.biped().inter_edges
    assert len(spec.intra_edges) == 5
    # A network that already holds the bands keeps its step.
    small, _ = sized_spec(oj.NetworkSpec.biped(), t, y[:, :2].repeat(3, 1), 1.2)
    assert (small.neurons_per_joint, small.dt, small.v1_max) == (2, 0.01, 20.0)
    with pytest.raises(ValueError, match="tolerance"):
        neurons_needed(t, y, 1.2, tolerance=0.0)
    with pytest.raises(ValueError, match="max_neurons"):
        neurons_needed(t, y, 1.2, max_neurons=0)


@pytest.mark.slow
def test_training_an_auto_sized_network_reaches_its_optimum():
    """Five harmonics a joint (right leg lagging) and 0.01 rad of noise, a
    recording's floor: the sized network has 5 neurons, and the default training
    reaches within 1.10 times the bias + 5-harmonic optimum on two seeds.

    The optimum is a sum of sines and the network's neurons are O-functions, within
    2% of a sine (Eq. 5): their distortion above the fifth harmonic is out of every
    neuron's band. On this signal without noise it leaves 0.0021 rad however long
    the training, so against a floor far below that (0.003 rad of noise: 1.2 times)
    no network of O-neurons meets 1.10; at 0.01 rad it adds 1%."""
    t = np.arange(500) * 0.01
    left = harmonics(t, 1.25, (5, 4, 5), seed=2)
    y = np.concatenate([left, np.roll(left, 62, axis=0)], 1)
    y = y + 0.01 * np.random.default_rng(3).standard_normal(y.shape)
    spec, _ = sized_spec(oj.NetworkSpec.biped(), t, y, 1.25, tolerance=0.01)
    assert spec.neurons_per_joint == 5
    _, opt = harmonic_fit(t, y, 1.25, 5)
    for seed in range(2):
        r = train(jax.random.key(seed), spec, t, y, TrainConfig(), period=1.25)
        assert r.rmse <= 1.10 * np.sqrt(np.mean(opt**2)), r.rmse_per_joint / opt
