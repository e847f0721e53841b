"""The NAO reference gait: IK/FK, preview control, periodicity, files, pattern suite."""

import math

import numpy as np
import pytest

from onn_jax import cli
from onn_jax._src.figures import support_polygon
from onn_jax._src.gaits import nao
from onn_jax._src.gaits.files import (
    Trajectory,
    TrajectoryError,
    TrajectoryWarning,
    detect_period,
    load_trajectory,
    resample,
    save_trajectory,
)
from onn_jax._src.gaits.ik import GaitLimitError, ReachError, sagittal_fk, sagittal_ik
from onn_jax._src.gaits.patterns import pattern_suite
from onn_jax._src.gaits.preview import GRAVITY, preview_controller, track_zmp
from onn_jax._src.gaits.walk import JointLimitError, nao_walk, steady_cycles


@pytest.fixture(scope="module")
def gait():
    return nao_walk()


def test_ik_matches_the_reference_example():
    hip, knee, ankle = np.degrees(sagittal_ik(0.030, -0.185))
    assert (hip, knee, ankle) == pytest.approx((-32.1, 45.1, -13.0), abs=0.05)


def test_fk_of_ik_reproduces_random_reachable_targets():
    rng = np.random.default_rng(0)
    dx = rng.uniform(-0.07, 0.07, 1000)
    dz = rng.uniform(-0.18, -0.09, 1000)
    hip, knee, _ = sagittal_ik(dx, dz)
    fx, fz = sagittal_fk(hip, knee)
    assert np.max(np.hypot(fx - dx, fz - dz)) < 1e-9
    with pytest.raises(ReachError, match="outside the leg's reach"):
        sagittal_ik(0.0, -0.25)


def test_gait_fk_reproduces_planned_hip_to_ankle_vectors(gait):
    hip_height = gait.com_height - 0.05
    for leg in (0, 1):
        fx, fz = sagittal_fk(gait.joints[:, 3 * leg], gait.joints[:, 3 * leg + 1])
        err = np.hypot(
            fx - (gait.feet_x[:, leg] - gait.com),
            fz - (gait.feet_z[:, leg] - hip_height),
        )
        assert err.max() < 1e-6  # sub-millimetre (here: sub-micrometre)
        # Foot flat: the ankle pitch cancels hip and knee.
        np.testing.assert_allclose(
            gait.joints[:, 3 * leg + 2],
            -(gait.joints[:, 3 * leg] + gait.joints[:, 3 * leg + 1]),
        )


def test_preview_servo_is_stable_and_tracks_a_step():
    ctrl = preview_controller(0.01, 0.26)
    at = np.zeros((4, 4))
    at[0, 0] = 1
    at[0, 1:] = ctrl.C @ ctrl.A
    at[1:, 1:] = ctrl.A
    bt = np.concatenate([[ctrl.C @ ctrl.B], ctrl.B])[:, None]
    closed = at - bt @ np.concatenate([[ctrl.gi], ctrl.gx])[None, :]
    assert np.max(np.abs(np.linalg.eigvals(closed))) < 1
    ref = np.where(np.arange(600) >= 300, 0.05, 0.0)
    states, zmp = track_zmp(ctrl, ref)
    assert abs(zmp[-1] - 0.05) < 1e-4 and abs(states[-1, 0] - 0.05) < 1e-4
    assert np.abs(zmp[:100]).max() < 1e-6  # nothing moves before the preview sees it


def test_zmp_is_the_cart_table_zmp_of_the_com(gait):
    acc = (gait.com[2:] - 2 * gait.com[1:-1] + gait.com[:-2]) / gait.dt**2
    cart_table = gait.com[1:-1] - gait.com_height / GRAVITY * acc
    np.testing.assert_allclose(gait.zmp[1:-1], cart_table, atol=2e-4)


def test_zmp_stays_in_the_support_foot_and_tracks_the_reference(gait):
    single = gait.support > 0
    front, back = support_polygon(gait)
    assert np.all(
        (gait.zmp[single] <= front[single]) & (gait.zmp[single] >= back[single])
    )
    margin = np.minimum(front - gait.zmp, gait.zmp - back)[single]
    assert margin.min() > 0.04  # well inside the sole, not on its edge
    start, stop = gait.steady
    assert np.abs(gait.zmp - gait.zmp_ref)[start:stop].max() < 5e-3


def test_gait_is_periodic_and_left_right_half_a_period_apart(gait):
    start, stop = gait.steady
    n = gait.samples_per_cycle
    joints = gait.joints[start:stop]
    assert np.abs(joints[n:] - joints[:-n]).max() < 2e-3  # rad, cycle to cycle
    half = n // 2
    np.testing.assert_allclose(joints[half:, 3:], joints[:-half, :3], atol=2e-3)
    assert np.ptp(joints, axis=0).min() > np.radians(5)  # every joint moves
    t, cycles = steady_cycles(gait)
    assert cycles.shape == (4 * n, 6) and t[0] == 0.0
    assert steady_cycles(gait, 2)[1].shape == (2 * n, 6)
    with pytest.raises(ValueError, match="num_cycles"):
        steady_cycles(gait, 9)


def test_default_gait_within_limits_and_bad_plans_raise(gait):
    degrees = np.degrees(gait.joints)
    for j, name in enumerate(gait.joint_names):
        low, high = nao.LIMITS_DEG[name]
        assert low <= degrees[:, j].min() and degrees[:, j].max() <= high
    with pytest.raises(GaitLimitError, match="reach"):
        nao_walk(step_length=0.2)
    with pytest.raises(JointLimitError, match=r"_pitch reaches .* outside NAO's range"):
        nao_walk(com_height=0.17)
    with pytest.raises(ValueError, match="whole number"):
        nao_walk(step_period=0.505)
    with pytest.raises(ValueError, match="double_support"):
        nao_walk(double_support=0.6)


# -- files


def sine_trajectory(num=400, dt=0.01, period=1.0):
    t = np.arange(num) * dt
    phase = 2 * np.pi * t / period
    values = np.stack([0.3 * np.sin(phase + k) + 0.1 * k for k in range(6)], axis=1)
    return Trajectory(t, values)


@pytest.mark.parametrize("ext", ["csv", "npz"])
@pytest.mark.parametrize("units", ["rad", "deg"])
def test_round_trip(tmp_path, ext, units):
    traj = sine_trajectory()
    path = tmp_path / f"walk.{ext}"
    save_trajectory(path, traj, units=units)
    back = load_trajectory(path)
    np.testing.assert_allclose(back.values, traj.values, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(back.t, traj.t)


def write_csv(path, header, rows, comment="# units=rad"):
    lines = [comment] if comment else []
    lines.append(",".join(header))
    lines += [",".join(str(x) for x in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_csv_without_time_uses_the_sample_rate_and_columns_reorder(tmp_path):
    traj = sine_trajectory()
    names = list(reversed(traj.joint_names))
    rows = traj.values[:, ::-1]
    path = write_csv(tmp_path / "a.csv", names, rows, "# units=rad sample_rate=100")
    back = load_trajectory(path)
    np.testing.assert_allclose(back.values, traj.values)
    np.testing.assert_allclose(back.t, traj.t, atol=1e-12)


def test_bad_files_raise_clear_errors(tmp_path):
    traj = sine_trajectory()
    header = ["time", *traj.joint_names]
    rows = np.column_stack([traj.t, traj.values])
    cases = {
        "missing": (
            header[:-1],
            rows[:, :-1],
            "# units=rad",
            r"missing \['right_ankle",
        ),
        "extra": (
            header + ["tail"],
            np.column_stack([rows, rows[:, 1]]),
            "# units=rad",
            r"extra \['tail'\]",
        ),
        "nan": (
            header,
            np.where(np.arange(7) == 3, np.nan, rows),
            "# units=rad",
            "NaN",
        ),
        "time": (header, rows[::-1], "# units=rad", "time must increase"),
        "units": (header, rows, None, "units must be declared"),
        "rate": (header[1:], rows[:, 1:], "# units=rad", "sample_rate"),
    }
    for name, (head, data, comment, match) in cases.items():
        path = write_csv(tmp_path / f"{name}.csv", head, data, comment)
        with pytest.raises(TrajectoryError, match=match):
            load_trajectory(path)
    # Joint-sized noise (0.3 rad), not past a leg joint's range, which would warn.
    noise = 0.3 * np.random.default_rng(0).normal(size=(400, 6))
    path = write_csv(tmp_path / "noise.csv", header, np.column_stack([traj.t, noise]))
    with pytest.raises(TrajectoryError, match=r"not periodic enough.*periodicity"):
        load_trajectory(path)
    coarse = sine_trajectory(num=40, dt=0.1, period=1.0)  # 10 samples a cycle
    path = tmp_path / "coarse.npz"
    save_trajectory(path, coarse)
    with pytest.raises(TrajectoryError, match="samples per cycle"):
        load_trajectory(path)
    with pytest.raises(TrajectoryError, match="unknown trajectory format"):
        load_trajectory(tmp_path / "walk.txt")


def test_a_byte_order_mark_and_mislabelled_units(tmp_path):
    traj = sine_trajectory()
    path = tmp_path / "walk.csv"
    save_trajectory(path, traj)
    # A spreadsheet's UTF-8 byte-order mark before the comment line.
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    np.testing.assert_allclose(load_trajectory(bom).values, traj.values)
    # Degrees declared as radians: beyond a full turn, refused.
    save_trajectory(path, traj, units="deg")
    with pytest.raises(TrajectoryError, match="likely holds degrees"):
        load_trajectory(path, units="rad")
    # Radians declared as degrees: a 0.3 rad swing becomes 0.005 rad, a warning.
    save_trajectory(path, traj)
    with pytest.warns(TrajectoryWarning, match="declare units=rad"):
        back = load_trajectory(path, units="deg")
    np.testing.assert_allclose(back.values, np.radians(traj.values))
    # Arrays missing from an NPZ are named.
    np.savez(tmp_path / "keys.npz", values=traj.values)
    with pytest.raises(TrajectoryError, match=r"lacks the arrays \['joint_names'"):
        load_trajectory(tmp_path / "keys.npz")


def test_detect_period_and_resample():
    traj = sine_trajectory(num=500, dt=0.01, period=0.8)
    period, score = detect_period(traj.t, traj.values)
    assert period == pytest.approx(0.8, abs=0.01) and score > 0.99
    fine = resample(traj, 0.004)
    assert fine.dt == pytest.approx(0.004)
    exact = 0.3 * np.sin(2 * np.pi * fine.t / 0.8)
    # Linear interpolation error of a sine: at most a (omega dt)^2 / 8.
    bound = 0.3 * (2 * np.pi / 0.8 * 0.01) ** 2 / 8
    assert np.abs(fine.values[:, 0] - exact).max() <= bound * 1.01


# -- the pattern suite


def test_pattern_suite_has_walking_and_random_patterns():
    suite = pattern_suite(0)
    assert len(suite) >= 100
    assert len({p.name for p in suite}) == len(suite)
    walking = [p for p in suite if p.kind == "walking"]
    random = [p for p in suite if p.kind == "random"]
    assert len(walking) == 30 and len(random) == 70
    assert (
        len({p.period for p in walking}) == 4
    )  # several speeds (periods 1.2 .. 0.8 s)
    for p in random:
        assert 1 in p.harmonics and max(p.harmonics) <= 4
        found, score = detect_period(p.t, p.y)
        assert found == pytest.approx(p.period, abs=0.02) and score > 0.95
        assert 0.5 <= 1 / p.period <= 2.0
    again = pattern_suite(0)
    other = pattern_suite(1)
    assert all(np.array_equal(a.y, b.y) for a, b in zip(suite, again, strict=True))
    assert not np.array_equal(suite[-1].y, other[-1].y)


def test_cli_gait_writes_loadable_csv_and_png(tmp_path):
    out = tmp_path / "gait.csv"
    assert cli.main(["gait", "--out", str(out), "--units", "deg"]) == 0
    traj = load_trajectory(out)
    assert traj.values.shape == (400, 6)
    assert (tmp_path / "gait.png").read_bytes()[:4] == b"\x89PNG"
    assert cli.main(["gait", "--out", str(tmp_path / "g.txt")]) == 2
    assert cli.main(["gait", "--out", str(out), "--step-length", "0.3"]) == 2


def test_walking_speed_is_step_length_over_period():
    g = nao_walk(step_length=0.05, step_period=0.45, num_cycles=2)
    start, stop = g.steady
    speed = (g.com[stop] - g.com[start]) / (g.t[stop] - g.t[start])
    assert speed == pytest.approx(0.05 / 0.45, rel=0.01)
    assert math.isclose(g.period, 0.9)


def test_the_imitated_walking_gait_takes_another_plan():
    from onn_jax.sim import walking_gait

    default = walking_gait(num_cycles=1)
    assert (default.step_length, default.step_period) == (0.05, 0.5)
    tall = walking_gait(
        num_cycles=1, step_length=0.08, step_period=0.4, com_height=0.28
    )
    assert (tall.step_length, tall.step_period, tall.com_height) == (0.08, 0.4, 0.28)
    # The hips ride higher over the same feet: the knees (columns 1 and 4) bend less.
    start, stop = default.steady
    bent = np.mean(default.joints[start:stop, [1, 4]])
    start, stop = tall.steady
    assert np.mean(tall.joints[start:stop, [1, 4]]) < bent
