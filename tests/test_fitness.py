"""The swarm fitness (time as the minor axis) against the plain closed form."""

import jax
import jax.numpy as jnp
import numpy as np

import onn_jax as oj
from onn_jax import natural_gradient as ng
from onn_jax.fitness import closed_form_fitness, joint_rmse, overall_rmse


def test_swarm_fitness_equals_the_rmse_of_closed_form():
    spec = oj.NetworkSpec.biped()
    params = oj.init_params(jax.random.key(0), spec, (5, 3))  # two batch axes
    t = oj.time_grid(spec, 250)
    y = oj.closed_form(spec, jax.tree.map(lambda x: x[0, 0], params), t) + 0.05
    fast = closed_form_fitness(spec, params, t, y)
    plain = joint_rmse(oj.closed_form(spec, params, t), y)
    assert fast.shape == (5, 3, spec.num_joints)
    np.testing.assert_allclose(fast, plain, rtol=2e-5, atol=1e-7)
    # The copy of the target is exact: the best particle scores 0.05 per joint.
    np.testing.assert_allclose(fast[0, 0], 0.05, rtol=1e-4)
    assert np.isfinite(overall_rmse(fast)).all()


def test_training_joint_output_equals_the_closed_form():
    # Training scores each joint from its own block (natural_gradient._joint_output),
    # time minor; it must match the network's Eq. 11 for every joint, edges included.
    spec = oj.NetworkSpec.biped()
    params = oj.init_params(jax.random.key(1), spec)
    params = params._replace(d=jnp.linspace(0.3, 2.0, spec.num_edges))
    t = oj.time_grid(spec, 200)
    full = oj.closed_form(spec, params, t)
    shifts = oj.phase_offsets(spec, params)[:, 0] - params.v2[:, 0]
    for j in range(spec.num_joints):
        block = jnp.concatenate(
            [
                jnp.stack([params.w[j], params.v1[j], params.v2[j]], 1).reshape(-1),
                params.bias[j : j + 1],
            ]
        )
        out = ng._joint_output(spec, block, shifts[j], t)
        np.testing.assert_allclose(out, full[:, j], atol=2e-5)
