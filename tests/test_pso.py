"""NG-PSO: convergence on test functions, presets, NaN handling, bounds, and one
ask/tell step against Eq. 8-9 and Algorithm 1's bookkeeping written out in NumPy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from onn_jax import pso
from onn_jax.pso import (
    CLIP,
    PERIODIC,
    REFLECT,
    Bounds,
    PSOHyperparams,
    poli_stable,
    pso_coefficients,
)


def start(key, particles, bounds, fitness):
    positions = pso.draw(key, particles, bounds)
    return pso.init(positions, fitness(positions))


def run(fitness, bounds, hp, iterations, key=0, particles=32, ng_fn=None, mask=None):
    k_init, k_run = jax.random.split(jax.random.key(key))
    state = start(k_init, particles, bounds, fitness)
    if mask is not None:
        hp = pso.frozen(hp, mask)

    @jax.jit
    def loop(state, keys):
        def body(s, k):
            direction = None if ng_fn is None else ng_fn(s.position)
            positions, s = pso.ask(k, s, hp, bounds, direction)
            s = pso.tell(s, positions, fitness(positions))
            return s, s.gbest_fitness

        return jax.lax.scan(body, state, keys)

    return loop(state, jax.random.split(k_run, iterations))


def sphere(p):
    return jnp.sum((p - 0.5) ** 2, axis=-1)


def rastrigin(p):
    return 10 * p.shape[-1] + jnp.sum(p * p - 10 * jnp.cos(2 * jnp.pi * p), axis=-1)


BOX5 = Bounds.box(np.full(5, -5.12), np.full(5, 5.12))


def test_coefficients_are_independent_uniforms():
    from scipy import stats

    r1, r2 = (np.asarray(r) for r in pso_coefficients(jax.random.key(4), (200, 1000)))
    assert r1.dtype == np.float32 and r1.shape == (200, 1000)
    for r in (r1, r2):
        assert r.min() >= 0.0 and r.max() < 1.0
        assert np.all(r * 2**16 == np.round(r * 2**16))  # on the 2^-16 grid
        assert stats.kstest(r.ravel(), "uniform").pvalue > 1e-3
    # Independent halves: no correlation, and their sum is the triangular law.
    assert abs(np.corrcoef(r1.ravel(), r2.ravel())[0, 1]) < 0.01
    assert stats.kstest((r1 + r2).ravel() / 2, stats.triang(0.5).cdf).pvalue > 1e-3
    # Half precision: the same draws rounded, finite and in [0, 1].
    h1, _ = pso_coefficients(jax.random.key(4), (200, 1000), jnp.float16)
    h1 = np.asarray(h1, np.float32)
    assert np.all(np.isfinite(h1)) and h1.min() >= 0.0 and h1.max() <= 1.0
    np.testing.assert_allclose(h1, r1, atol=1e-3)


def test_constriction_converges_on_a_quadratic():
    state, hist = run(sphere, BOX5, PSOHyperparams(), 200)
    assert float(state.gbest_fitness) < 1e-8
    np.testing.assert_allclose(state.gbest, 0.5, atol=1e-4)
    assert np.all(np.diff(np.asarray(hist)) <= 0)  # the global best never worsens


def test_rastrigin_gets_close_to_the_global_minimum():
    finals = [
        float(
            run(rastrigin, BOX5, PSOHyperparams(), 400, key=k, particles=64)[
                0
            ].gbest_fitness
        )
        for k in range(4)
    ]
    start = float(
        jnp.mean(
            rastrigin(
                jax.random.uniform(
                    jax.random.key(9), (64, 5), minval=-5.12, maxval=5.12
                )
            )
        )
    )
    assert (
        np.median(finals) < 5.0 < start
    )  # a few local minima from 0, far below random


def test_presets_and_stability_region():
    paper = PSOHyperparams.paper()
    assert paper.inertia == 1.0 and not poli_stable(paper.inertia, paper.c1, paper.c2)
    default = PSOHyperparams()
    assert poli_stable(default.inertia, default.c1, default.c2)
    assert default == PSOHyperparams.constriction()
    # Without inertia the velocities keep their energy: the paper's swarm never settles.
    unclamped = paper._replace(v_max=1e6)
    wide = Bounds.box(np.full(5, -1e6), np.full(5, 1e6))
    # 500 iterations: at 300 the constricted spread was still 1e-4 to 5e-2 of a unit,
    # depending on the seed; by 500 every seed tried is at float32 rounding (1e-8).
    s_paper, _ = run(sphere, wide, unclamped, 500)
    s_default, _ = run(sphere, wide, default._replace(v_max=1e6), 500)
    spread_paper = float(jnp.std(s_paper.position))
    spread_default = float(jnp.std(s_default.position))
    assert spread_default < 1e-3 < spread_paper


def test_nan_fitness_never_becomes_best():
    def poisoned(p):
        f = sphere(p)
        return jnp.where(p[:, 0] > 0, jnp.nan, f)  # the better half is NaN

    state, _ = run(poisoned, BOX5, PSOHyperparams(), 100)
    assert np.isfinite(float(state.gbest_fitness))
    assert float(state.gbest[0]) <= 0
    assert np.all(
        np.isfinite(np.asarray(state.pbest_fitness))
        | (np.asarray(state.pbest_fitness) == np.inf)
    )
    assert np.all(
        np.asarray(state.pbest)[np.isfinite(np.asarray(state.pbest_fitness)), 0] <= 0
    )


@pytest.mark.parametrize("mode", [CLIP, REFLECT, PERIODIC])
def test_bounds_are_respected(mode):
    box = Bounds.box(np.full(3, -1.0), np.full(3, 1.0), mode)

    def far_away(p):  # optimum outside the box pushes particles into the walls
        return jnp.sum((p - 3.0) ** 2, axis=-1)

    state, _ = run(far_away, box, PSOHyperparams(v_max=0.9), 60)
    pos = np.asarray(state.position)
    assert pos.min() >= -1.0 and pos.max() <= 1.0 + 1e-6
    if mode == CLIP:
        np.testing.assert_allclose(state.gbest, 1.0)


@pytest.mark.parametrize("mode", [CLIP, REFLECT, PERIODIC])
def test_mask_freezes_dimensions(mode):
    # Frozen coordinates stay exactly put under every handling: the folds of reflect
    # and periodic would round an in-box coordinate every iteration.
    box = Bounds.box(np.full(5, -5.12), np.full(5, 5.12), mode)
    mask = jnp.array([1.0, 0.0, 1.0, 0.0, 1.0])
    k_init, _ = jax.random.split(jax.random.key(3))  # as run() splits it
    state0 = start(k_init, 16, box, sphere)
    state, _ = run(sphere, box, PSOHyperparams(), 50, key=3, particles=16, mask=mask)
    frozen = np.array([1, 3])
    np.testing.assert_array_equal(state.position[:, frozen], state0.position[:, frozen])
    np.testing.assert_array_equal(state.velocity[:, frozen], 0.0)
    assert float(state.gbest_fitness) < 0.5 * float(state0.gbest_fitness)


def test_gradient_term_speeds_up_convergence():
    def ng(p):  # the Newton direction of the sphere
        return 0.5 - p

    def iterations_to(c3, seed, tol=1e-4, budget=60):
        hp = PSOHyperparams(c3=c3)
        hist = np.asarray(
            run(sphere, BOX5, hp, budget, key=seed, particles=8, ng_fn=ng)[1]
        )
        return int(np.argmax(hist < tol)) + 1 if np.any(hist < tol) else budget + 1

    natural = [iterations_to(0.3, seed) for seed in range(5)]
    plain = [iterations_to(0.0, seed) for seed in range(5)]
    assert np.median(natural) < np.median(plain), (natural, plain)
    assert np.median(natural) <= 60


def test_bad_bounds_raise():
    with pytest.raises(ValueError, match="lower < upper"):
        Bounds.box([0.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="mode"):
        Bounds.box([0.0], [1.0], mode=7)
    with pytest.raises(ValueError, match="vectors of one length"):
        Bounds.box([0.0, 1.0], [1.0])


def numpy_step(state, r1, r2, hp, lower, upper, direction, fitness, social=None):
    """Eq. 8-9, the clamp, reflection at the walls and Algorithm 1's bookkeeping, in
    float64 NumPy from the same ``r1, r2``; ``social (S, d)`` in place of ``gbest``
    where given."""
    p, v = np.asarray(state.position, np.float64), np.asarray(state.velocity)
    pbest, gbest = np.asarray(state.pbest, np.float64), np.asarray(state.gbest)
    gbest = gbest if social is None else social
    v = (
        hp.inertia * v
        + hp.c1 * r1 * (pbest - p)
        + hp.c2 * r2 * (gbest - p)
        + hp.c3 * direction
    )
    limit = np.asarray(hp.v_max) * (upper - lower)
    v = np.clip(v, -limit, limit)
    new = p + v
    below, above = new < lower, new > upper
    new = np.where(below, 2 * lower - new, np.where(above, 2 * upper - new, new))
    v = np.where(below | above, -v, v)
    f = fitness(new)
    better = f < np.asarray(state.pbest_fitness)
    pbest = np.where(better[:, None], new, pbest)
    pbest_f = np.where(better, f, np.asarray(state.pbest_fitness))
    return new, v, pbest, pbest_f, pbest[np.argmin(pbest_f)], pbest_f.min()


def test_a_ring_particle_follows_the_best_of_its_neighbourhood():
    """The ring's attractor, against a loop over particles: particle ``i`` takes the
    lowest personal best among ``i - k .. i + k`` (mod ``S``); a step with it is Eq.
    8-9 with that attractor in place of ``gbest``; a ring as wide as the swarm is the
    global best."""
    box = Bounds.box(np.full(3, -1.0), np.full(3, 1.0), REFLECT)
    k1, k2 = jax.random.split(jax.random.key(3))
    state = start(k1, 9, box, lambda p: jnp.sum((p - 0.3) ** 2, axis=-1))
    f = np.asarray(state.pbest_fitness)
    for k in (1, 2):
        want = np.stack([
            np.asarray(state.pbest)[min((j % 9 for j in range(i - k, i + k + 1)),
                                        key=lambda j: f[j])]
            for i in range(9)
        ])  # fmt: skip
        np.testing.assert_array_equal(pso.neighbourhood_best(state, k), want)
    np.testing.assert_array_equal(
        pso.neighbourhood_best(state, 4), np.broadcast_to(state.gbest, (9, 3))
    )
    hp = PSOHyperparams(v_max=0.4)
    positions, moved = pso.ask(k2, state, hp, box, neighbours=1)
    told = pso.tell(moved, positions, jnp.sum((positions - 0.3) ** 2, axis=-1))
    r1, r2 = (np.asarray(r, np.float64) for r in pso_coefficients(k2, (9, 3)))
    social = np.asarray(pso.neighbourhood_best(state, 1), np.float64)
    want = numpy_step(
        state, r1, r2, hp, -np.ones(3), np.ones(3), 0.0,
        lambda p: ((p - 0.3) ** 2).sum(-1), social,
    )  # fmt: skip
    eps = 4 * 16 * np.finfo(np.float32).eps
    np.testing.assert_allclose(told.position, want[0], rtol=eps, atol=eps)
    with pytest.raises(ValueError, match="neighbours must be"):
        pso.PSO(9, box, neighbours=0)


@pytest.mark.parametrize("with_mask", [False, True])
def test_one_ask_tell_step_is_eq_8_9_and_algorithm_1(with_mask):
    # Velocities large enough to reach the walls (reflected, one fold), a frozen
    # dimension and an NG term: each coordinate is a handful of float32 operations on
    # values of order 1, so float32 agrees with float64 to a few ulps of 4.
    box = Bounds.box(np.full(5, -1.0), np.full(5, 1.0), REFLECT)
    mask = np.array([1.0, 0.0, 1.0, 1.0, 0.0]) if with_mask else np.ones(5)
    hp = pso.frozen(PSOHyperparams(v_max=0.4, c3=0.3), jnp.asarray(mask))
    target = np.array([3.0, 0.2, -0.4, 0.9, -3.0])

    def fitness(p):
        return ((p - target) ** 2).sum(-1)

    k1, k2, k3 = jax.random.split(jax.random.key(7), 3)
    state = start(k1, 12, box, lambda p: jnp.sum((p - target) ** 2, axis=-1))
    state = state._replace(velocity=jax.random.uniform(k2, (12, 5), minval=-0.8))
    direction = 2.0 - state.position
    positions, moved = pso.ask(k3, state, hp, box, direction)
    told = pso.tell(moved, positions, jnp.sum((positions - target) ** 2, axis=-1))
    r1, r2 = (np.asarray(r, np.float64) for r in pso_coefficients(k3, (12, 5)))
    want = numpy_step(
        state, r1, r2, hp, -np.ones(5), np.ones(5), np.asarray(direction), fitness
    )
    got = (told.position, told.velocity, told.pbest, told.pbest_fitness)
    got += (told.gbest, told.gbest_fitness)
    eps = 4 * 16 * np.finfo(np.float32).eps
    for name, g, w in zip(
        ("position", "velocity", "pbest", "pbest_fitness", "gbest", "gbest_fitness"),
        got,
        want,
        strict=True,
    ):
        np.testing.assert_allclose(g, w, rtol=eps, atol=eps, err_msg=name)
    assert np.all(np.abs(np.asarray(told.position)) <= 1.0)
    frozen_dims = mask == 0
    np.testing.assert_array_equal(
        np.asarray(told.position)[:, frozen_dims],
        np.asarray(state.position)[:, frozen_dims],
    )
    assert int(told.iteration) == 1


def test_the_strategy_object_minimises_and_reports_what_tell_saw():
    box = Bounds.box(np.full(4, -2.0), np.full(4, 2.0))
    strategy = pso.PSO(num_particles=16, bounds=box)
    params = strategy.default_params
    assert strategy.num_dims == 4 and params == PSOHyperparams()
    x = strategy.draw(jax.random.key(0))
    state = strategy.init(x, sphere(x))

    @jax.jit
    def generation(state, key):
        x, state = strategy.ask(key, state, params)
        fitness = sphere(x).at[0].set(jnp.nan)  # one broken evaluation a generation
        new, metrics = strategy.tell(x, fitness, state)
        # Independently: the finite fitnesses' min and mean, the bests that fell.
        finite = fitness[1:]
        assert metrics.generation_best.shape == ()
        want = (
            jnp.min(finite),
            jnp.mean(finite),
            jnp.sum(fitness[1:] < state.pbest_fitness[1:]),
        )
        return new, (metrics, want)

    state, (metrics, want) = jax.lax.scan(
        generation, state, jax.random.split(jax.random.key(1), 60)
    )
    np.testing.assert_allclose(metrics.generation_best, want[0], rtol=1e-6)
    np.testing.assert_allclose(metrics.generation_mean, want[1], rtol=1e-5)
    np.testing.assert_array_equal(metrics.improved, want[2])
    assert np.all(np.diff(metrics.best_fitness) <= 0)
    assert float(metrics.best_fitness[-1]) < 1e-4  # the sphere's minimum, 0 at 0.5
    with pytest.raises(ValueError, match=r"positions must have shape \(S, d\)"):
        strategy.init(x[:3], sphere(x[:3]))
    with pytest.raises(ValueError, match="num_particles"):
        pso.PSO(num_particles=2.5, bounds=box)
