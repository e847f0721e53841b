"""The fast swarm fitnesses against the plain paths: the time-minor closed form, and
the simulated RMSE summed in the scan."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import onn_jax as oj
from onn_jax._src import fitness
from onn_jax.fitness import (
    closed_form_fitness,
    joint_rmse,
    overall_rmse,
    simulate_fitness,
)
from onn_jax.network import joints_to_params

from numerics import output_tolerance, rmse_tolerance


@pytest.mark.parametrize("backend, steps", [("cpu", 250), ("gpu", 250), ("gpu", 601)])
def test_swarm_fitness_equals_the_rmse_of_closed_form(backend, steps, monkeypatch):
    # Each backend has its layout (time minor on the CPU); both run here on the CPU.
    # Off the CPU 601 steps are two blocks of TIME_BLOCK and a remainder.
    monkeypatch.setattr(jax, "default_backend", lambda: backend)
    spec = oj.NetworkSpec.biped()
    params = oj.init_params(jax.random.key(0), spec, (5, 3))  # two batch axes
    t = oj.network.time_grid(spec, steps)
    y = oj.closed_form(spec, jax.tree.map(lambda x: x[0, 0], params), t) + 0.05
    fast = closed_form_fitness(spec, params, t, y)
    plain = joint_rmse(oj.closed_form(spec, params, t), y)
    assert fast.shape == (5, 3, spec.num_joints)
    rtol, atol = rmse_tolerance(params, steps, float(t[-1]))
    np.testing.assert_allclose(fast, plain, rtol=rtol, atol=atol)
    # The copy of the target is exact: the best particle scores 0.05 per joint.
    np.testing.assert_allclose(fast[0, 0], 0.05, rtol=rtol, atol=atol)
    assert np.isfinite(overall_rmse(fast)).all()


@pytest.mark.parametrize("steps", [7, 20, 21, 6])
def test_time_blocked_mean_square_equals_the_mean_over_all_steps(steps):
    # Blocks of 7: one reduction, whole blocks and a remainder, whole blocks only, and
    # fewer steps than a block; the error may be any function of the steps.
    t = jnp.linspace(0.0, 2.0, steps)
    y = jnp.stack([jnp.cos(3 * t), t**2], -1)  # (T, 2)

    def err(t_b, y_b):  # (B, 2, 3)
        return jnp.sin(t_b)[:, None, None] * jnp.arange(1.0, 4.0) - y_b[:, :, None]

    want = jnp.mean(err(t, y) ** 2, axis=0)
    for barrier in (True, False):
        got = fitness.time_blocked_mean_square(err, t, y, block=7, barrier=barrier)
        assert got.shape == (2, 3)
        np.testing.assert_allclose(got, want, rtol=1e-6)


def test_training_joint_output_equals_the_closed_form():
    # Training scores each joint from its own coordinates (network.joint_output), time
    # minor; it must match the network's Eq. 11 for every joint, edges included.
    spec = oj.NetworkSpec.biped()
    params = oj.init_params(jax.random.key(1), spec)
    params = params._replace(d=jnp.linspace(0.3, 2.0, spec.num_edges))
    t = oj.network.time_grid(spec, 200)
    full = oj.closed_form(spec, params, t)
    shifts = oj.network.phase_offsets(spec, params)[:, 0] - params.v2[:, 0]
    for j in range(spec.num_joints):
        block = jnp.concatenate(
            [
                jnp.stack([params.w[j], params.v1[j], params.v2[j]], 1).reshape(-1),
                params.bias[j : j + 1],
            ]
        )
        out = oj.network.joint_output(spec, block, t, shift=shifts[j])
        np.testing.assert_allclose(out, full[:, j], atol=output_tolerance(params, 2.0))


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_training_swarm_fitness_equals_the_assembled_networks_rmse(
    backend, monkeypatch
):
    # Training scores per-joint positions (J, S, 3 N + 2), time minor on the CPU and
    # time major elsewhere; both are the RMSE of the assembled networks' Eq. 11.
    from onn_jax._src.training.config import TrainConfig
    from onn_jax._src.training.problem import Problem
    from onn_jax._src.training.step import swarm_fitness

    monkeypatch.setattr(jax, "default_backend", lambda: backend)
    spec = oj.NetworkSpec.biped()
    n, size = spec.neurons_per_joint, 7
    k = jax.random.split(jax.random.key(5), 5)
    shape = (spec.num_joints, size)
    w = jax.random.uniform(k[0], shape + (n,), minval=0.1, maxval=1.0)
    v1 = jax.random.uniform(k[1], shape + (n,), minval=3.0, maxval=9.0)
    v2 = jax.random.uniform(k[2], shape + (n,), minval=-3.0, maxval=3.0)
    neurons = jnp.stack([w, v1, v2], -1).reshape(shape + (3 * n,))
    bias = jax.random.uniform(k[3], shape + (1,), minval=-0.2, maxval=0.2)
    d = jax.random.uniform(k[4], shape + (1,), minval=0.0, maxval=2.0)
    positions = jnp.concatenate([neurons, bias, d], -1)
    has_edge = jnp.asarray(np.asarray(spec.incoming_edge()) >= 0, jnp.float32)
    t = oj.network.time_grid(spec, 300)
    params = jax.vmap(lambda p: joints_to_params(spec, p), in_axes=1)(positions)
    y = oj.closed_form(spec, jax.tree.map(lambda x: x[2], params), t) + 0.03
    problem = Problem(None, t, y, has_edge, None, None, None)
    got = swarm_fitness(spec, TrainConfig().settings(), problem, positions)
    want = closed_form_fitness(spec, params, t, y).T  # (J, S)
    assert got.shape == (spec.num_joints, size)
    rtol, atol = rmse_tolerance(params, 300, float(t[-1]))
    np.testing.assert_allclose(got, want, rtol=rtol, atol=atol)
    np.testing.assert_allclose(got[:, 2], 0.03, rtol=rtol, atol=atol)  # the copy


def test_simulate_fitness_equals_the_rmse_of_the_stored_trajectory():
    spec = oj.NetworkSpec.biped()
    params = oj.init_params(jax.random.key(2), spec, (4, 2))
    steps = 300
    y = oj.closed_form(
        spec, jax.tree.map(lambda x: x[0, 0], params), oj.network.time_grid(spec, steps)
    )
    # Inputs shared by the batch, and per network on one field, so coupling and
    # perturbations both enter the scan.
    pa = 0.3 * jax.random.normal(jax.random.key(3), (steps, 6, 3))
    pc = 0.1 * jax.random.normal(jax.random.key(4), (4, 2, steps, 6, 3))
    inputs = oj.network.NeuronInputs(pa=pa, pc=pc)
    summed = simulate_fitness(spec, params, y, inputs)
    stored = joint_rmse(oj.simulate(spec, params, steps, inputs), y)
    assert summed.shape == (4, 2, spec.num_joints)
    assert float(jnp.min(stored)) > 0.01  # the inputs moved the outputs off y
    np.testing.assert_allclose(summed, stored, rtol=1e-5, atol=1e-7)
    unrolled = simulate_fitness(spec, params, y, inputs, unroll=7)  # 300 = 42 x 7 + 6
    np.testing.assert_allclose(unrolled, stored, rtol=1e-5, atol=1e-7)
    free = simulate_fitness(spec, params, y)
    np.testing.assert_allclose(
        free,
        closed_form_fitness(spec, params, oj.network.time_grid(spec, steps), y),
        rtol=1e-3,
        atol=1e-5,
    )
    with pytest.raises(ValueError, match=r"y_teach must have shape \(T, 6\)"):
        simulate_fitness(spec, params, y[:, :5])
    with pytest.raises(ValueError, match="unroll must be a positive integer"):
        simulate_fitness(spec, params, y, unroll=0)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["biped", "biped_master"])
def test_fused_pallas_fitness_equals_the_scan_in_interpret_mode(preset):
    """The Pallas kernel (interpreted on the CPU) against the XLA scan: same sums."""
    from onn_jax._src.fused import simulate_fitness_fused

    spec = getattr(oj.NetworkSpec, preset)()
    params = oj.init_params(jax.random.key(5), spec, (3, 5))  # 15: padded to 16
    steps = 40
    y = oj.closed_form(
        spec, jax.tree.map(lambda x: x[0, 0], params), oj.network.time_grid(spec, steps)
    )
    y = y + 0.05 * jnp.sin(jnp.arange(steps))[:, None]
    fused = simulate_fitness_fused(spec, params, y, block=8, interpret=True)
    assert fused.shape == (3, 5, spec.num_joints)
    np.testing.assert_allclose(fused, simulate_fitness(spec, params, y), rtol=1e-6)
    with pytest.raises(ValueError, match="power of two"):
        simulate_fitness_fused(spec, params, y, block=12)
    with pytest.raises(ValueError, match=r"y_teach must have shape"):
        simulate_fitness_fused(spec, params, y[:, :2])
