"""The pure kernels under jit and without it (chex variants), each against an
independent statement of its equation, and traced once for repeated calls."""

import chex
import jax
import jax.numpy as jnp
import numpy as np

import onn_jax as oj
from onn_jax._src.neuron import O_FUNCTION_MAX_ERROR

# float32 with a few operations a coordinate on values of order 1-10.
F32 = 16 * float(np.finfo(np.float32).eps)


class PureKernels(chex.TestCase):
    @chex.variants(with_jit=True, without_jit=True)
    def test_o_function_is_within_its_bound_of_a_sine(self):
        c = jnp.linspace(-20.0, 20.0, 4001)
        a = jnp.linspace(-2.0, 2.0, 4001)
        got = self.variant(oj.neuron.o_function)(a, c)
        chex.assert_shape(got, c.shape)
        chex.assert_tree_all_finite(got)
        err = np.abs(np.asarray(got, np.float64) - np.asarray(a) * np.sin(c))
        assert np.all(err <= O_FUNCTION_MAX_ERROR * np.abs(np.asarray(a)) + 1e-5)

    @chex.variants(with_jit=True, without_jit=True)
    def test_one_euler_step_of_eq_1_3(self):
        # a' = a + (T1 (1 - a^2) a + Pa) dt, b' = b + (T2 (v1^2 - b^2) b + Pb) dt,
        # c' = c + b dt + Pc + Pdc, in float64 NumPy from the same state.
        rng = np.random.default_rng(0)
        a, b, c, v1 = (rng.uniform(0.5, 2.0, 7) for _ in range(4))
        pa, pb, pc, pdc = (rng.uniform(-0.1, 0.1, 7) for _ in range(4))
        dt, t1, t2 = 0.01, 2.0, 0.5
        step = self.variant(
            lambda s, v, *p: oj.neuron.neuron_step(
                s, v, dt=dt, T1=t1, T2=t2, pa=p[0], pb=p[1], pc=p[2], pdc=p[3]
            )
        )
        state = oj.neuron.NeuronState(*(jnp.asarray(x, jnp.float32) for x in (a, b, c)))
        got = step(state, jnp.float32(v1), pa, pb, pc, pdc)
        want = oj.neuron.NeuronState(
            a + (t1 * (1 - a * a) * a + pa) * dt,
            b + (t2 * (v1 * v1 - b * b) * b + pb) * dt,
            c + b * dt + pc + pdc,
        )
        chex.assert_trees_all_equal_shapes(got, state)
        chex.assert_trees_all_close(got, want, rtol=F32, atol=F32)

    @chex.variants(with_jit=True, without_jit=True)
    def test_ask_and_tell_keep_shapes_bounds_and_the_best(self):
        box = oj.pso.Bounds.box(-np.ones(3), np.ones(3), oj.pso.REFLECT)

        def sphere(p):
            return jnp.sum((p - 0.3) ** 2, axis=-1)

        start = oj.pso.draw(jax.random.key(0), 10, box)
        state = oj.pso.init(start, sphere(start))

        def step(key, state):
            positions, moved = oj.pso.ask(key, state, oj.PSOHyperparams(), box)
            return oj.pso.tell(moved, positions, sphere(positions))

        after = self.variant(step)(jax.random.key(1), state)
        chex.assert_trees_all_equal_shapes_and_dtypes(after, state)
        assert np.all(np.abs(np.asarray(after.position)) <= 1.0)
        assert float(after.gbest_fitness) <= float(state.gbest_fitness)
        np.testing.assert_allclose(
            float(after.gbest_fitness), float(sphere(after.gbest)), rtol=F32
        )


def test_a_jitted_swarm_step_traces_once_for_repeated_calls():
    box = oj.pso.Bounds.box(-np.ones(4), np.ones(4))

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(key, state):
        positions, moved = oj.pso.ask(key, state, oj.PSOHyperparams(), box)
        return oj.pso.tell(moved, positions, jnp.sum(positions**2, axis=-1))

    start = oj.pso.draw(jax.random.key(0), 8, box)
    state = oj.pso.init(start, jnp.sum(start**2, axis=-1))
    for k in jax.random.split(jax.random.key(1), 5):
        state = step(k, state)  # a second trace would raise
    assert int(state.iteration) == 5
