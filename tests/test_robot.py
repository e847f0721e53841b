"""Robots from an MJCF and a mapping: a one-leg hopper written here, the biped's own
mapping as a JSON file, and a clear error for every kind of bad mapping."""

import copy
import dataclasses
import json
import operator

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import onn_jax as oj
from onn_jax import cli, fitness
from onn_jax._src.sim.model import biped_mapping, biped_model, biped_xml, standing_qpos
from onn_jax._src.sim.rollout import actuator_power, control, output_coordinates
from onn_jax._src.sim.signals import sensor_signals
from onn_jax.sim import (
    FeedbackGains,
    MappingError,
    make_biped,
    make_robot,
    robot_map,
    rollout,
    save_controller,
    walker_params,
)

pytestmark = pytest.mark.xdist_group("robot")

# A planar one-leg hopper: a hip servo (<position>) and a knee motor, a gyro, a sole
# touch sensor and the torso's position; 5 ms physics steps, two a control step.
# Euler, not implicitfast: under implicitfast MJX and the C engine part once a servo's
# force is clamped to its forcerange (4e-3 rad after two steps, mujoco 4.1), which
# would hide what the engine test is about.
HOPPER = """<mujoco model="hopper">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="Euler"/>
  <default><joint damping="0.05" armature="0.01"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="10 1 0.1"/>
    <body name="torso" pos="0 0 0.55">
      <joint name="root_x" type="slide" axis="1 0 0" damping="0" armature="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" damping="0" armature="0"/>
      <joint name="root_pitch" type="hinge" axis="0 1 0" damping="0" armature="0"/>
      <geom type="box" size="0.08 0.05 0.05" mass="2"/>
      <site name="imu"/>
      <body name="thigh" pos="0 0 -0.05">
        <joint name="hip" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.22" size="0.02" mass="0.3"/>
        <body name="shin" pos="0 0 -0.22">
          <joint name="knee" type="hinge" axis="0 1 0" range="-0.1 1.5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.22" size="0.02" mass="0.2"/>
          <geom name="foot" type="capsule" fromto="-0.04 0 -0.22 0.06 0 -0.22"
                size="0.02" mass="0.05"/>
          <site name="sole" type="box" pos="0.01 0 -0.24" size="0.07 0.03 0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hip" joint="hip" kp="30" kv="0.5" forcerange="-6 6"/>
    <motor name="knee" joint="knee" gear="2" ctrlrange="-4 4"/>
  </actuator>
  <sensor>
    <gyro name="gyro" site="imu"/>
    <touch name="sole_touch" site="sole"/>
    <framepos name="torso_pos" objtype="body" objname="torso"/>
  </sensor>
</mujoco>
"""

MAP = {
    "outputs": [
        {"joint": "hip", "mode": "position"},
        {"actuator": "knee", "mode": "torque", "kp": 5.0, "kd": 0.1, "ki": 1.0},
    ],
    "sensors": [
        {"sensor": "gyro", "component": 1},
        {"sensor": "sole_touch", "scale": "1/weight"},
    ],
    "fall": [
        {"joint": "root_z", "range": [-0.3, 0.5]},
        {"joint": "root_pitch", "range": [-0.8, 0.8]},
    ],
    "forward": {"joint": "root_x"},
    "substeps": 2,
}
SPEC = oj.NetworkSpec(num_joints=2, neurons_per_joint=2, inter_edges=((0, 1),))


def _controllers(batch):
    params = oj.init_params(jax.random.key(0), SPEC, (batch,))
    params = params._replace(bias=params.bias.at[:, 1].set(0.6).at[:, 0].set(0.0))
    rng = np.random.default_rng(1)
    shape = (batch, 2, 2, 2)  # batch, sensors, joints, neurons
    gains = FeedbackGains(
        *(jnp.asarray(0.05 * rng.normal(size=shape), jnp.float32) for _ in range(3)),
        jnp.asarray(0.05 * rng.normal(size=shape[:-1]), jnp.float32),  # the reflex
    )
    return params, gains


@pytest.mark.slow
def test_the_hopper_runs_through_the_same_path_on_both_engines():
    params, gains = _controllers(3)
    start = oj.closed_form(SPEC, jax.tree.map(lambda x: x[0], params), jnp.zeros(1))
    robot = make_robot(HOPPER, MAP, setpoints=np.asarray(start[0]))
    assert robot.map.num_outputs == 2 and robot.map.num_sensors == 2
    n = 40  # 0.4 s
    m_jax, (qpos, setpoints) = rollout(robot, SPEC, params, n, gains, record=True)
    m_c, (qpos_c, _) = rollout(robot, SPEC, params, n, gains, engine="cpu", record=True)
    assert qpos.shape == (3, n, robot.model.nq) and setpoints.shape == (3, n, 2)
    assert np.all(np.isfinite(qpos)) and np.all(np.asarray(m_jax.effort) > 0)
    # float32 MJX against the float64 C engine: float32 rounding (6e-8 a step and
    # operation, tens of operations) accumulated over 80 physics steps is 1e-4 at unit
    # scale; ten times that for the contacts' sensitivity.
    np.testing.assert_allclose(qpos, qpos_c, atol=1e-3)
    np.testing.assert_allclose(m_jax.effort, m_c.effort, rtol=1e-3)


REFLEX = [[[0.6, -0.4], [1.5, 0.7]], [[-0.9, 0.3], [0.2, -1.2]]]  # (B, S, J)


def _reflex_run(mode=None, n=30):
    """Two rollouts of the hopper on the C engine with the neurons' gains zero, the
    reflex :data:`REFLEX` and ``mode`` (the get-up mode's gains, or None): the
    recorded set points ``(B, n, J)``, the signals of the states each step starts
    from ``(B, n, S)``, the free networks' outputs ``(B, n, J)`` and the mapping's
    ``y -> clip(offset + scale y)``."""
    from onn_jax._src.sim.rollout import RolloutConfig, closed_loop, prepare_rollout
    from onn_jax.sim import CEngine, Push, Start

    mapping = copy.deepcopy(MAP)
    mapping["outputs"][0].update(scale=0.8, offset=0.1)
    mapping["sensors"] = [{"joint": "root_pitch"}, {"joint": "root_z", "scale": 3.0}]
    params, gains = _controllers(2)
    start = oj.closed_form(SPEC, jax.tree.map(lambda x: x[0], params), jnp.zeros(1))
    robot = make_robot(HOPPER, mapping, setpoints=np.asarray(start[0]))
    gains = jax.tree.map(jnp.zeros_like, gains)._replace(
        setpoint=jnp.asarray(REFLEX), **(mode or {})
    )
    config = RolloutConfig()
    params, gains = prepare_rollout(SPEC, config, robot, params, n, gains)
    _, (qpos, setpoints) = closed_loop(
        SPEC, config, robot.map, params, gains, Push(*(jnp.zeros(2),) * 3), n,
        CEngine(robot), Start.of(robot, None, 2, host=True),
        record=True, scan=False,
    )  # fmt: skip
    before = np.concatenate([np.broadcast_to(robot.qpos0, (2, 1, robot.model.nq)),
                             qpos[:, :-1]], axis=1)  # fmt: skip
    signals = np.stack([before[..., 2], 3.0 * before[..., 1]], axis=-1)
    free = np.stack([
        np.asarray(oj.simulate(SPEC, jax.tree.map(operator.itemgetter(b), params), n))
        for b in range(2)
    ])  # fmt: skip
    rmap = robot.map

    def mapped(y):
        out = np.asarray(rmap.out_offset) + np.asarray(rmap.out_scale) * y
        return np.clip(out, rmap.setpoint_lo, rmap.setpoint_hi)

    return np.asarray(setpoints), signals, free, mapped


def test_the_set_point_reflex_adds_its_gains_times_the_observed_signals():
    """With the neurons' gains zero the network runs free, so each set point is
    ``clip(offset + scale (free output + K_q s))`` with ``s`` the signals of the
    state the step starts from: here joint coordinates, read off the recorded
    trajectory (the C engine's float64 states)."""
    setpoints, signals, free, mapped = _reflex_run()
    for b in range(2):
        want = mapped(free[b] + signals[b] @ np.asarray(REFLEX[b]))
        # float32 sums of a few terms of unit size: 1e-6; the free network is the
        # rollout's own to 1e-6 (test_sim).
        np.testing.assert_allclose(setpoints[b], want, rtol=0, atol=1e-5)
        assert np.max(np.abs(setpoints[b] - mapped(free[b]))) > 1e-2  # the reflex acts


def test_the_get_up_mode_blends_its_law_in_by_its_gate():
    """With the get-up mode each set point is ``clip(offset + scale ((1 - g) (free +
    K_q s) + g (r_0 + K_r s)))``, ``g = sigmoid(w_g . s + c_g)``, from the same
    signals (float64 NumPy against the float32 loop): the gate half open here, so
    both laws show."""
    mode = dict(
        recover=jnp.asarray([[[0.5, 0.2], [-0.3, 0.8]], [[0.1, -0.6], [0.4, 0.0]]]),
        recover_bias=jnp.asarray([[0.2, -0.1], [-0.3, 0.25]]),
        gate=jnp.asarray([[4.0, -2.0], [-3.0, 1.5]]),
        gate_bias=jnp.asarray([0.3, -0.2]),
    )
    setpoints, signals, free, mapped = _reflex_run(mode)
    m = {k: np.asarray(v, np.float64) for k, v in mode.items()}
    for b in range(2):
        s = signals[b]
        g = 1 / (1 + np.exp(-(s @ m["gate"][b] + m["gate_bias"][b])))[:, None]
        one = free[b] + s @ np.asarray(REFLEX[b])
        other = m["recover_bias"][b] + s @ m["recover"][b]
        np.testing.assert_allclose(
            setpoints[b], mapped((1 - g) * one + g * other), rtol=0, atol=1e-5
        )
        assert 0.05 < g.min() and g.max() < 0.95  # neither law alone


def test_train_walking_moves_the_reflex_only_inside_its_range():
    """theta holds the reflex only with reflex_range > 0: packed and unpacked it is
    the same controller; trained, it stays within +-range of its start, and without
    a range it stays exactly where it started."""
    from onn_jax._src.sim.learn import WalkTrainConfig, pack, train_walking, unpack

    params, gains = _controllers(1)
    one = jax.tree.map(operator.itemgetter(0), (params, gains))
    for reflex in (False, True):
        p, g = unpack(SPEC, pack(*one, reflex=reflex), 2, one[1].setpoint)
        np.testing.assert_allclose(g.setpoint, one[1].setpoint, rtol=0, atol=0)
        np.testing.assert_allclose(p.bias, one[0].bias, rtol=0, atol=0)
    assert pack(*one, reflex=True).size == pack(*one).size + 2 * 2
    start = oj.closed_form(SPEC, one[0], jnp.zeros(1))
    robot = make_robot(HOPPER, MAP, setpoints=np.asarray(start[0]))
    t = jnp.linspace(0.0, 1.0, 101)
    y = oj.closed_form(SPEC, one[0], t)
    for width in (0.0, 0.3):
        cfg = WalkTrainConfig(
            num_particles=4, iterations=2, horizon=0.2, init_spread=1.0,
            engine="cpu", reflex_range=width,
        )  # fmt: skip
        res = train_walking(
            jax.random.key(1), robot, SPEC, one[0], t, y, cfg, gains=one[1]
        )
        moved = np.abs(np.asarray(res.gains.setpoint - one[1].setpoint))
        assert moved.max() <= width + 1e-6
        assert (moved.max() > 0) == (width > 0)


def test_train_walking_scores_the_rest_pushed_and_noisy_start_episodes():
    """The fitness of particle 0 (the start controller, scored before any move) is
    the mean over one walk from rest, the pushed walks and the walks from noisy
    starts, here rebuilt from the documented draws, plus lambda times the RMSE."""
    from onn_jax.sim import Push, Start, WalkTrainConfig, train_walking

    params, gains = _controllers(1)
    one = jax.tree.map(operator.itemgetter(0), (params, gains))
    out0 = oj.closed_form(SPEC, one[0], jnp.zeros(1))
    robot = make_robot(HOPPER, MAP, setpoints=np.asarray(out0[0]))
    t = jnp.linspace(0.0, 1.0, 101)
    y = oj.closed_form(SPEC, one[0], t) + 0.1
    cfg = WalkTrainConfig(
        num_particles=1, iterations=0, horizon=0.3, engine="cpu", pushes=2,
        push_force=30.0, starts=3, start_noise=0.05, imitation_weight=2.0,
    )  # fmt: skip
    key = jax.random.key(4)
    res = train_walking(key, robot, SPEC, one[0], t, y, cfg, gains=one[1])
    _, k_push, _ = jax.random.split(key, 3)
    pushed = Push.random(k_push, 6, 30.0, 0.3)
    force = np.asarray(pushed.force).copy()
    force[[0, 3, 4, 5]] = 0.0
    noisy = Start.noisy(jax.random.fold_in(k_push, 1), robot, 6, 0.05)
    rest = Start.of(robot, None, 6, host=True)
    qpos, qvel = (np.array(x) for x in rest)
    qpos[3:], qvel[3:] = np.asarray(noisy.qpos)[3:], np.asarray(noisy.qvel)[3:]
    # The particle's controller: gains averaged over each joint's neurons, as packed.
    best = (res.params, res.gains)
    many = jax.tree.map(lambda x: jnp.repeat(x[None], 6, axis=0), best)
    m = rollout(
        robot, SPEC, many[0], 30, many[1], pushed._replace(force=force),
        engine="cpu", start=Start(qpos, qvel),
    )  # fmt: skip
    rmse = 0.1  # the network's outputs against themselves plus 0.1
    want = float(np.mean(m.score)) - 2.0 * rmse
    assert res.score == pytest.approx(want, abs=1e-5)
    assert len(set(np.round(np.asarray(m.score), 6))) > 1  # the episodes differ


@pytest.mark.slow
def test_walk_training_on_mjx_runs_compiled_and_rollout_reproduces_its_score():
    """On MJX a walking iteration is one compiled call;
    the best controller's rollout from the same start scores what training reported:
    the same float32 physics, the reported score the negated fitness with the RMSE."""
    from onn_jax.sim import WalkTrainConfig, train_walking

    params, gains = _controllers(1)
    one = jax.tree.map(operator.itemgetter(0), (params, gains))
    out0 = oj.closed_form(SPEC, one[0], jnp.zeros(1))
    robot = make_robot(HOPPER, MAP, setpoints=np.asarray(out0[0]))
    t = jnp.linspace(0.0, 1.0, 101)
    y = oj.closed_form(SPEC, one[0], t) + 0.1
    cfg = WalkTrainConfig(num_particles=3, iterations=2, horizon=0.3, engine="mjx")
    seen = []
    res = train_walking(
        jax.random.key(1), robot, SPEC, one[0], t, y, cfg, gains=one[1],
        callback=lambda it, best: seen.append((it, best)),
    )  # fmt: skip
    assert [it for it, _ in seen] == [1, 2]
    assert seen[1][1] <= seen[0][1]  # a best never worsens
    best = jax.tree.map(lambda x: x[None], (res.params, res.gains))
    m = rollout(robot, SPEC, best[0], 30, best[1], engine="mjx")
    rmse = float(fitness.rmse(oj.closed_form(SPEC, res.params, t) - y))
    assert res.score == pytest.approx(float(m.score[0]) - rmse, abs=1e-4)


def test_forward_through_a_sensor_is_mujocos_framepos_a_physics_step_behind():
    """MuJoCo computes sensors before it integrates, so a sensor read after a step
    describes the state before that step's last physics step: with one physics step
    a control step, the framepos distance is root_x one control step earlier."""
    spec = dataclasses.replace(SPEC, dt=0.005)
    params, gains = _controllers(2)
    by_sensor = dict(
        MAP, substeps=1, forward={"sensor": "torso_pos", "axis": [1, 0, 0]}
    )
    robot = make_robot(HOPPER, by_sensor)
    n = 20
    metrics, (qpos, _) = rollout(
        robot, spec, params, n, gains, engine="cpu", record=True
    )
    assert not np.any(metrics.fell)
    want = qpos[:, n - 2, 0] - robot.qpos0[0]
    np.testing.assert_allclose(metrics.distance, want, atol=1e-6)  # float32 sums


def test_control_and_power_match_mujocos_actuators():
    """The set-point law's controls, clipped as MuJoCo clips them, and the power from
    the affine force law against MuJoCo's actuator_force and actuator_velocity."""
    model = mujoco.MjModel.from_xml_string(HOPPER)
    rmap = robot_map(model, MAP)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    for _ in range(5):
        data.qpos[:] = rng.normal(scale=0.5, size=model.nq)
        data.qvel[:] = rng.normal(scale=3.0, size=model.nv)
        q, qdot = (
            np.asarray(x) for x in output_coordinates(rmap, data.qpos, data.qvel)
        )
        setpoint = rng.normal(scale=1.5, size=2).astype(np.float32)
        u, _ = control(rmap, setpoint, q, qdot, np.zeros(2, np.float32), 0.01)
        u = np.asarray(u)
        integral = np.clip((setpoint[1] - q[1]) * 0.01, -0.2, 0.2)  # ki = 1
        motor = 5.0 * (setpoint[1] - q[1]) - 0.1 * qdot[1] + integral
        np.testing.assert_allclose(u, [setpoint[0], np.clip(motor, -4, 4)], rtol=1e-6)
        data.ctrl[list(rmap.actuator)] = u
        mujoco.mj_forward(model, data)
        want = np.abs(data.actuator_force * data.actuator_velocity)[list(rmap.actuator)]
        got = actuator_power(rmap, u, q, qdot)
        # float32 of forces of up to tens of newtons times velocities of a few rad/s
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)


def test_the_biped_is_a_robot_from_a_file_and_a_json_mapping(tmp_path):
    xml, path = tmp_path / "biped.xml", tmp_path / "biped.json"
    xml.write_text(biped_xml())
    path.write_text(json.dumps(biped_mapping()))
    params, _ = walker_params()
    start = np.asarray(oj.closed_form(oj.NetworkSpec.biped(), params, jnp.zeros(1))[0])
    built_in = make_biped(start)
    assert robot_map(str(xml), str(path)) == built_in.map
    assert robot_map(biped_model(), biped_mapping()) == built_in.map


def test_standing_on_the_floor_through_mujocos_distance_equals_the_closed_form():
    params, _ = walker_params()
    start = np.asarray(oj.closed_form(oj.NetworkSpec.biped(), params, jnp.zeros(1))[0])
    for joints in (start, np.zeros(6), start + 0.2):
        robot = make_biped(joints)  # stand_on: mj_geomDistance to the floor
        # standing_qpos: the sole capsules' end points, from their axes and radius
        np.testing.assert_allclose(
            robot.qpos0, standing_qpos(biped_model(), joints), atol=1e-9
        )


def _error(mapping=None, xml=HOPPER) -> str:
    with pytest.raises(MappingError) as info:
        robot_map(xml, MAP if mapping is None else mapping)
    return str(info.value)


def _edit(path, value):
    mapping = copy.deepcopy(MAP)
    *head, last = path
    target = mapping
    for k in head:
        target = target[k]
    if value is None:
        del target[last]
    else:
        target[last] = value
    return mapping


@pytest.mark.parametrize(
    ("path", "value", "words"),
    [
        (("outputs",), None, ["'outputs' is missing"]),
        (("outputs",), [], ["mapping.outputs", "non-empty list"]),
        (("outputs", 0, "joint"), "ankle", ["outputs[0].joint", "'ankle'", "'hip'"]),
        (("outputs", 1, "actuator"), "elbow", ["outputs[1].actuator", "'elbow'"]),
        (("outputs", 1, "kp"), None, ["outputs[1]", "needs 'kp'"]),
        (("outputs", 1, "mode"), "position", ["outputs[1]", "not a position servo"]),
        (("outputs", 0, "gain"), 2, ["outputs[0]", "unknown key", "'gain'"]),
        (("sensors", 1, "sensor"), "foot_force", ["sensors[1].sensor", "'foot_force'"]),
        (("sensors", 0, "component"), 3, ["sensors[0].component", "3 value(s)"]),
        (("fall", 0, "joint"), "rootz", ["fall[0].joint", "'rootz'", "'root_z'"]),
        (("fall", 1, "range"), [1, -1], ["fall[1].range", "lo < hi"]),
        (("forward",), None, ["'forward' is missing"]),
        (("forward",), {"joint": "root_pitch"}, ["forward", "not a slide joint"]),
        (("substeps",), 0, ["substeps", ">= 1"]),
        (("speed",), 1.0, ["mapping", "unknown key", "'speed'"]),
        (("sensors", 0), {"joint": "tail"}, ["sensors[0].joint", "'tail'"]),
        (("sensors", 0), {"joint": "hip", "speed": 1}, ["sensors[0]", "'speed'"]),
        (("fall",), {"joint": "root_z"}, ["mapping.fall", "a list"]),
        (
            ("sensors", 0),
            {"sensor": "torso_pos", "from": "gyro"},
            ["sensors[0]", "'along' missing"],
        ),
        (
            ("sensors", 0),
            {"sensor": "torso_pos", "from": "gyro", "along": "sole_touch"},
            ["sensors[0].along", "'sole_touch'", "expected a 3-vector"],
        ),
        (
            ("sensors", 0),
            {"sensor": "torso_pos", "from": "gyro", "along": "gyro", "component": 1},
            ["sensors[0]", "takes no 'component'"],
        ),
        (
            ("sensors", 0),
            {"joint": "hip", "from": "gyro", "along": "gyro"},
            ["sensors[0]", "'sensor' missing"],
        ),
        (
            ("sensors", 0),
            {"sensor": "torso_pos", "from": "gyro", "along": "gyro", "unit": 1},
            ["sensors[0].unit", "true or false"],
        ),
        (
            ("sensors", 0),
            {"sensor": "torso_pos", "unit": True},
            ["sensors[0]", "'from', 'along' missing"],
        ),
    ],
)
def test_a_bad_mapping_is_an_error_naming_the_entry(path, value, words):
    message = _error(_edit(path, value))
    for word in words:
        assert word in message, message


def test_fall_is_optional_and_joint_sensors_read_coordinates_and_velocities():
    mapping = _edit(("fall",), None)
    mapping["sensors"] = [{"joint": "hip"}, {"joint": "hip", "velocity": True}]
    rmap = robot_map(HOPPER, mapping)
    assert rmap.fall == () and rmap.num_sensors == 2
    model = oj.sim.load_model(HOPPER)
    hip = model.joint("hip")
    assert rmap.sensor_source == (("qpos", int(hip.qposadr[0])),
                                  ("qvel", int(hip.dofadr[0])))  # fmt: skip


def test_a_model_without_the_sensors_asked_for_is_named():
    no_touch = HOPPER.replace('<touch name="sole_touch" site="sole"/>', "")
    message = _error(xml=no_touch)
    assert "sensors[1].sensor" in message and "'sole_touch'" in message


def test_files_that_are_not_a_model_or_a_mapping(tmp_path):
    bad = tmp_path / "map.json"
    bad.write_text("{outputs: [")
    assert "not valid JSON" in _error(str(bad))
    assert "no such JSON file" in _error(str(tmp_path / "none.json"))
    assert "no such MJCF file" in _error(xml=str(tmp_path / "none.xml"))
    assert "cannot load the model" in _error(xml="<mujoco><worldbody><body>")


def test_cli_rollout_of_the_biped_given_as_a_file_equals_the_built_in(tmp_path):
    xml, path = tmp_path / "biped.xml", tmp_path / "biped.json"
    xml.write_text(biped_xml())
    path.write_text(json.dumps(biped_mapping()))
    controller = tmp_path / "walker.npz"
    save_controller(str(controller), *walker_params())
    common = ["rollout", "--params", str(controller), "--seconds", "0.5"]
    common += ["--engine", "cpu", "--quiet"]
    assert cli.main([*common, "--out", str(tmp_path / "a")]) == 0
    robot = ["--robot", str(xml), "--map", str(path)]
    assert cli.main([*common, *robot, "--out", str(tmp_path / "b")]) == 0
    a, b = (json.loads((tmp_path / d / "rollout.json").read_text()) for d in "ab")
    assert a == b and a["mean_distance"] != 0


def test_cli_names_a_bad_robot_in_one_line(tmp_path, capsys):
    xml, path = tmp_path / "hopper.xml", tmp_path / "map.json"
    xml.write_text(HOPPER)
    path.write_text(json.dumps(_edit(("fall", 0, "joint"), "hip_z")))
    controller = tmp_path / "c.npz"
    save_controller(str(controller), *walker_params())
    argv = ["rollout", "--params", str(controller), "--out", str(tmp_path / "o")]
    assert cli.main([*argv, "--robot", str(xml)]) == 2
    assert "--robot and --map go together" in capsys.readouterr().err
    assert cli.main([*argv, "--robot", str(xml), "--map", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "fall[0].joint" in err and "'hip_z'" in err
    assert cli.main(["rollout", "--robot", str(xml), "--map", str(path)]) == 2
    assert "--robot needs --params" in capsys.readouterr().err


def test_cli_train_checks_the_robot_before_it_trains(tmp_path, capsys):
    xml, path = tmp_path / "hopper.xml", tmp_path / "map.json"
    xml.write_text(HOPPER)
    path.write_text(json.dumps(MAP))
    argv = ["train", "--out", str(tmp_path / "t"), "--robot", str(xml), "--map"]
    assert cli.main([*argv, str(path)]) == 2
    assert "give --fitness mjx too" in capsys.readouterr().err
    assert cli.main([*argv, str(path), "--fitness", "mjx", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "mapping has 2 outputs and the network 6 joints" in err


# A task in the mapping (onn_jax.sim.reward): every kind of term, weighted and summed,
# with a product inside.
REWARD = {"sum": [
    {"speed": {}, "weight": 2.0},
    {"speed": {}, "target": 0.5, "margin": 0.5, "sigmoid": "linear",
     "value_at_margin": 0.5},
    {"height": "torso", "bounds": [0.5, 0.6], "margin": 0.2, "sigmoid": "gaussian",
     "value_at_margin": 0.1},
    {"product": [{"upright": "torso"}, {"alive": True, "weight": 3.0}]},
    {"control": "squared", "weight": -0.1},
    {"power": "mechanical", "weight": -0.01, "offset": 1.0},
]}  # fmt: skip


def _inputs(model, data):
    from onn_jax.suite import TaskInputs

    return TaskInputs(
        *(jnp.asarray(x, jnp.float32) for x in (
            data.qpos, data.qvel, data.ctrl, data.xpos,
            data.xmat.reshape(-1, 3, 3), data.xipos, data.sensordata,
        ))
    )  # fmt: skip


def test_mapping_reward_terms_equal_their_closed_forms_on_mujoco_states():
    """Each term against its formula on MuJoCo's own state: the forward joint's
    velocity, dm_control's tolerance (from dm_control where installed, else the
    formula), the torso's height and R_zz, the controls' squares and MuJoCo's
    |actuator_force x actuator_velocity|."""
    from onn_jax.sim import mapped_task

    model = mujoco.MjModel.from_xml_string(HOPPER)
    mapping = {**MAP, "reward": REWARD}
    task = mapped_task(model, mapping, robot_map(model, mapping))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(4)
    torso = model.body("torso").id
    for _ in range(6):
        data.qpos[:] = rng.normal(scale=0.3, size=model.nq) + [0, 0, 0, 0, 0.5]
        data.qvel[:] = rng.normal(scale=1.0, size=model.nv)
        data.ctrl[:] = rng.uniform(-1, 1, model.nu)
        mujoco.mj_forward(model, data)
        v, z = data.qvel[0], data.xpos[torso, 2]
        d_speed = max(0.5 - v, 0.0) / 0.5
        speed_tol = 1.0 if v >= 0.5 else max(1 - d_speed * 0.5, 0.0)
        gap = max(0.5 - z, z - 0.6, 0.0) / 0.2
        height = np.exp(-(gap**2) * np.log(10.0))  # 0.1 at the margin
        upright = (1 + data.xmat[torso].reshape(3, 3)[2, 2]) / 2
        power = np.sum(np.abs(data.actuator_force * data.actuator_velocity))
        want = (2 * v + speed_tol + height + 3 * upright
                - 0.1 * np.sum(data.ctrl**2) + 1 - 0.01 * power)  # fmt: skip
        got = float(task(_inputs(model, data)))
        # float32 of terms of order 1 to 10, a few dozen operations
        assert got == pytest.approx(want, abs=1e-4)


@pytest.mark.parametrize(
    ("reward", "words"),
    [
        (None, ["'reward' is missing"]),
        ([1, 2], ["mapping.reward", "a term"]),
        ({"speed": {}, "upright": "torso"}, ["exactly one of"]),
        ({"height": "head", "bounds": [0, 1]}, ["reward.height", "'head'", "'torso'"]),
        ({"height": "torso"}, ["reward.bounds", "[lo, hi]"]),
        ({"height": "torso", "bounds": [1, 0]}, ["bounds", "lo must be <= hi"]),
        ({"height": "torso", "bounds": [0, 1], "margin": -1}, ["margin", ">= 0"]),
        ({"height": "torso", "bounds": [0, 1], "sigmoid": "tanh"}, ["sigmoid", "tanh"]),
        (
            {"height": "torso", "bounds": [0, 1], "margin": 1, "value_at_margin": 0},
            ["value_at_margin"],
        ),
        (
            {
                "height": "torso",
                "bounds": [0, 1],
                "margin": 1,
                "sigmoid": "long_tail",
                "value_at_margin": 0,
            },
            ["value_at_margin", "0 allowed for linear and quadratic"],
        ),
        ({"speed": {}, "margin": 1}, ["need a 'target'"]),
        ({"speed": {"sensor": "speedo"}}, ["speed.sensor", "'speedo'"]),
        ({"speed": {"sensor": "gyro", "axis": [1, 0]}}, ["speed.axis", "3 numbers"]),
        ({"upright": "torso", "scale": 2}, ["unknown key", "'scale'", "'upright'"]),
        ({"alive": True, "weight": "big"}, ["reward.weight", "a number"]),
        ({"control": "cubed"}, ["reward.control", "'squared'"]),
        ({"sum": []}, ["reward.sum", "non-empty list"]),
        ({"sum": [{"alive": True}, {"jump": 1}]}, ["reward.sum[1]", "exactly one"]),
    ],
)
def test_a_bad_reward_is_an_error_naming_the_term(reward, words):
    from onn_jax.sim import mapped_task

    mapping = dict(MAP) if reward is None else {**MAP, "reward": reward}
    with pytest.raises(MappingError) as info:
        mapped_task(HOPPER, mapping, robot_map(HOPPER, mapping))
    for word in words:
        assert word in str(info.value), str(info.value)


def test_a_speed_term_needs_a_velocity_where_forward_is_a_position_sensor():
    from onn_jax.sim import mapped_task

    mapping = {**MAP, "forward": {"sensor": "torso_pos", "axis": [1, 0, 0]},
               "reward": {"speed": {}}}  # fmt: skip
    with pytest.raises(MappingError, match="name a velocity sensor"):
        mapped_task(HOPPER, mapping, robot_map(HOPPER, mapping))


def test_cli_control_of_a_robot_from_its_mapping_reward(tmp_path, capsys):
    """``onn-jax control --robot --map`` (tiny): trains on the mapping's reward over
    noisy starts and scores held-out ones; the score is what task_returns gives the
    saved controller on those starts, and the file keeps the network and mapping."""
    from onn_jax.sim import (
        load_controller,
        load_spec,
        load_stored_mapping,
        make_robot,
        mapped_task,
        noisy_starts,
        task_returns,
    )

    xml, mp = tmp_path / "hopper.xml", tmp_path / "map.json"
    xml.write_text(HOPPER)
    mapping = {**MAP, "reward": {"sum": [{"speed": {}}, {"alive": True}]}}
    mp.write_text(json.dumps(mapping))
    out = str(tmp_path / "ctl")
    argv = ["control", "--robot", str(xml), "--map", str(mp), "--particles", "2",
            "--iterations", "1", "--starts", "2", "--horizon", "10", "--episodes",
            "3", "--out", out, "--quiet"]  # fmt: skip
    assert cli.main(argv) == 0
    with open(f"{out}/controller.json") as f:
        info = json.load(f)
    assert info["robot"] == str(xml) and info["start_noise"] == 0.1
    ev = info["evaluation"]
    assert ev["episodes"] == 3 and ev["min"] <= ev["mean"] <= ev["max"]
    path = f"{out}/controller.npz"
    params, gains = load_controller(path)
    spec = load_spec(path)
    assert spec.num_joints == 2 and load_stored_mapping(path) == mapping
    robot = make_robot(HOPPER, mapping)
    one = jax.tree.map(lambda x: x[None], (params, gains))
    returns = task_returns(
        robot, spec, *one, mapped_task(HOPPER, mapping, robot.map),
        noisy_starts(robot, np.arange(3), 0.1), 10,
    )  # fmt: skip
    assert ev["mean"] == pytest.approx(float(np.mean(returns)), rel=1e-6)
    assert "held-out episodes" in capsys.readouterr().out


def test_cli_control_needs_a_suite_task_or_a_robot_with_a_reward(tmp_path, capsys):
    xml, mp = tmp_path / "hopper.xml", tmp_path / "map.json"
    xml.write_text(HOPPER)
    mp.write_text(json.dumps(MAP))
    cases = [
        (["control"], "give --suite DOMAIN-TASK, or --robot"),
        (["control", "--robot", str(xml), "--map", str(mp)], "'reward' is missing"),
        (["control", "--robot", str(xml)], "--robot and --map go together"),
        (
            ["control", "--robot", str(xml), "--map", str(mp), "--sensors", "torso"],
            "--sensors is for --suite",
        ),
        (
            ["control", "--suite", "hopper-stand", "--start-noise", "0.2"],
            "--start-noise is for --robot",
        ),
        (
            ["control", "--robot", str(xml), "--map", str(mp), "--protocol", "upright"],
            "--protocol is for --suite",
        ),
    ]
    for argv, words in cases:
        assert cli.main([*argv, "--out", str(tmp_path / "o")]) != 0
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, err


def test_a_view_reads_one_sensors_place_from_anothers_along_a_third():
    """``(p - r) . e`` of three 3-vector sensors, and with ``unit`` that over ``|p -
    r|``, against NumPy on random data; a point on the other reads 0, not NaN."""
    view = {"sensor": "torso_pos", "from": "gyro", "along": "gyro"}
    mapping = dict(MAP, sensors=[
        dict(view, scale=2.0), dict(view, unit=True), dict(view, unit=False),
    ])  # fmt: skip
    rmap = robot_map(HOPPER, mapping)
    assert rmap.sensor_names == (
        "torso_pos from gyro along gyro",
        "direction to torso_pos from gyro along gyro",
        "torso_pos from gyro along gyro",
    )
    model = oj.sim.load_model(HOPPER)
    p, r = (int(model.sensor(n).adr[0]) for n in ("torso_pos", "gyro"))
    data = np.random.default_rng(0).normal(size=(4, model.nsensordata))
    data[3, p : p + 3] = data[3, r : r + 3]
    got = sensor_signals(rmap, jnp.zeros((4, 5)), jnp.zeros((4, 5)), jnp.asarray(data))
    offset = data[:, p : p + 3] - data[:, r : r + 3]
    along = np.sum(offset * data[:, r : r + 3], 1)
    norm = np.linalg.norm(offset, axis=1)
    np.testing.assert_allclose(got[:, 0], 2 * along, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(got[:3, 1], along[:3] / norm[:3], rtol=1e-5, atol=1e-6)
    assert got[3, 1] == 0.0
    np.testing.assert_array_equal(got[:, 2], got[:, 0] / 2)


def test_a_joint_sensor_reads_the_sine_or_cosine_of_its_coordinate():
    mapping = dict(MAP, sensors=[
        {"joint": "root_pitch", "function": "sin"},
        {"joint": "root_pitch", "function": "cos", "scale": 2.0},
        {"joint": "root_pitch"},
    ])  # fmt: skip
    rmap = robot_map(HOPPER, mapping)
    assert rmap.sensor_names[0] == "sin(root_pitch)[0]"
    pitch = np.array([-3.0, 0.4, 3.0 + 2 * np.pi])
    qpos = np.zeros((3, 5), np.float32)
    qpos[:, 2] = pitch
    got = sensor_signals(rmap, jnp.asarray(qpos), jnp.zeros((3, 5)), jnp.zeros((3, 7)))
    want = np.stack([np.sin(pitch), 2 * np.cos(pitch), pitch], axis=-1)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    for bad, words in [
        ({"joint": "hip", "function": "tan"}, ["sensors[0].function", "'tan'"]),
        ({"joint": "hip", "velocity": True, "function": "sin"}, ["on a velocity"]),
        ({"sensor": "gyro", "function": "cos"}, ["on a sensor"]),
    ]:
        assert all(w in _error(dict(MAP, sensors=[bad])) for w in words)


def test_cli_control_warm_starts_from_an_earlier_controller(tmp_path, capsys):
    """``--init`` puts an earlier run's controller in the search (PSO's first
    particle): on the same training starts the new run's best is at least as good;
    a controller of another network is refused, naming both."""
    xml, mp = tmp_path / "hopper.xml", tmp_path / "map.json"
    xml.write_text(HOPPER)
    mp.write_text(json.dumps({**MAP, "reward": {"speed": {}}}))
    common = ["control", "--robot", str(xml), "--map", str(mp), "--particles", "2",
              "--starts", "2", "--horizon", "10", "--episodes", "1",
              "--quiet"]  # fmt: skip
    first, second = str(tmp_path / "a"), str(tmp_path / "b")
    assert cli.main([*common, "--iterations", "2", "--out", first]) == 0
    init = f"{first}/controller.npz"
    assert (
        cli.main([*common, "--iterations", "0", "--init", init, "--out", second]) == 0
    )
    runs = []
    for out in (first, second):
        with open(f"{out}/controller.json") as f:
            runs.append(json.load(f))
    assert runs[1]["init"] == init
    assert runs[1]["train_return"] >= runs[0]["train_return"] - 1e-6
    assert cli.main([*common, "--neurons", "3", "--init", init, "--out", second]) != 0
    err = capsys.readouterr().err
    assert "--init" in err and "2 x 2 neurons" in err and "2 x 3" in err, err


def test_a_robot_without_sensors_runs_the_open_loop_of_zero_gains():
    """``"sensors": []`` is the open loop: the same trajectory as the same network
    with every gain of the sensed robot at zero."""
    params, _ = _controllers(2)
    sensed = make_robot(HOPPER, MAP)
    blind = make_robot(HOPPER, {**MAP, "sensors": []})
    assert blind.map.num_sensors == 0
    runs = []
    for robot in (sensed, blind):
        zeros = FeedbackGains.zeros(SPEC, (2,), num_sensors=robot.map.num_sensors)
        _, (qpos, _) = rollout(
            robot, SPEC, params, 20, zeros, engine="cpu", record=True
        )
        runs.append(np.asarray(qpos))
    np.testing.assert_array_equal(runs[0], runs[1])


TENDONS = """
<mujoco>
  <worldbody>
    <body name="thigh">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="hip" type="hinge" axis="0 1 0"/>
      <geom type="capsule" size="0.05" fromto="0 0 0 0 0 -0.4" mass="1"/>
      <site name="a" pos="0.05 0 -0.1"/>
      <body name="shin" pos="0 0 -0.4">
        <joint name="knee" type="hinge" axis="0 1 0"/>
        <geom type="capsule" size="0.04" fromto="0 0 0 0 0 -0.4" mass="1"/>
        <site name="b" pos="0.05 0 -0.1"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="lift">
      <joint joint="hip" coef="0.5"/><joint joint="knee" coef="-0.25"/>
    </fixed>
    <spatial name="cable"><site site="a"/><site site="b"/></spatial>
  </tendon>
  <actuator>
    <general name="lift" tendon="lift" gainprm="100" biasprm="0 -100"
             biastype="affine" dyntype="filter" dynprm="0.1" gear="2"/>
    <motor name="pull" tendon="cable"/>
    <general name="hip_filtered" joint="hip" dyntype="filter" dynprm="0.1"/>
  </actuator>
</mujoco>
"""
TENDON_MAP = {"outputs": [{"actuator": "lift"}], "forward": {"joint": "x"}}


def test_an_output_on_a_fixed_tendon_reads_its_length_as_mujoco_does():
    """A position servo on a fixed tendon with a filter on its control: its output's
    coordinate and rate are MuJoCo's tendon length and velocity (float32 of sums of
    two products of order 1), its power MuJoCo's force times its velocity."""
    model = mujoco.MjModel.from_xml_string(TENDONS)
    rmap = robot_map(model, TENDON_MAP)
    assert rmap.names == ("lift",) and not rmap.torque[0]
    data = mujoco.MjData(model)
    rng = np.random.default_rng(5)
    for _ in range(5):
        data.qpos[:] = rng.normal(size=model.nq)
        data.qvel[:] = rng.normal(scale=3.0, size=model.nv)
        data.ctrl[:] = rng.normal(size=model.nu)
        data.act[:] = data.ctrl[[0, 2]]  # the filters settled: forces read controls
        mujoco.mj_forward(model, data)
        q, qdot = output_coordinates(rmap, data.qpos, data.qvel)
        np.testing.assert_allclose(q, data.ten_length[:1], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(qdot, data.ten_velocity[:1], rtol=1e-6, atol=1e-6)
        power = actuator_power(rmap, data.ctrl[:1].astype(np.float32), q, qdot)
        want = abs(data.actuator_force[0] * data.actuator_velocity[0])
        np.testing.assert_allclose(power, [want], rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize(
    ("output", "words"),
    [
        ({"actuator": "pull", "mode": "torque", "kp": 1, "kd": 0},
         ["outputs[0]", "'pull'", "spatial tendon"]),
        ({"actuator": "hip_filtered", "mode": "torque", "kp": 1, "kd": 0},
         ["outputs[0]", "'hip_filtered'", "activation dynamics", "'position'"]),
        ({"joint": "knee"}, ["outputs[0]", "'knee'", "driven by 0 actuators"]),
    ],
)  # fmt: skip
def test_a_tendon_or_filtered_actuator_that_cannot_be_driven_is_named(output, words):
    model = mujoco.MjModel.from_xml_string(TENDONS)
    with pytest.raises(MappingError) as info:
        robot_map(model, {**TENDON_MAP, "outputs": [output]})
    for word in words:
        assert word in str(info.value), str(info.value)
