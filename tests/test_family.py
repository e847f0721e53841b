"""The gait family: its points lifted into the control box against a construction
in NumPy, and PSO's search through it into the whole box."""

import math

import jax
import numpy as np
import pytest

import onn_jax as oj
from onn_jax.sim import (
    ControlConfig,
    control_box,
    family_box,
    family_size,
    family_theta,
    make_robot,
    robot_spec,
    train_control,
)

pytest.importorskip("dm_control")
from onn_jax import suite

pytestmark = pytest.mark.xdist_group("suite")


@pytest.fixture(scope="module")
def hopper():
    return make_robot(suite.suite_model("hopper"), suite.suite_mapping("hopper"))


@pytest.mark.parametrize("get_up", ["none", "gate"])
def test_a_family_point_is_one_waveform_shifted_along_the_joints(hopper, get_up):
    """Against a NumPy construction of the module's equations: ``w_jk = a_k``,
    ``v1_jk = min((k + 1) f, v1_max)``, ``v2_jk = psi_k``, ``bias_j = b_j``, ``d`` on
    edge ``(i, j)`` ``= -phi (j - i)`` modulo ``2 pi``, no neuron gains, ``K_q[s, j]
    = r_s``, a get-up mode shut; the family's box inside the whole box's ranges."""
    spec = robot_spec(hopper, neurons_per_joint=3)
    s, j, n, p = hopper.map.num_sensors, spec.num_joints, 3, spec.num_params
    box = control_box(spec, s, ControlConfig(get_up=get_up))
    fbox = family_box(spec, s, box)
    assert fbox.lower.shape == (family_size(spec, s),) == (2 + 2 * n + j + s,)
    z = oj.pso.draw(jax.random.key(1), 6, fbox)
    theta = np.asarray(family_theta(spec, s, box, z))
    assert theta.shape == (6, box.lower.size)
    assert np.all((theta >= box.lower) & (theta <= box.upper))
    z = np.asarray(z, np.float64)
    f, phi, a, psi = z[:, 0], z[:, 1], z[:, 2 : 2 + n], z[:, 2 + n : 2 + 2 * n]
    b, r = z[:, 2 + 2 * n : 2 + 2 * n + j], z[:, 2 + 2 * n + j :]
    net = oj.network.unravel_params(spec, theta[:, :p])
    np.testing.assert_allclose(net.w, np.broadcast_to(a[:, None], (6, j, n)), rtol=1e-6)
    harmonics = np.minimum(f[:, None] * np.arange(1, n + 1), spec.v1_max)
    np.testing.assert_allclose(
        net.v1, np.broadcast_to(harmonics[:, None], (6, j, n)), rtol=1e-6
    )
    np.testing.assert_allclose(net.v2, np.broadcast_to(psi[:, None], (6, j, n)),
                               rtol=1e-6)  # fmt: skip
    np.testing.assert_allclose(net.bias, b, rtol=1e-6)
    lag = np.asarray([e[1] - e[0] for e in spec.inter_edges], np.float64)
    # float32 phases of a few radians: 1e-5 covers the wrap's rounding.
    np.testing.assert_allclose(
        np.cos(np.asarray(net.d, np.float64) + phi[:, None] * lag), 1, atol=1e-5
    )
    k = s * j
    np.testing.assert_array_equal(theta[:, p : p + 2 * k], 0)
    np.testing.assert_allclose(
        theta[:, p + 2 * k : p + 3 * k].reshape(6, s, j),
        np.broadcast_to(r[:, :, None], (6, s, j)),
        rtol=1e-6,
    )
    if get_up == "gate":  # no law, no gate weights, the gate's bias at its lowest
        np.testing.assert_array_equal(theta[:, p + 3 * k : -1], 0)
        np.testing.assert_array_equal(theta[:, -1], box.lower[-1])
    assert float(fbox.lower[0]) == pytest.approx(2 * math.pi * 0.3, rel=1e-6)
    assert float(fbox.upper[0]) == pytest.approx(spec.v1_max, rel=1e-6)


def test_the_family_share_is_psos_and_its_handover_keeps_the_best():
    """PSO's default spends half its iterations in the family, then the whole box
    from its bests: the best found never worsens across the handover (the family's
    best is particle 0 of the whole box's swarm, its score the same); evosax's
    methods have no family stage and refuse one."""
    assert ControlConfig().family_share == 0.5
    assert ControlConfig(method="cma_es").family_share == 0.0
    with pytest.raises(ValueError, match="family is PSO's"):
        ControlConfig(method="cma_es", family=0.5)
    # The swimmer: its reward (the distance to the target) differs between any two
    # controllers, so the history's order is tested, not a run of zeros.
    name = "swimmer-swimmer6"
    model = suite.suite_model(name)
    robot = make_robot(model, suite.suite_mapping(name, sensors="torso"))
    spec = robot_spec(robot)
    task = suite.suite_task(name, model)
    starts = suite.suite_starts(name, [11, 12])
    config = ControlConfig(num_particles=4, iterations=4, starts=2, horizon=20)
    res = train_control(jax.random.key(0), robot, spec, task, starts, config)
    assert res.iterations == 4 and np.all(np.diff(res.history) <= 0)
    assert np.all(np.isfinite(res.history)) and res.history[0] < 0
    # One iteration is the family's alone: the controller is a family point (one
    # fundamental and its harmonics for every joint, no neuron gains).
    first = train_control(
        jax.random.key(0), robot, spec, task, starts,
        ControlConfig(num_particles=4, iterations=1, starts=2, horizon=20),
    )  # fmt: skip
    v1 = np.asarray(first.params.v1)
    f = v1[0, 0]
    want = np.minimum(f * np.arange(1, 3), spec.v1_max)
    np.testing.assert_allclose(v1, np.broadcast_to(want, v1.shape), rtol=1e-6)
    np.testing.assert_array_equal(first.gains.pa, 0)


def test_a_warm_start_skips_the_family_and_is_never_lost(hopper):
    """With a warm start PSO searches the whole box alone past the family's share
    (its first particle the warm start): the controller returned scores at least
    what the warm start does on the training starts."""
    from onn_jax._src.sim.learn import unpack
    from onn_jax.sim import FeedbackGains, task_returns

    name = "hopper-hop"
    model = suite.suite_model("hopper")
    spec = robot_spec(hopper)
    task = suite.suite_task(name, model)
    starts = suite.suite_starts(name, [11, 12])
    s = hopper.map.num_sensors
    box = control_box(spec, s, ControlConfig())
    z = oj.pso.draw(jax.random.key(2), 1, family_box(spec, s, box))
    params, gains = unpack(spec, family_theta(spec, s, box, z)[0], s)
    config = ControlConfig(num_particles=4, iterations=3, starts=2, horizon=15)
    res = train_control(
        jax.random.key(0), hopper, spec, task, starts, config, params=params,
        gains=gains,
    )  # fmt: skip
    assert res.iterations == 3
    batch = jax.tree.map(lambda x: x[None], (params, gains))
    warm = float(np.mean(task_returns(hopper, spec, *batch, task, starts, 15)))
    assert res.train_return >= warm - 1e-6
    assert isinstance(res.gains, FeedbackGains)
