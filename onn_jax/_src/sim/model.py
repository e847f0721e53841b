"""A NAO-sized planar biped in MJCF: the model, its constants and its standing pose.

The sagittal plane only: the torso has three root joints (slide ``x`` forward, slide
``z`` up, hinge ``pitch`` about ``y``), each leg a hip, a knee and an ankle pitch hinge,
all about ``+y``. With ``x`` forward, a positive angle about ``+y`` swings the part
below the joint backwards, so the signs are NAO's (docs/gaits.md): negative
hip pitch is flexion (thigh forward), positive knee pitch is flexion, and the foot is
flat when ``hip + knee + ankle = 0``. The zero pose is NAO's (legs straight), so the
gait generator's angles are the set points as they are, with no offset.

Lengths are NAO V5's (:mod:`gaits.nao`): hips 85 mm below the torso frame,
thigh 100 mm, tibia 102.9 mm, sole 45.19 mm below the ankle. Masses (about 4.9 kg in
all) put the whole-body centre of mass about 5 cm above the hips, as the gait's
cart-table model assumes. Each foot is a capsule along the sole, the only geoms that
touch the floor (``contype``/``conaffinity``). Sensors: a torso gyro and a touch
sensor under each sole. Actuators are ``<position>`` servos (PD: ``kp``, ``kv``) with
a torque limit a small servo could give; :mod:`onn_jax.sim.rollout` adds the integral
term in its scan carry, which makes them PID.
"""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np

from onn_jax._src.gaits import nao
from onn_jax._src.network import BIPED_JOINTS

FOOT_RADIUS = 0.01
SENSORS = ("gyro_pitch", "left_touch", "right_touch")


@dataclasses.dataclass(frozen=True)
class BipedConfig:
    """Physical and numerical settings of the model (static).

    Attributes:
      timestep: physics step (s).
      substeps: physics steps per control step; the control period
        ``timestep * substeps`` must equal the network's ``dt``.
      kp, kv: servo stiffness (N m / rad) and damping (N m s / rad).
      ki: integral gain of the PID (N m / (rad s)), applied in the rollout.
      torque_limit: servo torque limit (N m).
      masses: torso, thigh, tibia, foot (kg).
      friction: sliding friction of the soles on the floor.
      solver: constraint solver, ``"Newton"`` or ``"CG"``.
      iterations, ls_iterations: constraint solver iterations and line-search
        iterations per solver iteration.
    """

    timestep: float = 0.005
    substeps: int = 2
    kp: float = 40.0
    kv: float = 0.8
    ki: float = 0.0
    torque_limit: float = 8.0
    masses: tuple[float, float, float, float] = (3.2, 0.39, 0.30, 0.16)
    friction: float = 1.0
    solver: str = "Newton"
    iterations: int = 4
    ls_iterations: int = 8

    def __post_init__(self):
        if self.solver not in ("Newton", "CG"):
            raise ValueError(f"solver must be 'Newton' or 'CG', got {self.solver!r}")
        if self.iterations < 1 or self.ls_iterations < 1 or self.substeps < 1:
            raise ValueError("iterations, ls_iterations and substeps must be >= 1")

    @property
    def control_dt(self) -> float:
        return self.timestep * self.substeps


def _leg(side: str, y: float, cfg: BipedConfig, limits) -> str:
    _, m_thigh, m_tibia, m_foot = cfg.masses
    lo = {k: np.deg2rad(v[0]) for k, v in limits.items()}
    hi = {k: np.deg2rad(v[1]) for k, v in limits.items()}
    r = FOOT_RADIUS
    sole = -nao.FOOT_HEIGHT + r
    heel, toe = -nao.FOOT_BACK + r, nao.FOOT_FRONT - r
    j = f"{side}_"
    return f"""
    <body name="{j}thigh" pos="0 {y} {-nao.HIP_OFFSET_Z}">
      <joint name="{j}hip_pitch" range="{lo[j + "hip_pitch"]} {hi[j + "hip_pitch"]}"/>
      <geom name="{j}thigh" type="capsule" fromto="0 0 0 0 0 {-nao.THIGH}"
            size="0.02" mass="{m_thigh}" class="visual"/>
      <body name="{j}tibia" pos="0 0 {-nao.THIGH}">
        <joint name="{j}knee_pitch"
               range="{lo[j + "knee_pitch"]} {hi[j + "knee_pitch"]}"/>
        <geom name="{j}tibia" type="capsule" fromto="0 0 0 0 0 {-nao.TIBIA}"
              size="0.018" mass="{m_tibia}" class="visual"/>
        <body name="{j}foot" pos="0 0 {-nao.TIBIA}">
          <joint name="{j}ankle_pitch"
                 range="{lo[j + "ankle_pitch"]} {hi[j + "ankle_pitch"]}"/>
          <geom name="{j}foot" type="capsule" fromto="{heel} 0 {sole} {toe} 0 {sole}"
                size="{r}" mass="{m_foot}" class="sole"/>
          <site name="{j}sole" type="box" pos="{(heel + toe) / 2} 0 {sole - r}"
                size="{(toe - heel) / 2 + r} 0.03 {2 * r}"/>
        </body>
      </body>
    </body>"""


def biped_xml(cfg: BipedConfig = BipedConfig()) -> str:
    """The MJCF text of the planar biped."""
    m_torso, m_thigh, m_tibia, m_foot = cfg.masses
    # Torso centre of mass above the hips such that the whole body's is about 5 cm up
    # (legs straight: thigh, tibia and foot centres about 5, 15 and 24 cm down).
    legs = 2 * (m_thigh + m_tibia + m_foot)
    leg_com = -2 * (0.05 * m_thigh + 0.15 * m_tibia + 0.24 * m_foot) / legs
    torso_com = (0.05 * (m_torso + legs) - legs * leg_com) / m_torso
    torso_z = torso_com - nao.HIP_OFFSET_Z  # in the torso frame
    hy, hz = nao.HIP_OFFSET_Y, nao.HIP_OFFSET_Z
    legs_xml = "".join(
        _leg(side, y, cfg, nao.LIMITS_DEG)
        for side, y in (("left", nao.HIP_OFFSET_Y), ("right", -nao.HIP_OFFSET_Y))
    )
    actuators = "".join(
        f'\n    <position name="{name}" joint="{name}" kp="{cfg.kp}" kv="{cfg.kv}" '
        f'forcerange="{-cfg.torque_limit} {cfg.torque_limit}"/>'
        for name in BIPED_JOINTS
    )
    return f"""<mujoco model="onn_planar_biped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{cfg.timestep}" integrator="implicitfast" solver="{cfg.solver}"
          iterations="{cfg.iterations}" ls_iterations="{cfg.ls_iterations}">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 1 0" damping="0.05" armature="0.01"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" rgba="0.75 0.78 0.82 1"/>
    </default>
    <default class="sole">
      <geom contype="0" conaffinity="1" condim="3" friction="{cfg.friction} 0.02 0.01"
            rgba="0.2 0.3 0.6 1"/>
    </default>
    <site rgba="0 0 0 0"/>
  </default>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85"
             rgb2="0.7 0.7 0.7" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" texuniform="true"/>
  </asset>
  <worldbody>
    <light pos="0 -1 2" dir="0 1 -2" directional="true"/>
    <geom name="floor" type="plane" size="20 2 0.1" material="grid"
          contype="1" conaffinity="0" condim="3"/>
    <body name="torso" pos="0 0 0">
      <camera name="side" pos="0 -0.8 0.25" xyaxes="1 0 0 0 0.3 1" mode="trackcom"/>
      <joint name="root_x" type="slide" axis="1 0 0" damping="0" armature="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" damping="0" armature="0"/>
      <joint name="root_pitch" type="hinge" axis="0 1 0" damping="0" armature="0"/>
      <geom name="torso" type="box" pos="0 0 {torso_z}" size="0.04 0.07 0.06"
            mass="{m_torso}" class="visual"/>
      <geom name="pelvis" type="capsule" fromto="0 0 {-nao.HIP_OFFSET_Z} 0 0 {torso_z}"
            size="0.025" mass="0" class="visual"/>
      <geom name="hips" type="capsule" size="0.02" mass="0" class="visual"
            fromto="0 {hy} {-hz} 0 {-hy} {-hz}"/>
      <site name="imu" pos="0 0 0"/>{legs_xml}
    </body>
  </worldbody>
  <actuator>{actuators}
  </actuator>
  <sensor>
    <gyro name="gyro" site="imu"/>
    <touch name="left_touch" site="left_sole"/>
    <touch name="right_touch" site="right_sole"/>
  </sensor>
</mujoco>
"""


@functools.lru_cache(maxsize=8)
def biped_model(cfg: BipedConfig = BipedConfig()) -> mujoco.MjModel:
    """Compile :func:`biped_xml` (cached per config)."""
    return mujoco.MjModel.from_xml_string(biped_xml(cfg))


def total_mass(model: mujoco.MjModel) -> float:
    return float(np.sum(model.body_mass))


def standing_qpos(model: mujoco.MjModel, joints: np.ndarray) -> np.ndarray:
    """``qpos (nq,)`` with the legs at ``joints (6,)`` (rad, BIPED_JOINTS order), the
    torso upright and the lower sole resting on the floor."""
    joints = np.asarray(joints, np.float64)
    if joints.shape != (len(BIPED_JOINTS),):
        raise ValueError(f"joints must have shape (6,), got {joints.shape}")
    data = mujoco.MjData(model)
    qpos = np.zeros(model.nq)
    qpos[3:] = joints
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    lowest = np.inf
    for side in ("left", "right"):
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
        half = model.geom_size[gid, 1]
        axis = data.geom_xmat[gid].reshape(3, 3)[:, 2]
        for end in (-1.0, 1.0):
            z = data.geom_xpos[gid, 2] + end * half * axis[2]
            lowest = min(lowest, z - FOOT_RADIUS)
    qpos[1] = -lowest
    return qpos


def biped_mapping(
    cfg: BipedConfig = BipedConfig(),
    height_band: tuple[float, float] = (0.22, 0.45),
    max_pitch: float = 0.6,
    integral_limit: float = 0.2,
) -> dict:
    """The biped's robot mapping (:mod:`sim.robot`): the six leg servos in
    :data:`BIPED_JOINTS` order, the gyro's pitch rate and the soles' forces over the
    weight as sensors, a fall when the torso's height leaves ``height_band`` (m) or
    its pitch exceeds ``max_pitch`` (rad), forward along ``root_x``."""
    return {
        "outputs": [
            {"joint": name, "mode": "position", "ki": cfg.ki} for name in BIPED_JOINTS
        ],
        "sensors": [
            {"sensor": "gyro", "component": 1},
            {"sensor": "left_touch", "scale": "1/weight"},
            {"sensor": "right_touch", "scale": "1/weight"},
        ],
        "fall": [
            {"joint": "root_z", "range": list(height_band)},
            {"joint": "root_pitch", "range": [-max_pitch, max_pitch]},
        ],
        "forward": {"joint": "root_x"},
        "push": {"body": "torso", "direction": [1.0, 0.0, 0.0]},
        "stand_on": {"geom": "floor", "joint": "root_z"},
        "substeps": cfg.substeps,
        "integral_limit": integral_limit,
    }
