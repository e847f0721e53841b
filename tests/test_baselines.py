"""PCPG and CDS-ODS against closed forms and the behaviour the literature reports."""

import jax
import numpy as np
import pytest

from onn_jax._src.baselines.cds_ods import (
    CDSODSConfig,
    cds_ods_init,
    cds_ods_learn,
    fundamental,
)
from onn_jax._src.baselines.online import periodic_table, rk4_step, teach
from onn_jax.baselines import PCPGConfig, pcpg_init, pcpg_learn


def test_rk4_is_fourth_order():
    # Rotation at 1 rad/s: the exact flow is known. Halving h divides the error by 16.
    def f(t, s):
        x, y = s
        return (-y, x)

    def error(h):
        s = (np.float64(1.0), np.float64(0.0))
        for k in range(round(10.0 / h)):
            s = rk4_step(f, k * h, s, h)
        return np.hypot(s[0] - np.cos(10.0), s[1] - np.sin(10.0))

    ratio = error(0.2) / error(0.1)
    assert 14 < ratio < 18, ratio


def test_periodic_table_runs_on_past_the_record():
    period, w = 0.8, 2 * np.pi / 0.8
    t = np.arange(0, 2 * period, 0.01)
    table = periodic_table(
        t, 0.2 + 0.5 * np.sin(w * t) + 0.1 * np.cos(3 * w * t), period
    )
    for tq in (0.123, 7.77, 123.4):
        y, yd, ydd = (float(v) for v in teach(table, tq))
        c1, s1, c3, s3 = (
            np.cos(w * tq),
            np.sin(w * tq),
            np.cos(3 * w * tq),
            np.sin(3 * w * tq),
        )
        assert y == pytest.approx(0.2 + 0.5 * s1 + 0.1 * c3, abs=2e-4)
        assert yd == pytest.approx(0.5 * w * c1 - 0.3 * w * s3, abs=5e-3 * w)
        assert ydd == pytest.approx(-0.5 * w**2 * s1 - 0.9 * w**2 * c3, abs=2e-2 * w**2)
    with pytest.raises(ValueError, match="less than one period"):
        periodic_table(t[:50], t[:50], period)


CLASSIC_W = np.array([15.0, 30.0, 45.0])


@pytest.fixture(scope="module")
def classic():
    """The classic three-harmonic teaching signal of Righetti et al."""
    period = 2 * np.pi / 15
    t = np.arange(0, 3 * period, 0.002)
    y = 0.8 * np.sin(15 * t) + np.cos(30 * t) - 1.4 * np.sin(45 * t)
    return periodic_table(t, y, period)


def _pcpg(table, omega0, seconds):
    cfg = PCPGConfig()
    epochs = round(seconds / float(table.period))
    state, t_end, curve = jax.jit(
        lambda s: pcpg_learn(cfg, s, table, epochs=epochs, steps_per_period=420)
    )(pcpg_init(omega0))
    _, _, test = jax.jit(
        lambda s: pcpg_learn(cfg, s, table, t0=t_end, epochs=20, learn=False)
    )(state)
    return state, np.asarray(curve), float(np.sqrt(np.mean(np.asarray(test) ** 2)))


def test_pcpg_learns_the_classic_frequencies_from_good_starts(classic):
    # Within 300 s of simulated time from frequencies near the harmonics.
    state, curve, test = _pcpg(classic, [12.0, 27.0, 48.0], 300.0)
    np.testing.assert_allclose(np.asarray(state.omega), CLASSIC_W, atol=0.05)
    assert curve[-1] < 0.01 < curve[0]
    assert test < 0.01  # frozen, it keeps reproducing the signal


def test_pcpg_fails_from_bad_starts(classic):
    # All three start far below the fundamental: they never reach 30 and 45 rad/s,
    # the weakness Table II measures.
    state, curve, test = _pcpg(classic, [5.0, 6.0, 7.0], 300.0)
    found = np.min(np.abs(np.asarray(state.omega)[:, None] - CLASSIC_W), axis=0)
    assert found.max() > 5.0
    assert test > 0.5 and curve[-1] > 0.5


def test_pcpg_frozen_hopf_oscillator_is_a_cosine():
    # On its limit cycle a Hopf oscillator from (1, 0) is x = cos(omega t): the frozen
    # generator with alpha = 1 reproduces cos exactly up to RK4's error.
    omega = 9.0
    period = 2 * np.pi / omega
    t = np.arange(0, 2 * period, 0.001)
    table = periodic_table(t, np.cos(omega * t), period)
    state = pcpg_init([omega])._replace(alpha=np.ones(1, np.float32))
    _, _, err = pcpg_learn(
        PCPGConfig(num_oscillators=1), state, table, epochs=10, learn=False
    )
    assert float(np.max(err)) < 1e-3


def _signal(period=1.0):
    w = 2 * np.pi / period
    t = np.arange(0, 3 * period, 0.01)
    y = (
        0.3
        + 0.5 * np.sin(w * t)
        + 0.2 * np.cos(2 * w * t + 0.4)
        + 0.1 * np.sin(3 * w * t)
    )
    return periodic_table(t, y, period), w


def test_cds_ods_finds_the_fundamental_and_reproduces_the_signal():
    table, w = _signal(1.0)
    cfg = CDSODSConfig(coupling=5.0)  # the comparison's setting
    state, t_end, curve = jax.jit(lambda s: cds_ods_learn(cfg, s, table, epochs=100))(
        cds_ods_init(cfg, [5.0, 13.0, 20.0])
    )
    big_omega, _ = fundamental(cfg, state)
    assert float(big_omega) == pytest.approx(w, rel=2e-3)
    assert float(state.alpha_c) == pytest.approx(0.3, abs=5e-3)  # the offset
    _, _, test = jax.jit(
        lambda s: cds_ods_learn(cfg, s, table, t0=t_end, epochs=10, learn=False)
    )(state)
    amplitude = 0.5  # about (max - min) / 2 of the signal
    assert np.max(np.asarray(test)) < 0.06 * amplitude
    assert curve[0] > 0.2 * amplitude  # it did learn


def test_cds_ods_ignores_an_oscillator_that_captures_the_offset():
    cfg = CDSODSConfig()
    state = cds_ods_init(cfg, [0.01, 6.3, 12.6])._replace(
        alpha=np.array([0.9, 0.5, 0.1], np.float32)
    )
    assert float(fundamental(cfg, state)[0]) == pytest.approx(6.3)


def test_baseline_configs_reject_bad_values():
    with pytest.raises(ValueError, match="eps"):
        PCPGConfig(eps=0.0)
    with pytest.raises(ValueError, match="forgetting"):
        CDSODSConfig(forgetting=1.5)
    with pytest.raises(ValueError, match="omega0"):
        cds_ods_init(CDSODSConfig(), [1.0, 2.0])
