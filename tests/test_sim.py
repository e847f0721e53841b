"""The MJX biped: model, batched closed-loop rollouts, the C-engine backend, rendering.

One compiled MJX call (8 rollouts, 1.5 s, recorded) serves most tests: MJX compiles
slowly on a CPU, so its rows are chosen to cover every case at once.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import onn_jax as oj
from onn_jax._src.sim.model import biped_model, standing_qpos, total_mass
from onn_jax.sim import (
    FeedbackGains,
    Push,
    Start,
    make_biped,
    rollout,
    walker_params,
)

# One worker runs the whole module, so its module fixture is computed once.
pytestmark = pytest.mark.xdist_group("sim")

STEPS = 150  # control steps, 1.5 s
SPEC = oj.NetworkSpec.biped()


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


@pytest.fixture(scope="module")
def case():
    params, _ = walker_params()
    rng = np.random.default_rng(0)
    gains = FeedbackGains(
        *(
            jnp.asarray(0.02 * rng.normal(size=(3, 6, 3)), jnp.float32)
            for _ in range(3)
        ),
        jnp.asarray(0.02 * rng.normal(size=(3, 6)), jnp.float32),  # the reflex
    )
    zero = FeedbackGains.zeros(SPEC)
    nan = params._replace(w=params.w.at[0, 0].set(jnp.nan))
    faller = params._replace(bias=params.bias.at[0].add(0.8).at[3].add(0.8))
    rows = [
        (params, zero, 0.0),  # 0 the walker, open loop
        (params, gains, 0.0),  # 1 with feedback
        (nan, zero, 0.0),  # 2 NaN parameters
        (faller, zero, 0.0),  # 3 hips bent back: falls
        (params, zero, 150.0),  # 4 pushed hard at 0.3 s
        (params, zero, 0.0),  # 5-7 copies
        (params, zero, 0.0),
        (params, zero, 0.0),
    ]
    p = _stack([r[0] for r in rows])
    g = _stack([r[1] for r in rows])
    push = Push(
        jnp.asarray([r[2] for r in rows], jnp.float32),
        jnp.full(8, 0.3),
        jnp.full(8, 0.1),
    )
    biped = make_biped(oj.closed_form(SPEC, params, jnp.zeros(1))[0])
    metrics, (qpos, setpoints) = rollout(biped, SPEC, p, STEPS, g, push, record=True)
    return dict(
        biped=biped,
        p=p,
        g=g,
        push=push,
        metrics=metrics,
        qpos=qpos,
        setpoints=setpoints,
    )


def test_model_loads_and_stands_under_pd_for_two_seconds():
    m = biped_model()
    assert (m.nq, m.nv, m.nu) == (9, 9, 6)
    assert 4.5 < total_mass(m) < 5.5
    pose = np.deg2rad([-25.0, 50.0, -25.0, -25.0, 50.0, -25.0])
    d = mujoco.MjData(m)
    d.qpos[:] = standing_qpos(m, pose)
    d.ctrl[:] = pose
    start = d.qpos.copy()
    for _ in range(int(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    assert abs(d.qpos[2]) < 0.05 and abs(d.qpos[1] - start[1]) < 0.01
    np.testing.assert_allclose(d.qpos[3:], pose, atol=0.05)
    # Both soles carry the weight between them.
    assert d.sensordata[3] + d.sensordata[4] == pytest.approx(
        total_mass(m) * 9.81, rel=0.05
    )


def test_batch_under_jit_gives_finite_fitness_and_nan_counts_as_a_fall(case):
    m = case["metrics"]
    for field in m:
        assert field.shape == (8,)
        assert np.all(np.isfinite(np.asarray(field, np.float64))), field
    assert bool(m.fell[2]) and float(m.time_alive[2]) == 0.0
    assert not bool(m.fell[0]) and float(m.time_alive[0]) == pytest.approx(1.5)
    # Identical rows give identical rollouts.
    for field in m:
        assert np.all(np.asarray(field[5:]) == np.asarray(field[0]))


def test_zero_feedback_gains_are_the_open_loop_network(case):
    """With zero gains the set points are exactly the free-running network's."""
    free = oj.simulate(SPEC, jax.tree.map(lambda x: x[0], case["p"]), STEPS)
    np.testing.assert_allclose(case["setpoints"][0], free, rtol=0, atol=1e-6)
    assert not np.allclose(case["setpoints"][1], free, atol=1e-4)  # feedback acts


def test_combined_score_orders_a_walker_above_a_faller(case):
    m = case["metrics"]
    assert bool(m.fell[3]) and not bool(m.fell[0])
    assert float(m.score[0]) > float(m.score[3])
    assert bool(m.fell[4])  # a 150 N push for 0.1 s topples it
    assert float(m.distance[0]) > 0.05  # it walks forward


def test_mjx_and_the_c_engine_agree_on_a_short_horizon(case):
    n = 50  # 0.5 s
    sub = jax.tree.map(lambda x: x[:2], (case["p"], case["g"]))
    _, (qpos, _) = rollout(
        case["biped"], SPEC, sub[0], n, sub[1], engine="cpu", record=True
    )
    # float32 MJX against the float64 C engine, contacts and all: 1e-2 rad.
    np.testing.assert_allclose(case["qpos"][:2, :n, 3:], qpos[:, :, 3:], atol=1e-2)
    np.testing.assert_allclose(case["qpos"][:2, :n, :3], qpos[:, :, :3], atol=5e-3)


@pytest.mark.slow
def test_mjx_warp_meets_the_c_engine_as_the_jax_implementation_does(case):
    # The warp extra, where it installs; Warp compiles its kernels for the CPU here.
    pytest.importorskip("warp")
    n = 50
    sub = jax.tree.map(lambda x: x[:2], (case["p"], case["g"]))
    pose = oj.closed_form(SPEC, walker_params()[0], jnp.zeros(1))[0]
    warp = make_biped(pose, impl="warp")
    _, (qpos, _) = rollout(warp, SPEC, sub[0], n, sub[1], record=True)
    _, (c_qpos, _) = rollout(
        case["biped"], SPEC, sub[0], n, sub[1], engine="cpu", record=True
    )
    # The bounds of test_mjx_and_the_c_engine_agree_on_a_short_horizon.
    np.testing.assert_allclose(np.asarray(qpos)[:, :, 3:], c_qpos[:, :, 3:], atol=1e-2)
    np.testing.assert_allclose(np.asarray(qpos)[:, :, :3], c_qpos[:, :, :3], atol=5e-3)


def test_both_engines_keep_the_reset_step_contract_and_agree_on_a_step():
    """``reset(start)`` and ``step(state, action)`` on MJX and the C engine: the same
    observation layout, ``done`` from the mapping's fall band (a start below it is
    done at once), the forward coordinate, and the same standing state after one
    control step (float32 against float64 physics over 10 ms of contacts: 1e-4; the
    torso pushed into the floor is an ill-conditioned contact, checked for ``done``
    only)."""
    from onn_jax.sim import Action, CEngine, MJXEngine, State

    params, _ = walker_params()
    biped = make_biped(oj.closed_form(SPEC, params, jnp.zeros(1))[0])
    rest = Start.rest(biped)
    low = np.array(rest.qpos)
    low[1] = 0.1  # the torso under the height band's 0.22 m
    start = Start(np.stack([rest.qpos, low]), np.zeros((2, biped.model.nv)))
    ctrl = np.tile(np.asarray(biped.qpos0)[3:], (2, 1))  # hold the pose
    action = Action(ctrl, np.asarray([0.0, 0.0]))
    mjx_engine = MJXEngine(biped.mjx_model, biped.map)
    host = Start(*(np.asarray(x, np.float64) for x in start))
    states = {}
    for name, engine, first in (
        ("mjx", mjx_engine, Start(*(jnp.asarray(x, jnp.float32) for x in start))),
        ("cpu", CEngine(biped), host),
    ):
        reset, step = engine.reset, engine.step
        if name == "mjx":
            reset, step = jax.jit(reset), jax.jit(step)
        s0 = reset(first)
        assert isinstance(s0, State) and s0.obs.qpos.shape == (2, biped.model.nq)
        np.testing.assert_array_equal(np.asarray(s0.done), [False, True])
        np.testing.assert_allclose(np.asarray(s0.metrics["forward"]), rest.qpos[0])
        np.testing.assert_array_equal(np.asarray(s0.reward), 0.0)
        states[name] = step(s0, action)
    np.testing.assert_allclose(
        np.asarray(states["mjx"].obs.qpos[0]), states["cpu"].obs.qpos[0], atol=1e-4
    )


def test_c_engine_zero_gains_equal_no_gains():
    params, _ = walker_params()
    p = _stack([params, params])
    biped = make_biped(oj.closed_form(SPEC, params, jnp.zeros(1))[0])
    a = rollout(biped, SPEC, p, 30, engine="cpu")
    b = rollout(biped, SPEC, p, 30, FeedbackGains.zeros(SPEC, (2,)), engine="cpu")
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_bad_rollout_input_raises(case):
    params, _ = walker_params()
    with pytest.raises(ValueError, match="must have shape"):
        rollout(case["biped"], SPEC, params, 10)
    with pytest.raises(ValueError, match="num_steps"):
        rollout(case["biped"], SPEC, case["p"], 0)
    with pytest.raises(ValueError, match="control period"):
        rollout(case["biped"], oj.NetworkSpec.biped(dt=0.005), case["p"], 10)


def test_rollouts_in_several_calls_are_the_rollouts_of_one_call(case):
    """``max_batch`` (the CPU's default below a jaxlib deadlock) splits the batch into
    calls of one shape, the last padded: each rollout's results are those of the
    single call, to float32 rounding while the trajectories stay close (the first
    20 steps; chaos after contacts may part them later), and the padding is cut."""
    metrics, (qpos, setpoints) = rollout(
        case["biped"], SPEC, case["p"], STEPS, case["g"], case["push"],
        record=True, max_batch=3,
    )  # fmt: skip
    assert qpos.shape == case["qpos"].shape and metrics.score.shape == (8,)
    np.testing.assert_allclose(qpos[:, :20], case["qpos"][:, :20], rtol=0, atol=1e-5)
    np.testing.assert_allclose(
        setpoints[:, :20], case["setpoints"][:, :20], rtol=0, atol=1e-5
    )
    np.testing.assert_array_equal(metrics.fell, case["metrics"].fell)
    with pytest.raises(ValueError, match="max_batch"):
        rollout(case["biped"], SPEC, case["p"], 5, max_batch=0)


def test_both_engines_start_where_they_are_told(case):
    """A :class:`Start` per rollout: MJX (the fixture's compiled call, same shapes)
    and the C engine agree from the same noisy starts as they do from rest, and the
    trajectories part from the rest ones by more than that agreement."""
    biped = case["biped"]
    start = Start.noisy(jax.random.key(3), biped, 8, 0.02)
    _, (qpos, _) = rollout(
        biped, SPEC, case["p"], STEPS, case["g"], case["push"], record=True,
        start=start,
    )  # fmt: skip
    n = 50
    sub = jax.tree.map(lambda x: x[:2], (case["p"], case["g"], start))
    _, (c_qpos, _) = rollout(
        biped, SPEC, sub[0], n, sub[1], engine="cpu", record=True, start=sub[2]
    )
    # As test_mjx_and_the_c_engine_agree_on_a_short_horizon.
    np.testing.assert_allclose(qpos[:2, :n, 3:], c_qpos[:, :, 3:], atol=1e-2)
    np.testing.assert_allclose(qpos[:2, :n, :3], c_qpos[:, :, :3], atol=5e-3)
    assert np.max(np.abs(qpos[:2, :n] - case["qpos"][:2, :n])) > 2e-2
    # The rest start given explicitly is the default, exactly.
    rest = Start.rest(biped)
    a = rollout(biped, SPEC, sub[0], 20, sub[1], engine="cpu")
    b = rollout(biped, SPEC, sub[0], 20, sub[1], engine="cpu", start=rest)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match=r"start.qvel must have shape \(9,\)"):
        rollout(
            biped, SPEC, sub[0], 5, engine="cpu", start=Start(rest.qpos, np.zeros(4))
        )


def test_noisy_starts_stay_in_their_box_and_leave_quaternions_unit():
    """Uniform noise of +-noise on every position coordinate but a free joint's
    quaternion, and on every velocity; the same key gives the same starts."""
    import types

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/>"
        "<body><joint type='hinge'/><geom size='.1'/></body></body>"
        "</worldbody></mujoco>"
    )
    robot = types.SimpleNamespace(model=model, qpos0=model.qpos0.copy())
    start = Start.noisy(jax.random.key(0), robot, 2000, 0.1)
    dq = np.asarray(start.qpos) - model.qpos0
    assert start.qpos.shape == (2000, 8) and start.qvel.shape == (2000, 7)
    np.testing.assert_array_equal(dq[:, 3:7], 0.0)  # the quaternion, as it was
    for d in (dq[:, [0, 1, 2, 7]], np.asarray(start.qvel)):
        assert np.abs(d).max() <= 0.1
        # Uniform on +-0.1: mean 0 and std 0.1 / sqrt(3), 5 standard errors.
        np.testing.assert_allclose(d.mean(0), 0.0, atol=5 * 0.0577 / np.sqrt(2000))
        np.testing.assert_allclose(d.std(0), 0.1 / np.sqrt(3), rtol=0.1)
    again = Start.noisy(jax.random.key(0), robot, 2000, 0.1)
    np.testing.assert_array_equal(again.qpos, start.qpos)
    with pytest.raises(ValueError, match="noise"):
        Start.noisy(jax.random.key(0), robot, 2, -0.1)


def test_random_pushes_are_uniform_or_of_one_size_inside_the_horizon():
    n, horizon = 4000, 20.0
    uniform = Push.random(jax.random.key(0), n, 10.0, horizon)
    fixed = Push.random(jax.random.key(0), n, 10.0, horizon, fixed=True)
    f = np.asarray(uniform.force)
    assert np.all(np.abs(f) <= 10.0)
    # Uniform on [-10, 10]: mean 0 and variance 100/3, each to a few standard errors
    # (sd of the mean 5.8/sqrt(n) = 0.09; of the variance about 0.47).
    assert abs(f.mean()) < 0.4 and abs(f.var() - 100 / 3) < 2.5
    g = np.asarray(fixed.force)
    assert set(np.unique(np.abs(g))) == {10.0}
    assert abs(np.mean(g > 0) - 0.5) < 0.03  # even odds: sd 0.008
    for push in (uniform, fixed):
        start = np.asarray(push.start)
        assert start.min() >= 1.0 and start.max() <= horizon - 1.0
        assert np.all(np.asarray(push.duration) == 0.1)
    with pytest.raises(ValueError, match="max_force"):
        Push.random(jax.random.key(0), 4, -1.0, horizon)


def test_bad_gains_are_named(case):
    p = jax.tree.map(lambda x: x[:2], case["p"])
    gains = FeedbackGains.zeros(SPEC, (2,))
    with pytest.raises(ValueError, match=r"gains\.setpoint must have shape"):
        rollout(case["biped"], SPEC, p, 5, gains._replace(setpoint=jnp.zeros((2, 6))))
    with pytest.raises(ValueError, match="pa, pb and pc"):
        rollout(case["biped"], SPEC, p, 5, gains._replace(pa=jnp.zeros((2, 3, 6))))


def test_rendering_writes_a_png(case, tmp_path):
    from onn_jax.sim import RenderUnavailable, render_frames, save_png

    try:
        frames = render_frames(
            case["biped"].model,
            np.asarray(case["qpos"][0]),
            every=50,
            width=160,
            height=120,
        )
    except RenderUnavailable as err:
        pytest.skip(f"no OpenGL backend here: {err}")
    assert frames.shape == (3, 120, 160, 3) and frames.std() > 5
    save_png(tmp_path / "frame.png", frames[0])
    assert (tmp_path / "frame.png").stat().st_size > 500


@pytest.mark.slow
def test_cli_train_in_the_loop_then_rollout(tmp_path, capsys):
    """``train --fitness mjx`` (tiny, C-engine backend) writes a controller that
    ``rollout`` evaluates; bad flags exit 2 without a traceback."""
    import json

    from onn_jax import cli

    out = tmp_path / "walk"
    argv = ["train", "--out", str(out), "--particles", "8"]
    argv += ["--stages", "bias:4,neurons:12,coupling:4", "--quiet", "--fitness", "mjx"]
    argv += ["--walk-particles", "2", "--walk-iterations", "1"]
    argv += ["--walk-horizon", "0.2", "--engine", "cpu", "--walk-starts", "1"]
    argv += ["--walk-reflex-range", "0.1", "--walk-fall-weight", "2"]
    assert cli.main(argv) == 0
    info = json.loads((out / "controller.json").read_text())
    assert len(info["history"]) == 1 and np.isfinite(info["score"])
    assert info["config"]["starts"] == 1 and info["config"]["reflex_range"] == 0.1
    assert info["scoring"]["w_fall"] == 2.0
    ro = tmp_path / "ro"
    argv = ["rollout", "--params", str(out / "controller.npz"), "--out", str(ro)]
    argv += ["--seconds", "0.3", "--rollouts", "2", "--push", "5", "--engine", "cpu"]
    assert cli.main(argv + ["--start-noise", "0.01"]) == 0
    summary = json.loads((ro / "rollout.json").read_text())
    assert summary["rollouts"] == 2 and 0.0 <= summary["share_walking"] <= 1.0
    assert summary["start_noise"] == 0.01
    capsys.readouterr()
    assert cli.main(["rollout", "--params", str(tmp_path / "none.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert cli.main(["rollout", "--seconds", "-1"]) == 2


@pytest.mark.parametrize("estimator", ["none", "enac"])
def test_walk_training_scores_the_enac_episodes_only_with_the_ng_term(
    estimator, monkeypatch
):
    """Plain PSO scores the swarm once an iteration; NG-PSO (``"enac"``) scores ``M``
    perturbed copies of every particle first. The best only improves either way."""
    from onn_jax._src.sim import learn
    from onn_jax.sim import WalkTrainConfig, train_walking, walking_gait

    batches = []

    def counting(robot, spec, params, *args, **kwargs):
        batches.append(params.w.shape[0])
        return rollout(robot, spec, params, *args, **kwargs)

    monkeypatch.setattr(learn, "rollout", counting)
    params, gains = walker_params()
    biped = make_biped(np.asarray(oj.closed_form(SPEC, params, jnp.zeros(1)))[0])
    gait = walking_gait()
    t = jnp.asarray(gait.t[:20])
    config = WalkTrainConfig(
        num_particles=3, iterations=2, horizon=0.1, estimator=estimator,
        num_episodes=2, engine="cpu",
    )  # fmt: skip
    assert config.method == ("NG-PSO" if estimator == "enac" else "PSO")
    y = jnp.asarray(gait.joints[:20])
    res = train_walking(
        jax.random.key(0), biped, SPEC, params, t, y, config, gains=gains
    )
    per_iteration = [3] if estimator == "none" else [3 * 2, 3]
    assert batches == [3] + 2 * per_iteration
    assert np.isfinite(res.history).all() and np.all(np.diff(res.history) <= 0)


def test_parameter_noise_enac_recovers_the_natural_gradient_of_a_linear_return():
    """R(theta) = -a . theta: with psi = eps / s the regression gives exactly
    -s^2 a, the natural gradient under the parameter noise N(theta, s^2)."""
    from onn_jax._src.sim.learn import WalkTrainConfig, parameter_noise_enac

    a = jnp.asarray([1.0, -2.0, 0.5, 3.0, 0.0])
    r = jnp.asarray([0.1, 0.2, 0.3, 0.4, 0.5])
    config = WalkTrainConfig(estimator="enac", num_episodes=12, sigma=0.5)
    positions = jax.random.normal(jax.random.key(0), (3, 5))
    got = parameter_noise_enac(
        jax.random.key(1), lambda th: th @ a, positions, r, config
    )
    want = -((config.sigma * r) ** 2) * a
    np.testing.assert_allclose(got, jnp.broadcast_to(want, got.shape), atol=1e-4)
