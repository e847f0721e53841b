"""A NAO-sized sagittal walk: footstep plan, ZMP preview control, swing feet and IK.

The plan: stand, then steps of ``step_period`` seconds, each a double-support share in
which the ZMP reference moves linearly from the old support foot to the new one, then
single support with the ZMP reference on the support foot while the other foot swings.
The first step is half length, the last brings the feet together; footholds are
``step_length`` apart. :mod:`gaits.preview` turns the ZMP reference into the
CoM trajectory of the cart-table model. Each swing foot follows a quintic
(``10 s^3 - 15 s^4 + 6 s^5``) forward and lifts by ``step_height (1 - cos 2 pi s) / 2``,
both with zero velocity at lift-off and touch-down. The hips ride
``com_above_hip`` below the CoM with the torso upright, and the sagittal IK of
:mod:`gaits.ik` gives the six pitch angles, checked against NAO's limits.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from onn_jax._src.gaits import nao
from onn_jax._src.gaits.ik import GaitLimitError, sagittal_ik
from onn_jax._src.gaits.preview import preview_controller, track_zmp
from onn_jax._src.host import check_host
from onn_jax._src.network import BIPED_JOINTS

# Bytes a gait sample takes while the plan is built (lists of small arrays, the ZMP
# preview's arrays): about 700 measured; the estimate refuses a gait that cannot fit.
_SAMPLE_BYTES = 1024


class JointLimitError(GaitLimitError):
    """A planned joint angle lies outside NAO's range."""


@dataclasses.dataclass(frozen=True)
class Gait:
    """A generated walk. Arrays are numpy, ``T`` samples ``dt`` apart.

    Attributes:
      t: times (s), ``(T,)``.
      joints: pitch angles (rad), ``(T, 6)`` in :data:`onn_jax.BIPED_JOINTS` order
        (left hip, knee, ankle, right hip, knee, ankle).
      com: CoM position along the walk (m), ``(T,)``.
      zmp, zmp_ref: the cart-table ZMP of that CoM and its reference (m), ``(T,)``.
      feet_x, feet_z: ankle position along the walk and height above the floor (m),
        ``(T, 2)`` for (left, right).
      support: 0 in double support, 1 on the left foot, 2 on the right, ``(T,)``.
      period: gait cycle (two steps), s.
      steady: ``(start, stop)`` sample indices of the whole steady-state cycles.
    """

    t: np.ndarray
    joints: np.ndarray
    com: np.ndarray
    zmp: np.ndarray
    zmp_ref: np.ndarray
    feet_x: np.ndarray
    feet_z: np.ndarray
    support: np.ndarray
    period: float
    step_period: float
    step_length: float
    com_height: float
    dt: float
    steady: tuple[int, int]
    joint_names: tuple[str, ...] = BIPED_JOINTS

    @property
    def samples_per_cycle(self) -> int:
        return round(self.period / self.dt)


def _quintic(s):
    return s**3 * (10 - 15 * s + 6 * s * s)


def _positive(name, value):
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be positive and finite, got {value}")


def nao_walk(
    *,
    step_length: float = 0.04,
    step_period: float = 0.5,
    com_height: float = 0.26,
    step_height: float = 0.015,
    dt: float = 0.01,
    num_cycles: int = 4,
    double_support: float = 0.2,
    com_above_hip: float = 0.05,
    preview_time: float = 1.6,
    stand_time: float = 1.0,
) -> Gait:
    """Generate a straight sagittal walk of a NAO-sized biped.

    Args:
      step_length: distance between successive footholds (m); speed is
        ``step_length / step_period``.
      step_period: duration of one step (s); the gait cycle is two steps. Must be a
        whole number of ``dt``.
      com_height: cart-table height ``z_c`` (m).
      step_height: swing-foot lift (m).
      dt: sample time (s).
      num_cycles: whole steady-state gait cycles wanted (start and stop transients
        are added around them).
      double_support: share of each step in double support, in ``[0, 0.5)``.
      com_above_hip: CoM height above the hip joints (m).
      preview_time: preview horizon (s).
      stand_time: standing time before the first and after the last step (s).

    Returns:
      A :class:`Gait`.

    Raises:
      ValueError for bad arguments; a :class:`GaitLimitError`
      (:class:`JointLimitError` or :class:`ReachError`) when the plan exceeds NAO's
      legs.
    """
    for name, value in dict(
        step_period=step_period, com_height=com_height, dt=dt, preview_time=preview_time
    ).items():
        _positive(name, value)
    if not (math.isfinite(step_length) and step_length >= 0):
        raise ValueError(f"step_length must be >= 0, got {step_length}")
    if not (math.isfinite(step_height) and step_height >= 0):
        raise ValueError(f"step_height must be >= 0, got {step_height}")
    if not 0 <= double_support < 0.5:
        raise ValueError(f"double_support must be in [0, 0.5), got {double_support}")
    if isinstance(num_cycles, bool) or int(num_cycles) != num_cycles or num_cycles < 1:
        raise ValueError(f"num_cycles must be a positive integer, got {num_cycles!r}")
    n_step = round(step_period / dt)
    if abs(n_step * dt - step_period) > 1e-9 * step_period or n_step < 4:
        raise ValueError(
            f"step_period = {step_period} must be a whole number (>= 4) of dt = {dt}"
        )
    n_ds = round(double_support * n_step)
    n_ss = n_step - n_ds
    n_stand = round(stand_time / dt)
    margin = math.ceil(preview_time / step_period) + 1
    num_steps = 2 + 2 * num_cycles + margin
    samples = 2 * n_stand + num_steps * n_step
    check_host(
        samples * _SAMPLE_BYTES, f"a gait of {samples} samples (its cycles over dt)",
        each=_SAMPLE_BYTES, unit="samples",
    )  # fmt: skip

    zmp_ref, feet_x, lift, support = [], [], [], []
    feet = np.zeros(2)  # (left, right) foothold x
    for _ in range(n_stand):
        zmp_ref.append(0.0)
        feet_x.append(feet.copy())
        lift.append(np.zeros(2))
        support.append(0)
    previous = 0.0
    for i in range(num_steps):
        stance = 1 if i % 2 == 0 else 0  # right foot supports the even steps
        swing = 1 - stance
        here = feet[stance]
        target = (i + 1) * step_length if i < num_steps - 1 else here
        for k in range(n_ds):
            zmp_ref.append(previous + (here - previous) * (k + 1) / n_ds)
            feet_x.append(feet.copy())
            lift.append(np.zeros(2))
            support.append(0)
        start = feet[swing]
        for k in range(n_ss):
            s = k / n_ss
            pos = feet.copy()
            pos[swing] = start + (target - start) * _quintic(s)
            up = np.zeros(2)
            up[swing] = step_height * (1 - math.cos(2 * math.pi * s)) / 2
            zmp_ref.append(here)
            feet_x.append(pos)
            lift.append(up)
            support.append(2 - swing)  # 1: left supports, 2: right supports
        feet[swing] = target
        previous = here
    for _ in range(n_ds + n_stand):
        zmp_ref.append(previous)
        feet_x.append(feet.copy())
        lift.append(np.zeros(2))
        support.append(0)

    zmp_ref = np.asarray(zmp_ref)
    feet_x = np.asarray(feet_x)
    feet_z = nao.FOOT_HEIGHT + np.asarray(lift)
    ctrl = preview_controller(dt, com_height, preview_time)
    states, zmp = track_zmp(ctrl, zmp_ref)
    com = states[:, 0]
    hip_height = com_height - com_above_hip
    legs = [sagittal_ik(feet_x[:, f] - com, feet_z[:, f] - hip_height) for f in (0, 1)]
    joints = np.stack([*legs[0], *legs[1]], axis=1)
    t = np.arange(len(zmp_ref)) * dt
    check_joint_limits(t, joints)
    start = n_stand + 2 * n_step
    steady = (start, start + 2 * n_step * num_cycles)
    return Gait(
        t=t,
        joints=joints,
        com=com,
        zmp=zmp,
        zmp_ref=zmp_ref,
        feet_x=feet_x,
        feet_z=feet_z,
        support=np.asarray(support, np.int8),
        period=2 * step_period,
        step_period=step_period,
        step_length=step_length,
        com_height=com_height,
        dt=dt,
        steady=steady,
    )


def check_joint_limits(t: np.ndarray, joints: np.ndarray) -> None:
    """Raise JointLimitError at the earliest sample where a joint leaves its range."""
    degrees = np.degrees(joints)
    low, high = np.array([nao.LIMITS_DEG[name] for name in BIPED_JOINTS]).T
    outside = (degrees < low) | (degrees > high)
    if outside.any():
        k, j = np.argwhere(outside)[0]
        name = BIPED_JOINTS[j]
        raise JointLimitError(
            f"{name} reaches {degrees[k, j]:.1f} deg at t = {t[k]:.2f} s, outside "
            f"NAO's range [{low[j]}, {high[j]}] deg: shorten step_length or change "
            "com_height"
        )


def steady_cycles(gait: Gait, num_cycles: int | None = None):
    """Whole steady-state cycles for training: ``(t (K,), joints (K, 6))``, t from 0.

    ``num_cycles`` defaults to all of them; start and stop transients are dropped.
    """
    start, stop = gait.steady
    available = (stop - start) // gait.samples_per_cycle
    num = available if num_cycles is None else int(num_cycles)
    if not 1 <= num <= available:
        raise ValueError(f"num_cycles must be in [1, {available}], got {num_cycles}")
    stop = start + num * gait.samples_per_cycle
    return gait.t[start:stop] - gait.t[start], gait.joints[start:stop]
