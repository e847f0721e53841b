"""Natural gradients: closed forms, eNAC convergence, covariance, optax composition."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
import scipy.linalg

import onn_jax as oj
from onn_jax._src import natural_gradient as ng
from onn_jax._src import policy
from onn_jax._src.network import closed_form_unbatched

from compiles import count_compiles
from numerics import (
    U32,
    U64,
    assert_solves,
    backward_bound,
    backward_error,
    forward_bound,
    joint_system,
    joint_systems,
)

SIGMA = 0.3


@pytest.fixture(scope="module")
def linear():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(40, 5)).astype(np.float32)
    theta = rng.normal(size=5).astype(np.float32)
    y = rng.normal(size=40).astype(np.float32)
    a_j = jnp.asarray(a)

    def mean_fn(th):
        return a_j @ th

    return mean_fn, a, theta, y


def exact_linear(a, theta, y, sigma):
    a, theta, y = (np.asarray(x, np.float64) for x in (a, theta, y))
    return 2 * sigma**2 * np.linalg.solve(a.T @ a, a.T @ (y - a @ theta))


# One joint of 3 O-neurons, Eq. 11 as a function of the flat parameters (d = 10).
SPEC = oj.NetworkSpec.single_joint(3, M1=10.0)
T_GRID = oj.network.time_grid(SPEC, 200)


def onn_mean(theta):
    params = oj.unravel_params(SPEC, theta)
    return closed_form_unbatched(SPEC, params, T_GRID)[:, 0]


def onn_target():
    true = oj.ONNParams(
        w=jnp.array([[0.8, 0.3, -0.2]]),
        v1=jnp.array([[2 * math.pi, 4 * math.pi, 6 * math.pi]]),
        v2=jnp.array([[0.3, 1.2, -0.7]]),
        bias=jnp.array([0.1]),
        d=jnp.zeros(0),
    )
    return oj.ravel_params(true)


def test_gaussian_policy_log_prob_and_eq13():
    rng = np.random.default_rng(1)
    u, mean = rng.normal(size=(2, 30, 2))
    expected = np.sum(
        -0.5 * ((u - mean) / SIGMA) ** 2 - np.log(SIGMA * np.sqrt(2 * np.pi))
    )
    np.testing.assert_allclose(
        policy.gaussian_log_prob(u, mean, SIGMA), expected, rtol=1e-5
    )
    theta = onn_target() + 0.05
    g = onn_mean(theta)
    u = g + SIGMA * jax.random.normal(jax.random.key(0), g.shape)
    psi = policy.grad_log_prob(onn_mean, theta, u, SIGMA)
    jac = jax.jacfwd(onn_mean)(theta)
    np.testing.assert_allclose(psi, jac.T @ (u - g) / SIGMA**2, rtol=2e-4, atol=1e-3)


def test_mean_gradient_matches_eq15_analytic_form():
    theta = onn_target()
    p = oj.unravel_params(SPEC, theta)
    t = np.asarray(T_GRID)
    c = np.asarray(p.v1[0])[None, :] * t[:, None] + np.asarray(p.v2[0])[None, :]
    keep = np.all(np.abs(np.mod(c, np.pi) - np.pi / 2) < np.pi / 2 - 1e-3, axis=1)
    jac = np.asarray(jax.jacfwd(onn_mean)(theta))[keep]
    w = np.asarray(p.w[0])
    do_dc = np.asarray(oj.neuron.o_function_dc(1.0, c))[keep]
    for k in range(3):
        np.testing.assert_allclose(
            jac[:, 3 * k], oj.neuron.o_function(1.0, c[keep, k]), atol=1e-5
        )
        np.testing.assert_allclose(
            jac[:, 3 * k + 1], t[keep] * w[k] * do_dc[:, k], rtol=1e-3, atol=1e-4
        )
        np.testing.assert_allclose(jac[:, 3 * k + 2], w[k] * do_dc[:, k], atol=1e-5)
    np.testing.assert_allclose(jac[:, 9], 1.0)  # the bias


def test_rewards_one_and_many_joints():
    u = jnp.array([[1.0, 2.0], [0.0, 1.0]])
    y = jnp.zeros((2, 2))
    np.testing.assert_allclose(policy.step_rewards(u, y), [-5.0, -1.0])
    np.testing.assert_allclose(policy.step_rewards(u[:, 0], y[:, 0]), [-1.0, 0.0])
    assert float(policy.episode_return(u, y)) == -6.0


def test_exact_natural_gradient_of_linear_mean_is_scaled_gauss_newton(linear):
    mean_fn, a, theta, y = linear
    got = oj.exact_natural_gradient(mean_fn, theta, y, SIGMA)
    np.testing.assert_allclose(
        got, exact_linear(a, theta, y, SIGMA), rtol=1e-4, atol=1e-5
    )


def test_enac_converges_to_exact_at_inverse_sqrt_rate(linear):
    mean_fn, a, theta, y = linear
    exact = exact_linear(a, theta, y, SIGMA)
    errors = []
    for m in (100, 1000, 10_000):
        keys = jax.random.split(jax.random.key(3), 8)
        ests = [oj.enac_natural_gradient(k, mean_fn, theta, y, SIGMA, m) for k in keys]
        rel = [
            np.linalg.norm(e.natural_gradient - exact) / np.linalg.norm(exact)
            for e in ests
        ]
        errors.append(float(np.mean(rel)))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.05
    slope = np.polyfit(np.log10([100, 1000, 10_000]), np.log10(errors), 1)[0]
    assert -0.7 < slope < -0.3  # 1/sqrt(M)


def test_enac_baseline_is_the_expected_return(linear):
    mean_fn, a, theta, y = linear
    res = oj.enac_natural_gradient(jax.random.key(0), mean_fn, theta, y, SIGMA, 20_000)
    resid = y - a @ theta
    # E[R] = -sum (y - g)^2 - T sigma^2: the regression's intercept.
    expected = -np.sum(resid**2) - len(y) * SIGMA**2
    np.testing.assert_allclose(res.baseline, expected, rtol=0.01)


def test_regression_equals_corrected_closed_form():
    rng = np.random.default_rng(4)
    with jax.enable_x64(True):
        psi = jnp.asarray(rng.normal(size=(50, 6)))
        returns = jnp.asarray(rng.normal(size=50) + psi @ rng.normal(size=6))
        reg = ng.enac_regression(psi, returns)
        closed = ng.enac_closed_form(psi, returns)
        np.testing.assert_allclose(
            closed.natural_gradient, reg.natural_gradient, rtol=1e-9
        )
        np.testing.assert_allclose(closed.baseline, reg.baseline, rtol=1e-9)


def test_natural_gradient_is_covariant_and_vanilla_is_not():
    with jax.enable_x64(True):
        theta = onn_target() + 0.03
        y = onn_mean(onn_target())
        b = jnp.eye(10) + 0.3 * jax.random.normal(jax.random.key(5), (10, 10))
        phi = jnp.linalg.solve(b, theta)

        def mean_phi(ph):
            return onn_mean(b @ ph)

        step_theta = oj.exact_natural_gradient(onn_mean, theta, y, SIGMA)
        step_phi = oj.exact_natural_gradient(mean_phi, phi, y, SIGMA)
        np.testing.assert_allclose(b @ step_phi, step_theta, rtol=1e-6, atol=1e-9)

        def ret(f, x):
            return -jnp.sum((f(x) - y) ** 2)

        vanilla_theta = jax.grad(ret, 1)(onn_mean, theta)
        vanilla_phi = jax.grad(ret, 1)(mean_phi, phi)
        gap = jnp.linalg.norm(b @ vanilla_phi - vanilla_theta)
        assert gap > 0.1 * jnp.linalg.norm(vanilla_theta)


def test_natural_gradient_beats_vanilla_gradient_on_sum_of_sines():
    target = onn_target()
    y = onn_mean(target)
    theta0 = target + 0.04 * jax.random.normal(jax.random.key(6), target.shape)
    steps = 3  # Gauss-Newton reaches float32 rounding (3e-7) after that
    natural = oj.natural_gradient_ascent(
        None, onn_mean, theta0, y, SIGMA, 1 / (2 * SIGMA**2), steps, damping=1e-6
    )
    rmse = np.asarray(natural.rmse)
    assert np.all(np.diff(rmse) < 0), rmse  # monotone
    assert rmse[-1] < 0.05 * rmse[0]

    def vanilla(lr):
        loss_grad = jax.grad(lambda th: jnp.sum((onn_mean(th) - y) ** 2))
        th = theta0
        for _ in range(steps):
            th = th - lr * loss_grad(th)
        return float(jnp.sqrt(jnp.mean((onn_mean(th) - y) ** 2)))

    best = min(vanilla(lr) for lr in (1e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2))
    assert rmse[-1] < 0.5 * best


def test_enac_ascent_also_reduces_rmse():
    target = onn_target()
    y = onn_mean(target)
    theta0 = target + 0.03 * jax.random.normal(jax.random.key(7), target.shape)
    res = oj.natural_gradient_ascent(
        jax.random.key(8),
        onn_mean,
        theta0,
        y,
        SIGMA,
        0.5 / (2 * SIGMA**2),
        5,
        estimator="enac",
        num_episodes=2000,
    )
    assert float(res.rmse[-1]) < 0.5 * float(res.rmse[0])


def test_singular_fisher_falls_back_without_nan():
    def mean_fn(th):  # th[2] does not enter: J has a zero column
        return jnp.stack([th[0] + th[1], th[0] - th[1], 2 * th[0]])

    got = oj.exact_natural_gradient(mean_fn, jnp.ones(3), jnp.zeros(3), SIGMA)
    assert np.all(np.isfinite(got)) and float(got[2]) == 0.0
    damped = oj.exact_natural_gradient(mean_fn, jnp.ones(3), jnp.zeros(3), SIGMA, 1e-3)
    assert np.all(np.isfinite(damped))


def test_optax_preconditioner_composes_to_a_natural_gradient_step(linear):
    mean_fn, a, theta, y = linear
    lr = 0.1
    opt = optax.chain(
        oj.natural_gradient.natural_gradient_preconditioner(mean_fn, SIGMA),
        optax.scale(-lr),
    )
    state = opt.init(jnp.asarray(theta))
    grads = jax.grad(lambda th: jnp.sum((mean_fn(th) - y) ** 2))(jnp.asarray(theta))
    updates, _ = opt.update(grads, state, jnp.asarray(theta))
    expected = lr * exact_linear(a, theta, y, SIGMA)
    np.testing.assert_allclose(updates, expected, rtol=1e-3, atol=1e-5)


def test_swarm_vmap_equals_loop_and_does_not_recompile():
    swarm = onn_target() + 0.05 * jax.random.normal(jax.random.key(9), (4, 10))
    y = onn_mean(onn_target())
    batched = oj.exact_natural_gradient(onn_mean, swarm, y, SIGMA, 1e-6)
    for i in range(4):
        one = oj.exact_natural_gradient(onn_mean, swarm[i], y, SIGMA, 1e-6)
        np.testing.assert_allclose(batched[i], one, rtol=1e-4, atol=1e-5)
    moved = swarm + 0.01  # (an eager add compiles a kernel of its own)
    keys = jax.random.key(2)
    with count_compiles() as seen:
        oj.exact_natural_gradient(onn_mean, moved, y, SIGMA, 1e-6)
    assert not seen
    res = oj.enac_natural_gradient(jax.random.key(1), onn_mean, swarm, y, SIGMA, 64)
    assert res.natural_gradient.shape == (4, 10) and res.baseline.shape == (4,)
    with count_compiles() as seen:
        oj.enac_natural_gradient(keys, onn_mean, moved, y, SIGMA, 64)
    assert not seen


def test_bad_input_raises(linear):
    mean_fn, _, theta, y = linear
    with pytest.raises(ValueError, match="sigma"):
        oj.exact_natural_gradient(mean_fn, theta, y, 0.0)
    with pytest.raises(ValueError, match="y_teach must have the shape"):
        oj.exact_natural_gradient(mean_fn, theta, y[:-1], SIGMA)
    with pytest.raises(ValueError, match="theta contains NaN"):
        oj.exact_natural_gradient(mean_fn, theta * np.nan, y, SIGMA)
    with pytest.raises(ValueError, match="damping"):
        oj.exact_natural_gradient(mean_fn, theta, y, SIGMA, -1.0)
    with pytest.raises(ValueError, match="num_episodes must be >= d"):
        oj.enac_natural_gradient(jax.random.key(0), mean_fn, theta, y, SIGMA, 5)
    with pytest.raises(ValueError, match="estimator"):
        oj.natural_gradient_ascent(
            None, mean_fn, theta, y, SIGMA, 0.1, 3, estimator="x"
        )


@pytest.mark.parametrize("name", ["biped", "biped_master", "chain"])
def test_structured_network_gradient_equals_dense_solve(specs, name):
    spec = specs[name]
    with jax.enable_x64(True):
        swarm = oj.ravel_params(
            oj.init_params(jax.random.key(0), spec, (3,), dtype=jnp.float64)
        )
        t = oj.network.time_grid(spec, 200, jnp.float64)
        target = oj.init_params(jax.random.key(1), spec, dtype=jnp.float64)
        y = oj.closed_form(spec, target, t)

        def mean(th):
            return oj.closed_form(spec, oj.unravel_params(spec, th), t)

        dense = oj.exact_natural_gradient(mean, swarm, y, SIGMA, 1e-4)
        structured = oj.natural_gradient.network_natural_gradient(
            spec, swarm, y, SIGMA, 1e-4
        )
        chunked = oj.natural_gradient.network_natural_gradient(
            spec, swarm, y, SIGMA, 1e-4, batch_size=2
        )
        scale = float(jnp.max(jnp.abs(dense)))
        np.testing.assert_allclose(structured, dense, atol=1e-8 * scale)
        np.testing.assert_allclose(chunked, structured, atol=1e-12 * scale)


def test_matrix_free_cg_matches_cholesky():
    with jax.enable_x64(True):
        swarm = onn_target() + 0.05 * jax.random.normal(jax.random.key(3), (2, 10))
        y = onn_mean(onn_target())
        chol = oj.exact_natural_gradient(onn_mean, swarm, y, SIGMA, 1e-3)
        cg = oj.exact_natural_gradient(
            onn_mean, swarm, y, SIGMA, 1e-3, solver="cg", cg_maxiter=500
        )
        np.testing.assert_allclose(
            cg, chol, rtol=1e-4, atol=1e-6 * float(jnp.abs(chol).max())
        )
        chunked = oj.exact_natural_gradient(
            onn_mean, swarm, y, SIGMA, 1e-3, batch_size=1
        )
        np.testing.assert_allclose(chunked, chol, rtol=1e-10)


def test_chunked_enac_equals_vmapped_enac():
    with jax.enable_x64(True):  # the same samples: only rounding may differ
        swarm = onn_target() + 0.05 * jax.random.normal(jax.random.key(3), (3, 10))
        y = onn_mean(onn_target())
        key = jax.random.key(4)
        whole = oj.enac_natural_gradient(key, onn_mean, swarm, y, SIGMA, 32)
        chunked = oj.enac_natural_gradient(
            key, onn_mean, swarm, y, SIGMA, 32, batch_size=2
        )
        np.testing.assert_allclose(
            chunked.natural_gradient, whole.natural_gradient, rtol=1e-8
        )
        np.testing.assert_allclose(chunked.baseline, whole.baseline, rtol=1e-10)


def test_network_gradient_bad_input(biped):
    theta = oj.ravel_params(oj.init_params(jax.random.key(0), biped))
    y = jnp.zeros((50, 6))
    with pytest.raises(ValueError, match=r"theta must have shape \(\.\.\., 63\)"):
        oj.natural_gradient.network_natural_gradient(biped, theta[:-1], y, SIGMA)
    with pytest.raises(ValueError, match=r"y_teach must have shape \(T, 6\)"):
        oj.natural_gradient.network_natural_gradient(biped, theta, y[:, :5], SIGMA)
    with pytest.raises(ValueError, match="sigma"):
        oj.natural_gradient.network_natural_gradient(biped, theta, y, -1.0)
    with pytest.raises(ValueError, match="batch_size"):
        oj.natural_gradient.network_natural_gradient(
            biped, theta, y, SIGMA, batch_size=0
        )
    with pytest.raises(ValueError, match="solver"):
        oj.exact_natural_gradient(lambda th: th, theta, theta, SIGMA, solver="lu")


@pytest.mark.parametrize("d", [11, 20])  # unrolled (d <= 16) and looped
def test_psd_solve_matches_scipy_and_solves_singular_systems_exactly(d):
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, d, d))
    spd = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(d)
    rhs = rng.normal(size=(5, d))
    a32, rhs32 = jnp.asarray(spd, jnp.float32), jnp.asarray(rhs, jnp.float32)
    got = np.asarray(jax.vmap(ng.psd_solve)(a32, rhs32), np.float64)
    # The float32 inputs, exactly, in float64: scipy's solve is the exact answer to
    # within float64 rounding, and the float32 Cholesky's forward error is at most
    # cond(A) times its backward bound 3 d^2 u (Higham, Thm 10.4; tests/numerics.py).
    a64, rhs64 = np.float64(a32), np.float64(rhs32)
    for m, r, x in zip(a64, rhs64, got, strict=True):
        want = scipy.linalg.solve(m, r, assume_a="pos")
        bound = np.linalg.cond(m) * backward_bound(0, d, 0.0)
        assert np.linalg.norm(x - want) <= bound * np.linalg.norm(want)
        assert backward_error(m, r, 0.0, x) <= backward_bound(0, d, 0.0)
    # Rank 4 of d with a right-hand side in its range: still an exact solution, to
    # the backward bound plus the dropped pivots (each below eps max diag).
    low = rng.normal(size=(d, 4))
    sing = np.float64(np.float32(low @ low.T))
    b = np.float64(np.float32(sing @ rng.normal(size=d)))
    x = ng.psd_solve(jnp.asarray(sing, jnp.float32), jnp.asarray(b, jnp.float32))
    assert np.all(np.isfinite(x))
    eta = backward_error(sing, b, np.linalg.norm(b), x)
    assert eta <= backward_bound(0, d, 0.0) + 2 * d * U32, eta / U32


def test_batched_solves_use_no_lapack_kernel():
    """jaxlib's CPU LAPACK kernels wait on XLA's own thread pool, and two of them
    scheduled together deadlocked large vmapped swarms (see psd_solve). The compiled
    structured natural gradient must contain no such custom call."""
    spec = oj.NetworkSpec.biped()
    t = oj.network.time_grid(spec, 20)
    theta = oj.ravel_params(oj.init_params(jax.random.key(0), spec, (4,)))
    y = jnp.zeros((20, 6))
    hlo = (
        jax.jit(
            lambda th: oj.natural_gradient.network_natural_gradient(
                spec, th, y, 0.1, 1e-3, t=t
            )
        )
        .lower(theta)
        .compile()
        .as_text()
    )
    # (The HLO's metadata names this test, so match the call target, not the word.)
    assert 'custom_call_target="lapack' not in hlo


def test_stratified_steps_take_one_distinct_step_from_each_stratum():
    every = ng.stratified_steps(jax.random.key(0), 50, 50)
    np.testing.assert_array_equal(every, np.arange(50))
    edges = (np.arange(33) * 1000) // 32
    draws = np.stack(
        [ng.stratified_steps(jax.random.key(s), 1000, 32) for s in range(200)]
    )
    assert np.all((draws >= edges[:-1]) & (draws < edges[1:]))
    # Uniform within its stratum: the mean offset is near the stratum's middle.
    offset = (draws - edges[:-1]) / np.diff(edges)
    assert abs(offset.mean() - 0.5) < 0.02
    assert len({tuple(d) for d in draws}) > 190  # fresh steps for every key
    with pytest.raises(ValueError, match="num_samples"):
        ng.stratified_steps(jax.random.key(0), 10, 11)


def test_sampled_time_natural_gradient_weights_and_limit():
    """All steps reproduce the exact block; ``weight`` rescales ``J^T J`` and ``J^T
    r`` alike, so without damping it cancels and with damping it acts as ``damping /
    weight``; the stratified estimate approaches the exact one as K grows. In float64,
    so that the equalities hold to float64's rounding bound, not float32's (cond(F)
    u is near 1 for float32 at this damping)."""
    spec = oj.NetworkSpec.single_joint(3)
    with jax.enable_x64(True):
        z = np.array([0.6, 6.0, 0.3, 0.25, 12.9, 1.2, -0.15, 18.5, -0.7, 0.1, 0.0])
        target = np.array(
            [0.5, 2 * math.pi, 0.4, 0.3, 4 * math.pi, 1.0, -0.1, 6 * math.pi, 0.05]
        )
        t = np.asarray(oj.network.time_grid(spec, 400), np.float64)
        y = np.asarray(oj.network.joint_output(spec, jnp.asarray(target), t, shift=0.0))
        active = (np.arange(11) < 10).astype(np.float64)

        def solve(damping, weight=None, steps=slice(None)):
            extra = () if weight is None else (weight,)
            return np.asarray(
                ng.joint_natural_gradient(
                    spec, z, y[steps], t[steps], 0.1, damping, active, *extra
                )
            )

        def close(got, want, damping, weight=1.0):
            system = joint_system(spec, z, y, t, 0.1, damping, active, weight)
            bound = forward_bound(*system[:3], len(t), system[3], U64)
            err = np.linalg.norm(got - want) / np.linalg.norm(want)
            assert err <= 2 * bound, (err, bound)  # both sides rounded

        exact = solve(1e-3)
        np.testing.assert_array_equal(solve(1e-3, 1.0), exact)
        close(solve(0.0, 7.0), solve(0.0), 0.0)
        close(solve(4e-3, 4.0), exact, 1e-3)

        def sampled_error(k, seed):
            steps = np.asarray(ng.stratified_steps(jax.random.key(seed), 400, k))
            est = solve(1e-3, 400 / k, steps)
            return float(np.linalg.norm(est - exact) / np.linalg.norm(exact))

        err = {k: np.mean([sampled_error(k, s) for s in range(8)]) for k in (16, 100)}
    assert err[100] < 0.5 * err[16], err
    assert err[100] < 0.1, err


def _fused_case(spec, size, steps, seed):
    """A joint's swarm ``(size, 3 N + 2)``, its data and mask, with particle 0's v1_0
    below the frequency floor (the clamped ratio; its other frequencies and its D
    small too, else the phases reach 1e4 rad and float32 keeps no digits of them)."""
    n = spec.neurons_per_joint
    rng = np.random.default_rng(seed)
    z = np.zeros((size, 3 * n + 2), np.float32)
    z[:, 0 : 3 * n : 3] = rng.uniform(-0.6, 0.6, (size, n))
    z[:, 1 : 3 * n : 3] = rng.uniform(2.0, 14.0, (size, n))
    z[:, 2 : 3 * n : 3] = rng.uniform(-3.0, 3.0, (size, n))
    z[:, 3 * n] = rng.uniform(-0.3, 0.3, size)
    z[:, 3 * n + 1] = rng.uniform(-1.0, 1.0, size)
    z[0, 1 : 3 * n : 3] = np.linspace(2e-4, 8e-4, n)
    z[0, 3 * n + 1] = 1e-3
    t = np.arange(steps, dtype=np.float32) * 0.013
    y = (0.35 * np.sin(6.0 * t + seed)).astype(np.float32)
    active = np.ones(3 * n + 2, np.float32)
    active[2] = 0.0  # a frozen coordinate: its column dropped, its entry 0
    return z, y, t, active


@pytest.mark.slow
@pytest.mark.parametrize("damping", [0.3, 1e-3])
def test_fused_joint_natural_gradient_matches_float64_jacfwd(damping):
    """The Pallas kernel (interpreted) against the jacfwd path: the closed-form
    Jacobian, the clip gate, the clamped ratio, the mask, the weight and the padding
    of the swarm to whole blocks. Run in float64, the two agree within the first-order
    rounding bound of the solve (cond(F) times float64's backward bound, about 1e-5
    at damping 1e-3); in float32, the kernel's answer solves the system within the
    float32 backward bound (tests/numerics.py), whatever the conditioning."""
    from onn_jax._src.fused import joint_natural_gradient_fused

    spec = oj.NetworkSpec.single_joint(3, M1=0.7)
    z, y, t, active = _fused_case(spec, 11, 24, 0)
    args = (0.2, damping, active, 2.5)

    def kernel(z, y, t):
        return joint_natural_gradient_fused(
            spec, z, y, t, *args[:2], args[2].astype(z.dtype), args[3], block=8,
            interpret=True,
        )  # fmt: skip

    got = kernel(z, y, t)
    assert got.dtype == jnp.float32 and got.shape == z.shape
    clipped = np.abs(oj.network.joint_output(spec, z[:, None], t)) >= spec.M1
    assert clipped.any() and not clipped.all()  # the gate is exercised
    np.testing.assert_array_equal(got[:, 2], 0.0)
    assert_solves(spec, z, got, y, t, *args)
    with jax.enable_x64(True):
        z64, y64, t64 = (x.astype(np.float64) for x in (z, y, t))
        got64 = np.asarray(kernel(z64, y64, t64))
        want = np.asarray(
            jax.vmap(
                lambda zz: ng.joint_natural_gradient(spec, zz, y64, t64, *args[:2],
                    np.float64(active), args[3])
            )(z64)
        )  # fmt: skip
    assert got64.dtype == np.float64
    systems = joint_systems(spec, z, y, t, *args)
    for i, (fisher, rhs, scale, phase) in enumerate(zip(*systems, strict=True)):
        bound = forward_bound(fisher, rhs, scale, len(t), phase, U64)
        err = np.linalg.norm(got64[i] - want[i]) / np.linalg.norm(want[i])
        assert err <= bound, (i, err, bound)


@pytest.mark.slow
def test_fused_joint_natural_gradient_batches_over_joints_and_checks_input():
    """Under vmap (training vmaps a joint's move over the joints) the kernel gives
    each joint its own result; bad shapes, block and scalars raise."""
    from onn_jax._src.fused import joint_natural_gradient_fused

    spec = oj.NetworkSpec.single_joint(3)
    cases = [_fused_case(spec, 8, 16, seed) for seed in (1, 2)]
    z, y, t, active = (np.stack(c) for c in zip(*cases, strict=True))
    active[1, 5] = 0.0

    def one(z, y, t, active):
        return joint_natural_gradient_fused(
            spec, z, y, t, 0.1, 0.1, active, block=8, interpret=True
        )

    got = jax.vmap(one)(z, y, t, active)
    for j in range(2):  # each joint's own system, solved within float32 rounding
        assert_solves(spec, z[j], got[j], y[j], t[j], 0.1, 0.1, active[j])
        alone = one(z[j], y[j], t[j], active[j])
        assert_solves(spec, z[j], alone, y[j], t[j], 0.1, 0.1, active[j])
    args = (spec, z[0], y[0], t[0], 0.1, 0.1, active[0])
    with pytest.raises(ValueError, match="z must have shape"):
        joint_natural_gradient_fused(spec, z[0, :, :5], *args[2:])
    with pytest.raises(ValueError, match="t and y_j"):
        joint_natural_gradient_fused(*args[:2], y[0, :3], *args[3:])
    with pytest.raises(ValueError, match="active"):
        joint_natural_gradient_fused(*args[:6], active[0, :4])
    with pytest.raises(ValueError, match="power of two"):
        joint_natural_gradient_fused(*args, block=12)
    with pytest.raises(ValueError, match="sigma > 0"):
        joint_natural_gradient_fused(*args[:4], 0.0, *args[5:])
