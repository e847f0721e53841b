"""O-function, Phi, Psi and the Euler step of Eq. 1-4 against closed forms and sines."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import onn_jax as oj
from onn_jax._src.neuron import O_FUNCTION_MAX_ERROR

HALF_PI = math.pi / 2


def away_from_boundaries(c, margin=1e-3):
    """Mask of phases at least ``margin`` from a multiple of pi (half-period edges)."""
    r = np.mod(c, math.pi)
    return (r > margin) & (r < math.pi - margin)


def test_o_function_is_a_sine_for_any_phase():
    c = np.linspace(-60.0, 60.0, 240_001)
    a = np.random.default_rng(0).uniform(-3, 3, c.shape)
    err = np.abs(np.asarray(oj.neuron.o_function(a, c)) - a * np.sin(c))
    # float32 phase rounding at |c| = 60 adds ~4e-6 rad.
    assert np.all(err <= O_FUNCTION_MAX_ERROR * np.abs(a) + 2e-5)
    unit = np.abs(np.asarray(oj.neuron.o_function(1.0, c)) - np.sin(c))
    assert 0.019 < unit.max() <= 0.0196 + 2e-5  # the bound is tight (at the half edges)


def test_printed_sign_rule_fails_where_the_half_period_rule_holds():
    c = np.linspace(2 * math.pi + 0.1, 3 * math.pi - 0.1, 101)  # sin(c) > 0 here
    x = np.mod(c, 2 * math.pi)
    phi = np.where(x < math.pi, (x - HALF_PI) ** 2, (x - 3 * HALF_PI) ** 2)
    printed = -np.sign(c) * (1 - phi * (0.5 - phi * 0.0416))  # |c| > pi branch of Eq. 5
    assert np.all(printed < 0)
    assert np.all(np.asarray(oj.neuron.o_function(1.0, c)) > 0)


def test_phi_and_psi_ranges_and_period():
    x = np.linspace(-40.0, 40.0, 100_001)
    p, ph = np.asarray(oj.neuron.psi(x)), np.asarray(oj.neuron.phi(x))
    assert p.min() >= -HALF_PI - 1e-6 and p.max() <= HALF_PI + 1e-6
    assert ph.min() >= 0 and ph.max() <= HALF_PI**2 + 1e-5
    np.testing.assert_allclose(ph, p * p, rtol=1e-6)
    ok = away_from_boundaries(x)
    np.testing.assert_allclose(
        np.asarray(oj.neuron.phi(x + 2 * math.pi))[ok], ph[ok], atol=2e-5
    )
    # Psi is x - pi/2 on the first half period, x - 3 pi/2 on the second (Eq. 16).
    np.testing.assert_allclose(np.asarray(oj.neuron.psi(1.0)), 1.0 - HALF_PI, atol=1e-6)
    np.testing.assert_allclose(
        np.asarray(oj.neuron.psi(4.0)), 4.0 - 3 * HALF_PI, atol=1e-6
    )


def test_derivative_matches_eq15_cosine_and_finite_differences():
    c = np.linspace(-20.0, 20.0, 4001)
    c = c[away_from_boundaries(c)]
    a = 1.7
    grad = jax.vmap(jax.grad(oj.neuron.o_function, argnums=1), in_axes=(None, 0))(a, c)
    np.testing.assert_allclose(
        grad, oj.neuron.o_function_dc(a, c), rtol=1e-5, atol=1e-5
    )
    # d/dc of the 4th-order cosine is within 0.075 |a| of a cos(c).
    assert np.max(np.abs(np.asarray(grad) - a * np.cos(c))) < 0.075 * a
    grad_a = jax.vmap(jax.grad(oj.neuron.o_function, argnums=0), in_axes=(None, 0))(
        a, c
    )
    np.testing.assert_allclose(grad_a, oj.neuron.o_function(1.0, c), rtol=1e-6)
    with jax.enable_x64(True):
        for c0 in (-13.3, -2.0, 0.7, 5.0, 31.1):
            check_grads(oj.neuron.o_function, (a, c0), order=2, modes=("fwd", "rev"))


def run_neuron(
    num_steps, v1, v2, *, dt, T1, T2, a0=1.0, b0=None, pa=None, pb=None, pc=None
):
    """Scan neuron_step; returns stacked NeuronState (T + 1,) including the start."""
    zeros = jnp.zeros(num_steps)
    pa, pb, pc = (zeros if p is None else jnp.asarray(p) for p in (pa, pb, pc))
    b0 = v1 if b0 is None else b0
    init = oj.neuron.NeuronState(jnp.float32(a0), jnp.float32(b0), jnp.float32(v2))

    def body(s, inp):
        nxt = oj.neuron.neuron_step(
            s, v1, dt=dt, T1=T1, T2=T2, pa=inp[0], pb=inp[1], pc=inp[2]
        )
        return nxt, nxt

    _, traj = jax.lax.scan(body, init, (pa, pb, pc))
    return jax.tree.map(lambda x0, xs: jnp.concatenate([x0[None], xs]), init, traj)


DT, T1, T2, V1, V2 = 0.01, 5.0, 0.2, 2 * math.pi, 2.0


def pulse(num_steps, start, stop, height):
    p = np.zeros(num_steps, np.float32)
    p[start:stop] = height
    return p


def test_init_is_eq4_and_unperturbed_run_is_linear_phase():
    s = oj.neuron.neuron_init(V1, V2)
    assert (float(s.a), float(s.b), float(s.c)) == (1.0, pytest.approx(V1), 2.0)
    traj = run_neuron(500, V1, V2, dt=DT, T1=T1, T2=T2)
    np.testing.assert_array_equal(traj.a, 1.0)
    np.testing.assert_allclose(traj.b, V1, rtol=1e-7)
    k = np.arange(501)
    np.testing.assert_allclose(traj.c, V2 + V1 * k * DT, rtol=1e-5)


def test_fig2a_pa_pulse_changes_amplitude_then_it_returns():
    n = 800
    traj = run_neuron(n, V1, V2, dt=DT, T1=T1, T2=T2, pa=pulse(n, 100, 150, 4.0))
    a = np.asarray(traj.a)
    assert a[150] > 1.2  # raised during the pulse
    assert abs(a[-1] - 1.0) < 1e-6  # back on the limit cycle a0 = 1
    # Near a0 the deviation shrinks by exactly the linearised factor 1 - 2 T1 dt a step.
    dev = a[200:210] - 1.0  # about 1e-3: linear, yet far above float32 rounding
    np.testing.assert_allclose(dev[1:] / dev[:-1], 1 - 2 * T1 * DT, rtol=5e-3)
    np.testing.assert_allclose(traj.b, V1, rtol=1e-7)  # frequency untouched


def test_fig2b_pb_pulse_changes_frequency_then_it_returns():
    n = 800
    traj = run_neuron(n, V1, V2, dt=DT, T1=T1, T2=T2, pb=pulse(n, 100, 150, 20.0))
    b = np.asarray(traj.b)
    assert b[150] > V1 + 1.0
    assert abs(b[-1] - V1) < 1e-4
    dev = b[185:195] - V1  # about 1e-2 rad/s
    np.testing.assert_allclose(dev[1:] / dev[:-1], 1 - 2 * T2 * V1**2 * DT, rtol=5e-3)
    # The phase gained while b was high stays: sum of (b - v1) dt.
    gained = np.sum((b[:-1] - V1) * DT)
    c_dev = np.asarray(traj.c) - (V2 + V1 * np.arange(n + 1) * DT)
    np.testing.assert_allclose(c_dev[-1], gained, rtol=1e-3)


def test_fig2c_pc_pulse_shifts_phase_permanently_by_its_area():
    n = 600
    p = pulse(n, 100, 150, 0.02)
    traj = run_neuron(n, V1, V2, dt=DT, T1=T1, T2=T2, pc=p)
    c_dev = np.asarray(traj.c) - (V2 + V1 * np.arange(n + 1) * DT)
    np.testing.assert_allclose(c_dev[:101], 0.0, atol=2e-5)
    np.testing.assert_allclose(c_dev[200:], p.sum(), atol=5e-5)  # 1 rad, for good
    np.testing.assert_array_equal(traj.a, 1.0)


@pytest.mark.parametrize("a0", [0.2, 0.6, 1.8])
def test_fig3_amplitude_converges_to_limit_cycle_at_first_order(a0):
    """Euler of da/dt = T1 (1 - a^2) a against its exact solution, errors O(dt)."""
    horizon = 1.0
    errors = []
    for dt in (0.004, 0.002, 0.001):
        n = round(horizon / dt)
        traj = run_neuron(n, V1, V2, dt=dt, T1=T1, T2=T2, a0=a0)
        t = np.arange(n + 1) * dt
        exact = 1 / np.sqrt(1 + (1 / a0**2 - 1) * np.exp(-2 * T1 * t))
        errors.append(np.max(np.abs(np.asarray(traj.a, np.float64) - exact)))
    assert errors[-1] < 5e-3
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(rates, 1.0, atol=0.15)
    traj = run_neuron(1000, V1, V2, dt=DT, T1=T1, T2=T2, a0=a0, b0=0.5 * V1)
    assert abs(float(traj.a[-1]) - 1) < 1e-5 and abs(float(traj.b[-1]) - V1) < 1e-3
