"""The control suite's walker: loaded from dm_control, run through the robot path, its
reward and physics checked against dm_control's own."""

import copy
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import onn_jax as oj
from onn_jax.sim import make_robot, rollout, walker_params

pytest.importorskip("dm_control")
from dm_control import suite as dm_suite
from dm_control.utils import rewards
from mujoco import mjx

from onn_jax import suite
from onn_jax._src.sim.suite import TORSO_Z

pytestmark = pytest.mark.xdist_group("suite")
SPEC = suite.walker_spec()


@pytest.fixture(scope="module")
def walker():
    model = suite.walker_model()
    return model, make_robot(model, suite.walker_mapping())


@pytest.fixture(scope="module")
def trajectory():
    """30 control steps of dm_control's walker-walk under seeded random actions:
    the actions, the state after each step and the suite's reward."""
    env = dm_suite.load("walker", "walk", task_kwargs={"random": 3})
    env.reset()
    rng = np.random.default_rng(0)
    start = (env.physics.data.qpos.copy(), env.physics.data.qvel.copy())
    rows = []
    for _ in range(30):
        action = rng.uniform(-1, 1, 6)
        step = env.step(action)
        d = env.physics.data
        rows.append((action, d.qpos.copy(), d.qvel.copy(), d.xpos.copy(),
                     d.xmat.reshape(-1, 3, 3).copy(), d.sensordata.copy(),
                     step.reward))  # fmt: skip
    return start, [np.stack(c) for c in zip(*rows, strict=True)]


def test_the_walker_loads_as_a_six_output_robot(walker):
    model, robot = walker
    assert model.nu == 6 and robot.map.num_outputs == 6 and robot.map.num_sensors == 3
    assert robot.map.substeps * model.opt.timestep == pytest.approx(suite.CONTROL_DT)
    assert robot.map.fall == ()  # the suite's episodes never end early


def test_a_training_fall_height_stops_the_return_where_the_torso_drops(walker):
    """With ``fall_height`` the walker has fallen at the first step whose torso
    (MuJoCo's ``xpos``, not the mapping's ``rootz``) is below it or whose pitch
    passes 1 rad; the task's return counts only the steps before."""
    import mujoco

    model, _ = walker
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    torso = model.body("torso").id
    assert data.xpos[torso, 2] == pytest.approx(TORSO_Z)
    robot = make_robot(model, suite.walker_mapping(fall_height=1.1))
    params, _ = walker_params()
    # The biped's controller topples the walker within a second.
    p = jax.tree.map(lambda x: x[None], params)
    task = suite.WalkerTask.of(model, "stand")
    n = 60
    m, (qpos, _) = rollout(robot, SPEC, p, n, engine="cpu", task=task, record=True)
    height, pitch = [], []
    for q in qpos[0]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        height.append(data.xpos[torso, 2])
        pitch.append(q[2])
    down = np.nonzero((np.asarray(height) <= 1.1) | (np.abs(pitch) >= 1.0))[0]
    assert bool(m.fell[0]) and len(down) > 0
    assert float(m.time_alive[0]) == pytest.approx(down[0] * SPEC.dt)
    free = rollout(walker[1], SPEC, p, n, engine="cpu", task=task)
    assert float(free.task_return[0]) > float(m.task_return[0])


def test_tolerance_equals_dm_controls():
    x = np.linspace(-3, 4, 701)
    for args in ((1.2, np.inf, 0.6, "gaussian", 0.1), (1.0, np.inf, 0.5, "linear", 0.5),
                 (0.0, 0.0, 0.0, "gaussian", 0.1), (0.0, 0.0, 1.0, "quadratic", 0.0),
                 (10.0, np.inf, 10.0, "linear", 0.0),
                 (0.0, 0.1, 0.5, "long_tail", 0.1)):  # fmt: skip
        lo, hi, margin, sigmoid, at = args
        want = rewards.tolerance(x, (lo, hi), margin, sigmoid, at)
        got = suite.tolerance(jnp.asarray(x), lo, hi, margin, sigmoid, at)
        np.testing.assert_allclose(got, want, atol=1e-6)  # float32 of exp and ratios


def _task_states(name, steps=30, seed=3):
    """``steps`` control steps of the suite's task ``name`` under seeded random
    actions: the states after each step as :class:`onn_jax.suite.TaskInputs` (float64,
    stacked) and the suite's reward of each."""
    domain, task = name.split("-")
    env = dm_suite.load(domain, task, task_kwargs={"random": seed})
    env.reset()
    rng = np.random.default_rng(0)
    rows, rewards_ = [], []
    for _ in range(steps):
        action = rng.uniform(-1, 1, env.action_spec().shape)
        step = env.step(action)
        d = env.physics.data
        rows.append(suite.TaskInputs(
            d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.xpos.copy(),
            d.xmat.reshape(-1, 3, 3).copy(), d.xipos.copy(), d.sensordata.copy(),
        ))  # fmt: skip
        rewards_.append(step.reward)
    # And the standing pose driven forward at speeds across every task's slope (-1 to
    # 12 m/s): random actions from a fallen start hardly move the robots.
    # The swimmer's reward is where its nose is: at qpos0 (heading 0), moved to 0 to
    # 1.5 m beside the target.
    q, v = env.physics.model.qpos0.copy(), np.zeros(env.physics.model.nv)
    for speed in np.linspace(-1.0, 12.0, 14):
        with env.physics.reset_context():
            env.physics.data.qpos[:], env.physics.data.qvel[:] = q, v
            if domain == "swimmer":
                m = env.physics.named.model
                nose = m.body_pos["head", :2] + m.geom_pos["nose", :2]
                target = m.geom_pos["target", :2]
                env.physics.data.qpos[:2] += target - nose + [(speed + 1) / 9, 0]
            elif "rootx" in env.physics.named.data.qvel.axes.row.names:
                env.physics.named.data.qvel["rootx"] = speed
            else:  # a free root, its frame the world's at qpos0
                env.physics.named.data.qvel["root"][0] = speed
        d = env.physics.data
        rows.append(suite.TaskInputs(
            d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.xpos.copy(),
            d.xmat.reshape(-1, 3, 3).copy(), d.xipos.copy(), d.sensordata.copy(),
        ))  # fmt: skip
        rewards_.append(env.task.get_reward(env.physics))
    return jax.tree.map(lambda *x: np.stack(x), *rows), np.asarray(rewards_)


@pytest.mark.parametrize("name", suite.TASKS)
def test_each_built_in_reward_equals_dm_controls_on_its_states(name):
    """Every built-in task's reward in JAX (float32) against the suite's own on the
    same 44 states; the rewards are bounded ratios, exponentials and products of
    values of order 1 to 10, so float32 holds them to 1e-5."""
    inputs, want = _task_states(name)
    assert np.ptp(want) > 0.3  # the states tell rewards apart
    got = jax.vmap(suite.suite_task(name))(jax.tree.map(jnp.asarray, inputs))
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_the_walker_reward_in_mjx_equals_dm_controls(walker, trajectory):
    """MJX's own kinematics and sensors of dm_control's states (float32 forward)."""
    model, _ = walker
    _, (_, qpos, qvel, _, _, _, reward) = trajectory
    task = suite.WalkerTask.of(model, "walk")
    m = mjx.put_model(model)

    def reward_of(q, v):
        d = mjx.forward(m, mjx.make_data(m).replace(qpos=q, qvel=v))
        x = suite.TaskInputs(d.qpos, d.qvel, d.ctrl, d.xpos, d.xmat, d.xipos,
                             d.sensordata)  # fmt: skip
        return task(x)

    got = jax.jit(jax.vmap(reward_of))(jnp.asarray(qpos), jnp.asarray(qvel))
    # float32 kinematics of a 1.3 m tall walker: 1e-6 m in the height, and the reward's
    # slopes are at most a few per metre and per metre a second.
    np.testing.assert_allclose(got, reward, atol=1e-5)


def test_suite_starts_are_the_suites_own_episode_starts():
    """``suite_starts`` gives what ``env.reset()`` leaves for each seed: equal to a
    fresh environment's, different from seed to seed."""
    starts = suite.suite_starts("hopper-hop", [5, 6])
    env = dm_suite.load("hopper", "hop", task_kwargs={"random": 6})
    env.reset()
    np.testing.assert_array_equal(starts.qpos[1], env.physics.data.qpos)
    np.testing.assert_array_equal(starts.qvel[1], env.physics.data.qvel)
    assert not np.allclose(starts.qpos[0], starts.qpos[1])


def test_upright_starts_are_the_standing_pose_with_the_evaluations_noise():
    """``protocol="upright"`` draws what the upright evaluation starts from: the
    model's standing pose plus uniform noise of the generator seeded by the seed."""
    starts = suite.suite_starts("walker-walk", [3, 4], protocol="upright")
    model = suite.suite_model("walker")
    qpos, qvel = suite.upright_state(model, np.random.default_rng(4), 0.01)
    np.testing.assert_array_equal(starts.qpos[1], qpos)
    np.testing.assert_array_equal(starts.qvel[1], qvel)
    assert np.max(np.abs(starts.qpos - model.qpos0)) <= 0.01
    assert not np.array_equal(starts.qpos[0], starts.qpos[1])
    with pytest.raises(ValueError, match="protocol must be"):
        suite.suite_starts("walker-walk", [0], protocol="lying")


@pytest.mark.parametrize("solver", [None, (10, 20)], ids=["model", "capped"])
def test_mjx_physics_follows_dm_controls_on_the_same_actions(
    walker, trajectory, solver
):
    """The model's solver (100 iterations, 50 line-search) and the cap that
    ``bench_walker_suite.py --solver-iterations 10 --ls-iterations 20`` trains with."""
    model, _ = walker
    (q0, v0), (actions, qpos, *_) = trajectory
    if solver is not None:
        model = copy.deepcopy(model)  # the module's walker stays as loaded
        model.opt.iterations, model.opt.ls_iterations = solver
    m = mjx.put_model(model)

    def control_step(d, action):
        d = d.replace(ctrl=action)
        d = jax.lax.fori_loop(0, suite.PHYSICS_STEPS, lambda _, x: mjx.step(m, x), d)
        return d, d.qpos

    d0 = mjx.make_data(m).replace(qpos=jnp.asarray(q0), qvel=jnp.asarray(v0))
    _, got = jax.jit(lambda d, a: jax.lax.scan(control_step, d, a))(
        d0, jnp.asarray(actions, jnp.float32)
    )
    # float32 MJX against dm_control's float64 C engine over 300 physics steps with
    # contacts (the random start falls onto the floor): as for the biped, 1e-2.
    np.testing.assert_allclose(got, qpos, atol=1e-2)


@pytest.mark.slow
def test_the_controller_in_dm_control_equals_the_c_engine_loop_and_mjx(walker):
    """The same controller, the same start (upright, no noise), 40 control steps:
    dm_control's own physics and reward against the project's loop on MuJoCo's C
    engine (the same float64 physics), and the loop on MJX with the task's reward."""
    model, robot = walker
    params, gains = walker_params()
    gains = gains._replace(pa=0.05 * jnp.ones_like(gains.pa))  # some feedback
    task = suite.WalkerTask.of(model, "walk")
    one = jax.tree.map(lambda x: x[None], (params, gains))
    n = 40
    dm = suite.evaluate(SPEC, params, gains, protocol="upright", episodes=1,
                        steps=n, noise=0.0)  # fmt: skip
    c = rollout(robot, SPEC, one[0], n, one[1], engine="cpu", task=task)
    np.testing.assert_allclose(c.task_return, dm.returns, rtol=1e-5)  # float32 sums
    assert 0 < float(dm.returns[0]) <= n
    # MJX closes the same loop: a return of the same kind, not the same to float32
    # (where the feet touch the floor exactly, at the start, MJX finds contacts a
    # physics step before the C engine, and the PD law, saturated at the start,
    # carries the difference on; the open-loop physics test above bounds MJX).
    j = rollout(robot, SPEC, one[0], n, one[1], task=task)
    assert np.isfinite(j.task_return).all() and 0 < float(j.task_return[0]) <= n


def _small_feedback_controller(name):
    """The suite task ``name``'s model, torso mapping, robot, network, and a random
    network with some feedback of every sensor (``pa = 0.05``)."""
    model = suite.suite_model(name)
    mapping = suite.suite_mapping(name, sensors="torso")
    robot = make_robot(model, mapping)
    spec = oj.sim.robot_spec(robot)
    params = oj.init_params(jax.random.key(1), spec)
    gains = oj.sim.FeedbackGains.zeros(spec, num_sensors=robot.map.num_sensors)
    gains = gains._replace(pa=0.05 * jnp.ones_like(gains.pa))
    return model, mapping, robot, spec, params, gains


def test_the_quadrupeds_tendon_servos_in_the_c_engine_loop_equal_dm_control():
    """The quadruped (twelve filtered position servos, eight on fixed tendons, a free
    root) from the suite's own first episode: dm_control's physics and reward against
    the project's loop on MuJoCo's C engine from the same state, 40 control steps with
    some feedback of its torso's sensors. The same float64 physics and controls, so
    the returns agree to float32 sums."""
    model, mapping, robot, spec, params, gains = _small_feedback_controller(
        "quadruped-walk"
    )
    n = 40
    dm = suite.evaluate(spec, params, gains, task="quadruped-walk", episodes=1,
                        steps=n, mapping=mapping)  # fmt: skip
    one = jax.tree.map(lambda x: x[None], (params, gains))
    start = suite.suite_starts("quadruped-walk", [0])
    task = suite.suite_task("quadruped-walk", model)
    c = rollout(robot, spec, one[0], n, one[1], engine="cpu", task=task, start=start)
    assert 0 < float(dm.returns[0]) <= n
    np.testing.assert_allclose(c.task_return, dm.returns, rtol=1e-5)


def test_bad_evaluation_input_is_named():
    params, gains = walker_params()
    with pytest.raises(ValueError, match="protocol"):
        suite.evaluate(SPEC, params, gains, protocol="sideways")
    with pytest.raises(ValueError, match="control step"):
        suite.evaluate(oj.NetworkSpec.biped(), params, gains)
    with pytest.raises(ValueError, match="task"):
        suite.WalkerTask.of(suite.walker_model(), "hop")
    with pytest.raises(ValueError, match="one of walker-stand"):
        suite.suite_task("walker-crawl")
    with pytest.raises(ValueError, match="no upright protocol"):
        suite.suite_starts("swimmer-swimmer6", [0], protocol="upright")
    with pytest.raises(ValueError, match="'swimmer-swimmer6' or"):
        suite.suite_model("swimmer")
    with pytest.raises(ValueError, match="'swimmer6' for this 6-link"):
        suite.suite_task("swimmer-swimmer15", suite.suite_model("swimmer-swimmer6"))


def test_a_robots_network_follows_its_mapping_and_eulers_bound():
    from onn_jax.sim import make_robot, robot_spec

    model = suite.suite_model("hopper")
    robot = make_robot(model, suite.suite_mapping("hopper"))
    spec = robot_spec(robot, neurons_per_joint=2, max_frequency=3.0)
    assert spec.num_joints == model.nu == 4
    assert spec.dt == pytest.approx(0.02)  # the hopper's control step
    assert spec.T2 * spec.v1_max**2 * spec.dt < 1  # Eq. 2's Euler step is stable
    assert spec.inter_edges == ((0, 1), (0, 2), (0, 3))
    with pytest.raises(ValueError, match="Nyquist"):
        robot_spec(robot, max_frequency=30.0)


def test_the_rhythmic_swarm_holds_one_rhythm_a_particle_in_the_box():
    """Every first position lies in the box; neuron ``k`` of every joint runs at the
    ``k + 1``-th harmonic of one frequency (clipped to the band) at one phase; an odd
    particle's shifts are ``d_0j = wrap(-phi j)``, so ``d_0j = j d_01`` modulo ``2
    pi``; the biases and the feedback lie within a quarter of their half-widths, a
    sensor's reflex one value for every joint; the draw is the key's."""
    from onn_jax.sim import ControlConfig, control_box, rhythmic_draw, robot_spec

    robot = make_robot(suite.suite_model("hopper"), suite.suite_mapping("hopper"))
    spec = robot_spec(robot, neurons_per_joint=3)
    s, j, p = robot.map.num_sensors, spec.num_joints, spec.num_params
    box = control_box(spec, s, ControlConfig(get_up="gate"))
    x = rhythmic_draw(jax.random.key(3), spec, box, 8, s)
    np.testing.assert_array_equal(x, rhythmic_draw(jax.random.key(3), spec, box, 8, s))
    assert x.shape == (8, box.lower.size)
    assert bool(jnp.all((x >= box.lower) & (x <= box.upper)))
    v1 = oj.network.unravel_params(spec, x[:, :p]).v1
    f = v1[:, :1, :1]
    assert float(jnp.ptp(f)) > 0  # the particles differ
    want = jnp.minimum(f * jnp.arange(1, 4), spec.v1_max)
    np.testing.assert_allclose(v1, jnp.broadcast_to(want, v1.shape), rtol=1e-6)
    net = oj.network.unravel_params(spec, x[:, :p])
    np.testing.assert_array_equal(net.v2, jnp.broadcast_to(net.v2[:, :1], net.v2.shape))
    top = oj.network.unravel_params(spec, box.upper[:p]).bias
    assert bool(jnp.all(jnp.abs(net.bias) <= 0.25 * top + 1e-6))
    d = net.d
    to = jnp.asarray([e[1] for e in spec.inter_edges], jnp.float32)
    # float32 phases of a few radians: 1e-5 covers the wrap's rounding.
    np.testing.assert_allclose(jnp.cos(d[1::2] - to * d[1::2, :1]), 1, atol=1e-5)
    centre, half = (box.upper + box.lower)[p:] / 2, (box.upper - box.lower)[p:] / 2
    assert bool(jnp.all(jnp.abs(x[:, p:] - centre) <= 0.25 * half + 1e-6))
    reflex = x[:, p + 2 * s * j : p + 3 * s * j].reshape(8, s, j)
    np.testing.assert_array_equal(
        reflex, jnp.broadcast_to(reflex[..., :1], reflex.shape)
    )
    with pytest.raises(ValueError, match="swarm is PSO's"):
        ControlConfig(method="cma_es", swarm="rhythmic")


@pytest.mark.parametrize(
    "method, get_up",
    [("pso", "none"), ("cma_es", "none"), ("open_es", "none"), ("pso", "gate")],
)
def test_control_training_scores_what_rollout_reproduces(method, get_up, tmp_path):
    """With fixed training starts, the returned training return is the mean task
    return of the best controller over the training starts, as a rollout from the
    same starts on the same engine gives it, for the swarm and for evosax's
    strategies, with and without the get-up mode; the best never worsens; the
    controller file keeps the network and the mode."""
    from onn_jax.sim import (
        ControlConfig,
        load_controller,
        load_spec,
        make_robot,
        robot_spec,
        save_controller,
        train_control,
    )

    name = "hopper-hop"
    model = suite.suite_model("hopper")
    robot = make_robot(model, suite.suite_mapping("hopper"))
    spec = robot_spec(robot)
    starts = suite.suite_starts(name, [11, 12])
    config = ControlConfig(
        method=method, num_particles=4, iterations=2, starts=2, horizon=15,
        get_up=get_up, training_starts="fixed",
    )  # fmt: skip
    res = train_control(
        jax.random.key(0), robot, spec, suite.suite_task(name, model), starts, config
    )
    assert res.iterations == 2 and np.all(np.diff(res.history) <= 0)
    best = jax.tree.map(
        lambda x: jnp.repeat(x[None], 2, axis=0), (res.params, res.gains)
    )
    m = rollout(
        robot, spec, best[0], 15, best[1], engine="cpu",
        task=suite.suite_task(name, model), start=starts,
    )  # fmt: skip
    assert res.train_return == pytest.approx(float(np.mean(m.task_return)), abs=1e-5)
    path = str(tmp_path / "c.npz")
    save_controller(path, res.params, res.gains, spec=spec)
    assert load_spec(path) == spec
    params, gains = load_controller(path)
    np.testing.assert_array_equal(params.w, res.params.w)
    assert gains.has_mode == res.gains.has_mode == (get_up == "gate")
    for got, want in zip(gains, res.gains, strict=True):
        np.testing.assert_array_equal(got, want)
    if get_up == "gate":  # the mode's shape is the robot's: S sensors, J joints
        assert gains.recover.shape == (robot.map.num_sensors, spec.num_joints)
        assert gains.gate.shape == (robot.map.num_sensors,)
        assert gains.gate_bias.shape == ()


def test_fresh_training_starts_return_the_mean_that_validates_best():
    """evosax's methods draw new training starts every iteration (asked for in
    order) and return the search's mean chosen on the validation starts: the
    returned return is a rollout's from those starts, the choice never worsens, the
    strategy restarts exactly where the choice stalled, and with no iteration it is
    the warm start itself; a run without draws or validation starts is refused, and
    so is PSO with fresh starts or restarts."""
    from onn_jax.sim import ControlConfig, make_robot, robot_spec, train_control

    name = "hopper-hop"
    model = suite.suite_model("hopper")
    robot = make_robot(model, suite.suite_mapping("hopper"))
    spec = robot_spec(robot)
    task = suite.suite_task(name, model)
    asked = []

    def draw(i):
        asked.append(i)
        return suite.suite_starts(name, [100 + 2 * i, 101 + 2 * i])

    validation = suite.suite_starts(name, [50, 51, 52])
    config = ControlConfig(
        method="cma_es", num_particles=4, iterations=3, starts=2, horizon=15
    )
    assert config.fresh_starts and not ControlConfig().fresh_starts  # PSO: fixed
    res = train_control(
        jax.random.key(0), robot, spec, task, draw(0), config, draw=draw,
        validation=validation,
    )  # fmt: skip
    assert asked == [0, 1, 2, 3] and np.all(np.diff(res.history) <= 0)
    one = jax.tree.map(
        lambda x: jnp.repeat(x[None], 3, axis=0), (res.params, res.gains)
    )
    m = rollout(robot, spec, one[0], 15, one[1], engine="cpu", task=task,
                start=validation)  # fmt: skip
    assert res.train_return == pytest.approx(float(np.mean(m.task_return)), abs=1e-5)
    # A restart after every iteration that found no better mean, and only then.
    again = train_control(
        jax.random.key(2), robot, spec, task, draw(0),
        dataclasses.replace(config, iterations=6, restart=1), draw=draw,
        validation=validation,
    )  # fmt: skip
    assert 0 < again.restarts == int(np.sum(np.diff(again.history) >= 0))
    warm = train_control(
        jax.random.key(1), robot, spec, task, draw(0),
        dataclasses.replace(config, iterations=0), params=res.params,
        gains=res.gains, draw=draw, validation=validation,
    )  # fmt: skip
    np.testing.assert_allclose(warm.params.w, res.params.w, atol=1e-6)
    assert warm.train_return == pytest.approx(res.train_return, abs=1e-5)
    with pytest.raises(ValueError, match="give draw and validation"):
        train_control(jax.random.key(0), robot, spec, task, draw(0), config)
    with pytest.raises(ValueError, match="training_starts='fresh' is for evosax"):
        ControlConfig(training_starts="fresh")
    with pytest.raises(ValueError, match="restart is evosax's"):
        ControlConfig(restart=5)


def test_pso_returns_the_best_that_validates_best():
    """PSO on fixed training starts scores its best on the validation starts each
    time the best improves and returns the one that validates best: its return is a
    rollout's from the validation starts, no worse there than the last best (which
    the same search, choosing on the training starts, returns), and the choice never
    worsens; choosing on the training starts is refused with fresh ones."""
    from onn_jax.sim import ControlConfig, make_robot, robot_spec, train_control

    name = "hopper-hop"
    model = suite.suite_model("hopper")
    robot = make_robot(model, suite.suite_mapping("hopper"))
    spec = robot_spec(robot)
    task = suite.suite_task(name, model)
    starts = suite.suite_starts(name, [100, 101])
    validation = suite.suite_starts(name, [50, 51, 52])
    config = ControlConfig(num_particles=4, iterations=4, starts=2, horizon=15)
    assert config.choose_on == "validation" and not config.fresh_starts

    def on_validation(res):
        one = jax.tree.map(
            lambda x: jnp.repeat(x[None], 3, axis=0), (res.params, res.gains)
        )
        m = rollout(robot, spec, one[0], 15, one[1], engine="cpu", task=task,
                    start=validation)  # fmt: skip
        return float(np.mean(m.task_return))

    res = train_control(
        jax.random.key(3), robot, spec, task, starts, config, validation=validation
    )
    assert 1 <= res.validations <= config.iterations + 1
    assert np.all(np.diff(res.history) <= 0)
    assert res.train_return == pytest.approx(on_validation(res), abs=1e-5)
    last = train_control(
        jax.random.key(3), robot, spec, task, starts,
        dataclasses.replace(config, choose_on="training"), validation=validation,
    )  # fmt: skip
    assert last.validations == 0
    assert res.train_return >= on_validation(last) - 1e-5
    with pytest.raises(ValueError, match="choose_on='training' needs fixed"):
        ControlConfig(method="cma_es", choose_on="training")


def test_the_cli_draws_training_validation_and_held_out_seeds_apart():
    """The training starts of every iteration, the validation starts and the
    held-out episodes (seeded from 0) never share a seed, and a run's draws are the
    same for the same seed."""
    from onn_jax.sim import (
        TRAIN_SEEDS,
        VALIDATION_SEEDS,
        training_seeds,
        validation_seeds,
    )

    first = training_seeds(0, 8, 0)
    np.testing.assert_array_equal(first, TRAIN_SEEDS + np.arange(8))
    later = np.concatenate([training_seeds(0, 8, i) for i in range(1, 200)])
    np.testing.assert_array_equal(later[:8], training_seeds(0, 8, 1))
    assert later.min() >= TRAIN_SEEDS and later.max() < 2**31 - 1
    validation = validation_seeds(0, 16)
    assert validation.min() == VALIDATION_SEEDS
    held_out = np.arange(20)
    drawn = np.concatenate([first, later])
    assert not set(drawn) & set(validation) and not set(drawn) & set(held_out)
    assert not set(validation) & set(held_out)
    assert len(set(later)) > 0.99 * len(later)  # fresh starts, not a few repeated


@pytest.mark.parametrize("protocol, get_up", [("suite", "none"), ("upright", "gate")])
def test_cli_control_then_evaluate_score_the_same_held_out_episodes(
    protocol, get_up, tmp_path, capsys
):
    """``onn-jax control`` (tiny) writes a controller with its network and its
    held-out score; ``onn-jax evaluate`` rebuilds the network (and the get-up mode)
    from the file and scores the same seeded dm_control episodes (the same protocol)
    to the same return."""
    import json

    from onn_jax import cli

    out = str(tmp_path / "ctl")
    argv = ["control", "--suite", "hopper-stand", "--particles", "2", "--iterations",
            "1", "--starts", "1", "--horizon", "10", "--episodes", "2", "--out", out,
            "--protocol", protocol, "--get-up", get_up, "--quiet"]  # fmt: skip
    assert cli.main(argv) == 0
    with open(f"{out}/controller.json") as f:
        info = json.load(f)
    assert info["suite"] == "hopper-stand" and info["iterations"] == 1
    assert info["spec"]["num_joints"] == 4 and info["evaluation"]["episodes"] == 2
    assert info["protocol"] == info["evaluation"]["protocol"] == protocol
    ev = str(tmp_path / "ev")
    argv = ["evaluate", "--suite", "hopper-stand", "--params", f"{out}/controller.npz",
            "--episodes", "2", "--protocol", protocol, "--out", ev,
            "--quiet"]  # fmt: skip
    assert cli.main(argv) == 0
    with open(f"{ev}/evaluation.json") as f:
        again = json.load(f)
    assert again["mean"] == pytest.approx(info["evaluation"]["mean"], rel=1e-12)
    assert again["returns"] == pytest.approx(info["evaluation"]["returns"], rel=1e-12)
    assert np.mean(again["returns"]) == pytest.approx(again["mean"], rel=1e-12)
    assert "mean return" in capsys.readouterr().out


# The suite's rewards written as a mapping's terms (onn_jax.sim.reward): the walker's
# stand = (3 standing + upright) / 4 and walk/run = stand (5 move + 1) / 6; the
# cheetah's run a linear tolerance of the speed alone.
def _walker_terms(speed):
    stand = {"sum": [
        {"height": "torso", "bounds": [1.2, float("inf")], "margin": 0.6,
         "sigmoid": "gaussian", "value_at_margin": 0.1, "weight": 0.75},
        {"upright": "torso", "weight": 0.25},
    ]}  # fmt: skip
    if speed == 0:
        return stand
    move = {"speed": {"sensor": "torso_subtreelinvel"}, "target": speed,
            "margin": speed / 2, "sigmoid": "linear", "value_at_margin": 0.5,
            "weight": 5 / 6, "offset": 1 / 6}  # fmt: skip
    return {"product": [stand, move]}


TERMS = {
    "walker-stand": _walker_terms(0.0),
    "walker-walk": _walker_terms(1.0),
    "walker-run": _walker_terms(8.0),
    "cheetah-run": {"speed": {"sensor": "torso_subtreelinvel"}, "target": 10.0,
                    "margin": 10.0, "sigmoid": "linear", "value_at_margin": 0.0},
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(TERMS))
def test_a_suite_reward_written_as_mapping_terms_equals_dm_controls(name):
    """The declarative terms, evaluated in JAX (float32) on the suite's own states,
    give dm_control's reward: to 1e-5, as for the built-in tasks."""
    from onn_jax.sim import mapped_task, robot_map

    domain = name.split("-")[0]
    model = suite.suite_model(domain)
    mapping = {**suite.suite_mapping(domain), "reward": TERMS[name]}
    task = mapped_task(model, mapping, robot_map(model, mapping))
    inputs, want = _task_states(name)
    got = jax.vmap(task)(jax.tree.map(jnp.asarray, inputs))
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_the_swimmers_view_of_its_target_is_dm_controls():
    """The default mapping's first two signals, the direction to the target from the
    nose along the head's axes (a view of three sensors, divided by its length),
    equal dm_control's own ``nose_to_target()`` over its norm on the suite's states
    (float32 of metre-sized values, the target never within 1 cm of the nose)."""
    from onn_jax._src.sim.signals import sensor_signals

    name = "swimmer-swimmer6"
    model = suite.suite_model(name)
    rmap = make_robot(model, suite.suite_mapping(name)).map
    env = dm_suite.load("swimmer", "swimmer6", task_kwargs={"random": 2})
    env.reset()
    rng = np.random.default_rng(0)
    got, want = [], []
    for _ in range(20):
        env.step(rng.uniform(-1, 1, env.action_spec().shape))
        d = env.physics.data
        x = (jnp.asarray(a, jnp.float32)[None] for a in (d.qpos, d.qvel, d.sensordata))
        got.append(np.asarray(sensor_signals(rmap, *x))[0, :2])
        v = env.physics.nose_to_target()
        assert np.linalg.norm(v) > 0.01
        want.append(v / np.linalg.norm(v))
    assert np.ptp(np.asarray(want)) > 0.01  # the swimmer turns and moves
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_the_swimmers_moved_starts_in_the_c_engine_loop_equal_dm_control():
    """The swimmer's start is the episode's swimmer moved so that the model's target
    sits where the episode's would (:func:`onn_jax.suite.suite_starts`): from it, 40
    control steps of the project's loop on MuJoCo's C engine, with feedback from the
    target's view, give dm_control's return of the episode itself (its physics and
    reward, the target where it put it), to float32 sums. Seed 1's target is close,
    so the return is far from zero."""
    name = "swimmer-swimmer6"
    model, mapping, robot, spec, params, gains = _small_feedback_controller(name)
    n = 40
    dm = suite.evaluate(spec, params, gains, task=name, episodes=2, steps=n, seed=0,
                        mapping=mapping)  # fmt: skip
    start = suite.suite_starts(name, [0, 1])
    env = dm_suite.load("swimmer", "swimmer6", task_kwargs={"random": 1})
    env.reset()
    moved = (
        model.geom("target").pos[:2] - env.physics.named.model.geom_pos["target", :2]
    )
    np.testing.assert_allclose(start.qpos[1, :2], env.physics.data.qpos[:2] + moved)
    np.testing.assert_array_equal(start.qpos[1, 2:], env.physics.data.qpos[2:])
    both = jax.tree.map(lambda x: jnp.stack([x, x]), (params, gains))
    task = suite.suite_task(name, model)
    c = rollout(robot, spec, both[0], n, both[1], engine="cpu", task=task, start=start)
    assert float(dm.returns[1]) > 10
    np.testing.assert_allclose(c.task_return, dm.returns, rtol=1e-5)
