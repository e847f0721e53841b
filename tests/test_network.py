"""Coupled networks: simulate vs closed form, a float64 raw-phase reference, Fig. 5."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import onn_jax as oj
from onn_jax import network

from compiles import count_compiles

# -- an independent float64 reference: Eq. 1-3 on the raw phase c, the coupling law in
# -- its docs/o-neuron.md form, the printed O-function with c mod 2 pi


def o_reference(a, c):
    x = np.mod(c, 2 * math.pi)
    first = x < math.pi
    p2 = np.where(first, (x - math.pi / 2) ** 2, (x - 3 * math.pi / 2) ** 2)
    return np.where(first, 1.0, -1.0) * a * (1 - p2 * (0.5 - p2 * 0.0416))


def leaders_reference(spec):
    """{(joint, neuron) follower: (joint, neuron) leader}, built from the edge lists."""
    out = {}
    for j in range(spec.num_joints):
        for lead, follow in spec.intra_edges:
            out[(j, follow)] = (j, lead)
    for lead_joint, follow_joint in spec.inter_edges:
        out[(follow_joint, 0)] = (lead_joint, 0)
    return out


def theta0_reference(spec, p):
    shift = np.zeros(spec.num_joints)
    pending = list(enumerate(spec.inter_edges))
    placed = set(range(spec.num_joints)) - {j for _, j in spec.inter_edges}
    while pending:
        for e, (i, j) in list(pending):
            if i in placed:
                shift[j] = p.v1[j, 0] / p.v1[i, 0] * shift[i] + p.d[e]
                placed.add(j)
                pending.remove((e, (i, j)))
    return p.v2 + p.v1 / p.v1[:, :1] * shift[:, None]


def reference_run(spec, params, num_steps, pa=None, pb=None, pc=None):
    p = oj.ONNParams(*(np.asarray(x, np.float64) for x in params))
    zeros = np.zeros((num_steps, spec.num_joints, spec.neurons_per_joint))
    pa, pb, pc = (
        zeros if x is None else np.asarray(x, np.float64) for x in (pa, pb, pc)
    )
    theta0 = theta0_reference(spec, p)
    leaders = leaders_reference(spec)
    a, b, c = np.ones_like(p.v1), p.v1.copy(), theta0.copy()
    ys, cs = [], []
    for k in range(num_steps):
        y = np.sum(p.w * o_reference(a, c), axis=-1) + p.bias
        ys.append(np.clip(y, -spec.M1, spec.M1))
        cs.append(c.copy())
        pdc = np.zeros_like(c)
        for f, l in leaders.items():
            rho = p.v1[f] / p.v1[l]
            delta = theta0[f] - rho * theta0[l]
            pdc[f] = spec.kappa * (rho * c[l] + delta - c[f])
        a, b, c = (
            a + (spec.T1 * (1 - a * a) * a + pa[k]) * spec.dt,
            b + (spec.T2 * (p.v1**2 - b * b) * b + pb[k]) * spec.dt,
            c + b * spec.dt + pc[k] + pdc,
        )
    return np.stack(ys), np.stack(cs)


def random_pulses(key, spec, num_steps, scale):
    """Sparse random pulses on random neurons, shape (T, J, N)."""
    k1, k2 = jax.random.split(key)
    shape = (num_steps, spec.num_joints, spec.neurons_per_joint)
    mask = jax.random.uniform(k1, shape) < 0.02
    return jnp.where(mask, jax.random.normal(k2, shape) * scale, 0.0)


# -- the identity that makes imitation fast


@pytest.mark.parametrize("name", ["single_joint", "biped", "biped_master", "chain"])
@pytest.mark.parametrize("batch", [(), (3,), (2, 2)])
def test_unperturbed_simulate_equals_closed_form(specs, name, batch):
    spec = specs[name]
    params = oj.init_params(jax.random.key(7), spec, batch)
    y = oj.simulate(spec, params, 400)
    g = oj.closed_form(spec, params, oj.network.time_grid(spec, 400))
    assert y.shape == batch + (400, spec.num_joints) == g.shape
    np.testing.assert_allclose(y, g, atol=2e-5)


def test_closed_form_of_one_neuron_is_a_sine():
    spec = oj.NetworkSpec.single_joint(neurons=1, M1=10.0)
    params = oj.ONNParams(
        w=jnp.array([[1.3]]),
        v1=jnp.array([[3.0]]),
        v2=jnp.array([[0.4]]),
        bias=jnp.array([0.2]),
        d=jnp.zeros(0),
    )
    t = np.linspace(0, 20, 5001)
    expected = 1.3 * np.sin(3.0 * t + 0.4) + 0.2
    err = np.abs(np.asarray(oj.closed_form(spec, params, t))[:, 0] - expected)
    assert err.max() <= 0.0196 * 1.3 + 1e-5


def test_limiter_bounds_outputs_at_m1():
    spec = oj.NetworkSpec.biped(M1=0.3)
    params = oj.init_params(jax.random.key(3), spec, w_range=(1.0, 2.0))
    y = np.asarray(oj.simulate(spec, params, 200))
    assert np.abs(y).max() == pytest.approx(0.3) and np.abs(y).max() <= 0.3


def test_d_pi_with_equal_joints_is_a_half_period_shift():
    """Right joints copy the left's harmonics; d = pi must delay them by T / 2."""
    spec = oj.NetworkSpec.biped(dt=0.01)
    fundamental = 2 * math.pi  # period 1 s = 100 steps
    harmonics = jnp.array([1.0, 2.0, 3.0]) * fundamental
    key = jax.random.key(5)
    left = oj.init_params(key, spec)
    v1 = jnp.broadcast_to(harmonics, (6, 3))
    w = left.w.at[3:].set(left.w[:3])
    v2 = left.v2.at[3:].set(left.v2[:3])
    bias = left.bias.at[3:].set(left.bias[:3])
    params = oj.ONNParams(w, v1, v2, bias, jnp.full(3, math.pi))
    y = np.asarray(oj.simulate(spec, params, 400))
    np.testing.assert_allclose(y[:-50, 3:], y[50:, :3], atol=5e-5)


# -- perturbed runs against the float64 raw-phase reference


@pytest.mark.parametrize("name,kappa", [("biped", 0.5), ("chain", 1.0), ("biped", 0.0)])
def test_perturbed_simulate_matches_raw_phase_reference(specs, name, kappa):
    spec = network.NetworkSpec(
        **{
            **{f: getattr(specs[name], f) for f in ("num_joints", "neurons_per_joint")},
            "intra_edges": specs[name].intra_edges,
            "inter_edges": specs[name].inter_edges,
            "kappa": kappa,
        }
    )
    keys = jax.random.split(jax.random.key(11), 4)
    params = oj.init_params(keys[0], spec)
    n = 300
    pa = random_pulses(keys[1], spec, n, 3.0)
    pb = random_pulses(keys[2], spec, n, 10.0)
    pc = random_pulses(keys[3], spec, n, 0.3)
    y, states = oj.simulate(
        spec, params, n, oj.network.NeuronInputs(pa, pb, pc), return_states=True
    )
    y_ref, c_ref = reference_run(spec, params, n, pa, pb, pc)
    assert np.abs(y_ref - y_ref[0]).max() > 0.1  # the run is not trivial
    np.testing.assert_allclose(states.c, c_ref, atol=2e-4)
    np.testing.assert_allclose(y, y_ref, atol=2e-4)


# -- Fig. 5: coupled neurons under perturbation


def two_neurons(kappa):
    spec = oj.NetworkSpec.single_joint(neurons=2, kappa=kappa, M1=10.0)
    params = oj.ONNParams(
        w=jnp.ones((1, 2)),
        v1=jnp.array([[math.pi, 2 * math.pi]]),  # Fig. 4: follower at twice the rate
        v2=jnp.array([[2.0, 3.0]]),
        bias=jnp.zeros(1),
        d=jnp.zeros(0),
    )
    return spec, params


def relation_error(states):
    """c_1 - rho c_0 - delta of Fig. 4's pair: zero when the learned relation holds."""
    c = np.asarray(states.c, np.float64)[:, 0]
    return c[:, 1] - 2.0 * c[:, 0] - (3.0 - 2.0 * 2.0)


def leader_pulse(n, field, start, stop, height):
    p = np.zeros((n, 1, 2), np.float32)
    p[start:stop, 0, 0] = height
    return oj.network.NeuronInputs(**{field: jnp.asarray(p)})


@pytest.mark.parametrize("field,height", [("pb", 15.0), ("pc", 0.02)])
def test_fig5_follower_returns_to_learned_phase_relation(field, height):
    n = 800
    inputs = leader_pulse(n, field, 100, 150, height)
    spec, params = two_neurons(0.2)
    _, coupled = oj.simulate(spec, params, n, inputs, return_states=True)
    spec0, _ = two_neurons(0.0)
    _, uncoupled = oj.simulate(spec0, params, n, inputs, return_states=True)
    r, r0 = relation_error(coupled), relation_error(uncoupled)
    assert np.abs(r[:100]).max() < 1e-5  # synchronous before the pulses
    assert np.abs(r[120:150]).max() > 0.05  # the pulse does disturb the relation
    assert np.abs(r[-100:]).max() < 1e-4  # and coupling restores it
    assert np.abs(r0[-100:]).min() > 0.5  # without coupling it stays broken
    # The leader itself keeps the shifted phase: Fig. 2c, no limit cycle for c.
    lead_shift = np.asarray(coupled.c)[-1, 0, 0] - np.asarray(uncoupled.c)[-1, 0, 0]
    assert abs(lead_shift) < 1e-4


def test_coupling_restores_relation_at_rate_one_minus_kappa():
    kappa, area, k0, n = 0.3, 0.4, 50, 120
    spec, params = two_neurons(kappa)
    inputs = leader_pulse(n, "pc", k0, k0 + 1, area)
    _, states = oj.simulate(spec, params, n, inputs, return_states=True)
    r = relation_error(states)
    m = np.arange(40)
    expected = -2.0 * area * (1 - kappa) ** m
    np.testing.assert_allclose(r[k0 + 1 + m], expected, atol=3e-5)


@pytest.mark.parametrize("name", ["biped", "biped_master"])
def test_phase_reset_of_left_hip_reaches_exactly_its_followers(specs, name):
    spec = specs[name]
    params = oj.init_params(jax.random.key(2), spec)
    n, area = 300, 0.5
    pc = np.zeros((n, 6, 3), np.float32)
    pc[20, 0, 0] = area
    _, moved = oj.simulate(
        spec, params, n, oj.network.NeuronInputs(pc=jnp.asarray(pc)), return_states=True
    )
    _, still = oj.simulate(spec, params, n, return_states=True)
    shift = np.asarray(moved.c[-1] - still.c[-1], np.float64)
    reached = np.zeros((6, 1))
    reached[0] = 1.0
    if name == "biped":
        reached[3] = 1.0  # right hip follows left hip; knees and ankles do not
    else:
        reached[:] = 1.0
    v1 = np.asarray(params.v1, np.float64)
    expected = reached * v1 / v1[0, 0] * area
    np.testing.assert_allclose(shift, expected, atol=2e-4)


# -- batching, jit, gradients, recompiles


def test_vmap_and_jit_equal_a_python_loop(biped):
    keys = jax.random.split(jax.random.key(4), 2)
    params = oj.init_params(keys[0], biped, (3,))
    pc = random_pulses(keys[1], biped, 64, 0.2)
    pc_each = jnp.stack([pc, -pc, 2 * pc])
    batched = oj.simulate(biped, params, 64, oj.network.NeuronInputs(pc=pc_each))
    for i in range(3):
        one = jax.tree.map(lambda x, i=i: x[i], params)
        loop = oj.simulate(biped, one, 64, oj.network.NeuronInputs(pc=pc_each[i]))
        np.testing.assert_allclose(batched[i], loop, atol=1e-6)
    jitted = jax.jit(
        lambda p: oj.simulate(biped, p, 64, oj.network.NeuronInputs(pc=pc_each))
    )
    np.testing.assert_allclose(jitted(params), batched, atol=1e-6)


def test_network_step_composes_in_a_user_scan(biped):
    params = oj.init_params(jax.random.key(9), biped)
    pb = random_pulses(jax.random.key(10), biped, 50, 5.0)

    def body(state, pb_k):
        y = oj.network.network_output(biped, params, state)
        return oj.network.network_step(
            biped, params, state, oj.network.NeuronInputs(pb=pb_k)
        ), y

    _, ys = jax.lax.scan(body, oj.network.network_init(biped, params), pb)
    expected = oj.simulate(biped, params, 50, oj.network.NeuronInputs(pb=pb))
    np.testing.assert_allclose(ys, expected, atol=1e-6)


def test_gradients_through_simulate_match_finite_differences():
    spec = oj.NetworkSpec.biped(neurons_per_joint=2, M1=20.0, kappa=0.4)
    with jax.enable_x64(True):
        params = oj.init_params(jax.random.key(1), spec, dtype=jnp.float64)
        flat = oj.ravel_params(params)
        keys = jax.random.split(jax.random.key(2), 3)
        inputs = oj.network.NeuronInputs(
            *(
                random_pulses(k, spec, 30, s)
                for k, s in zip(keys, (2.0, 5.0, 0.2), strict=True)
            )
        )
        weights = jnp.linspace(0.5, 1.5, 30 * 6).reshape(30, 6)

        def loss(theta):
            y = oj.simulate(spec, oj.unravel_params(spec, theta), 30, inputs)
            return jnp.sum(weights * y**2)

        grad = jax.grad(loss)(flat)
        assert np.all(np.isfinite(grad)) and np.abs(grad).max() > 0
        check_grads(loss, (flat,), order=1, modes=("fwd", "rev"), eps=1e-6)


def test_second_call_with_new_values_does_not_recompile(biped):
    p1 = oj.init_params(jax.random.key(1), biped, (5,))
    p2 = oj.init_params(jax.random.key(2), biped, (5,))
    t = oj.network.time_grid(biped, 32)
    oj.simulate(biped, p1, 32)
    oj.closed_form(biped, p1, t)
    later = t + 1.0  # (an eager add compiles a kernel of its own)
    with count_compiles() as seen:
        y2 = oj.simulate(biped, p2, 32)
        oj.closed_form(biped, p2, later)
    assert not seen
    assert not np.allclose(y2, oj.simulate(biped, p1, 32))


# -- parameters


def test_init_params_shapes_ranges_and_reproducibility(biped):
    p = oj.init_params(jax.random.key(0), biped, (4, 2), v1_range=(2.0, 3.0))
    assert p.w.shape == p.v1.shape == p.v2.shape == (4, 2, 6, 3)
    assert p.bias.shape == (4, 2, 6) and p.d.shape == (4, 2, 3)
    assert float(p.v1.min()) >= 2.0 and float(p.v1.max()) <= 3.0
    same = oj.init_params(jax.random.key(0), biped, (4, 2), v1_range=(2.0, 3.0))
    other = oj.init_params(jax.random.key(1), biped, (4, 2), v1_range=(2.0, 3.0))
    for x, y, z in zip(p, same, other, strict=True):
        np.testing.assert_array_equal(x, y)
        assert not np.array_equal(x, z)


def test_ravel_layout_and_round_trip(biped):
    p = oj.init_params(jax.random.key(0), biped, (3,))
    flat = oj.ravel_params(p)
    assert flat.shape == (3, biped.num_params) == (3, 6 * 10 + 3)
    # Eq. 12 order inside joint 0, then its bias; d at the end.
    np.testing.assert_array_equal(
        flat[:, :4],
        jnp.stack([p.w[:, 0, 0], p.v1[:, 0, 0], p.v2[:, 0, 0], p.w[:, 0, 1]], 1),
    )
    np.testing.assert_array_equal(flat[:, 9], p.bias[:, 0])
    np.testing.assert_array_equal(flat[:, -3:], p.d)
    for x, y in zip(oj.unravel_params(biped, flat), p, strict=True):
        np.testing.assert_array_equal(x, y)


def test_spec_is_hashable_and_normalised():
    a = oj.NetworkSpec(num_joints=2, inter_edges=[[0, 1]])
    b = oj.NetworkSpec(num_joints=2, inter_edges=((0, 1),))
    assert a == b and hash(a) == hash(b) and a.inter_edges == ((0, 1),)
    assert a.intra_edges == ((0, 1), (0, 2))
    assert oj.NetworkSpec.biped().joint_names == oj.network.BIPED_JOINTS
    with pytest.raises(dataclasses_frozen_error()):
        a.dt = 0.1


def dataclasses_frozen_error():
    import dataclasses

    return dataclasses.FrozenInstanceError


# -- bad input


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(dt=0.0), "dt must be positive"),
        (dict(dt=float("nan")), "dt must be finite"),
        (dict(T1=150.0), "T1 dt"),
        (dict(T2=1.0), "T2 v1_max"),
        (dict(kappa=1.5), "kappa"),
        (dict(num_joints=0), "num_joints"),
        (dict(neurons_per_joint=2.5), "neurons_per_joint"),
        (dict(intra_edges=((0, 3),)), "out of range"),
        (dict(intra_edges=((1, 1),)), "itself"),
        (dict(intra_edges=((0, 2), (1, 2))), "two leaders"),
        (dict(intra_edges=((1, 2), (2, 1))), "cycle"),
        (dict(intra_edges=((1, 0),)), "cannot follow"),
        (dict(num_joints=3, inter_edges=((0, 1), (1, 2), (2, 0))), "two leaders|cycle"),
        (dict(num_joints=3, inter_edges=((1, 2), (2, 1))), "cycle"),
        (dict(num_joints=2, inter_edges=((0, 2),)), "out of range"),
        (dict(intra_edges="bad"), "pairs"),
        (dict(num_joints=2, joint_names=("a",)), "joint_names"),
    ],
)
def test_malformed_specs_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        oj.NetworkSpec(**kwargs)


def test_bad_params_and_inputs_raise_before_tracing(biped):
    p = oj.init_params(jax.random.key(0), biped, (2,))
    with pytest.raises(ValueError, match=r"params.bias must have shape \(2, 6\)"):
        oj.simulate(biped, p._replace(bias=jnp.zeros((2, 5))), 10)
    with pytest.raises(ValueError, match=r"params.d must have shape"):
        oj.closed_form(biped, p._replace(d=jnp.zeros((2,))), jnp.zeros(3))
    with pytest.raises(ValueError, match=r"params\.w must have shape"):
        oj.simulate(biped, p._replace(w=jnp.zeros(3)), 10)
    with pytest.raises(ValueError, match="NaN or inf"):
        oj.simulate(biped, p._replace(v2=p.v2.at[0, 0, 0].set(jnp.nan)), 10)
    with pytest.raises(ValueError, match="v1_max"):
        oj.simulate(biped, p._replace(v1=p.v1 * 100), 10)
    with pytest.raises(ValueError, match="floating"):
        oj.simulate(biped, p._replace(w=jnp.zeros((2, 6, 3), jnp.int32)), 10)
    with pytest.raises(ValueError, match="num_steps"):
        oj.simulate(biped, p, 0)
    with pytest.raises(ValueError, match=r"inputs.pb must have shape \(10, 6, 3\)"):
        oj.simulate(biped, p, 10, oj.network.NeuronInputs(pb=jnp.zeros((10, 6))))
    with pytest.raises(ValueError, match=r"inputs\.pa contains NaN"):
        oj.simulate(
            biped, p, 10, oj.network.NeuronInputs(pa=jnp.full((10, 6, 3), jnp.inf))
        )
    with pytest.raises(ValueError, match=r"t must have shape \(T,\)"):
        oj.closed_form(biped, p, jnp.zeros((2, 3)))
    with pytest.raises(TypeError, match="ONNParams"):
        oj.simulate(biped, tuple(p), 10)
    with pytest.raises(ValueError, match="v1_range"):
        oj.init_params(jax.random.key(0), biped, v1_range=(1.0, 50.0))
    with pytest.raises(ValueError, match="flat must have shape"):
        oj.unravel_params(biped, jnp.zeros(7))


@pytest.mark.parametrize("name", ["biped", "biped_master", "chain", "single_joint"])
def test_the_two_parameter_layouts_are_one_bijection(specs, name):
    # Flat (ravel_params) and joint coordinates (JointLayout) map into each other
    # exactly; joint coordinates carry an inert D where no edge leads in, which the
    # flat vector drops and flat_to_joints restores as 0.
    spec = specs[name]
    params = oj.init_params(jax.random.key(3), spec)
    flat = oj.ravel_params(params)
    z = oj.network.flat_to_joints(spec, flat)
    lay = oj.network.joint_layout(spec)
    assert z.shape == (spec.num_joints, 3 * spec.neurons_per_joint + 2)
    np.testing.assert_array_equal(oj.network.joints_to_flat(spec, z), flat)
    np.testing.assert_array_equal(z[:, lay.bias], params.bias)
    np.testing.assert_array_equal(z[:, 0 : 3 * spec.neurons_per_joint : 3], params.w)
    edge_of = np.asarray(spec.incoming_edge())
    for j, e in enumerate(edge_of):
        assert float(z[j, lay.d]) == (float(params.d[e]) if e >= 0 else 0.0)
    noisy = z.at[:, lay.d].add(1.0)  # D moved at every joint, edge or none
    back = oj.network.joints_to_params(spec, noisy)
    np.testing.assert_array_equal(back.d, params.d + 1.0)
    np.testing.assert_array_equal(
        oj.ravel_params(back), oj.network.joints_to_flat(spec, noisy)
    )
