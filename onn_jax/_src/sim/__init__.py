"""Robots in MuJoCo: the biped, any MJCF with a mapping, batched MJX rollouts, the
C-engine backend, rendering.

Importing this package picks MuJoCo's offscreen GL backend unless ``MUJOCO_GL`` is
already set: EGL where its library is found, else OSMesa where that is, else none
(simulation works; rendering then raises a clear error). MuJoCo reads the variable once,
when it is first imported, so import this package before ``mujoco``.
"""

import ctypes.util
import os

if "MUJOCO_GL" not in os.environ:
    # Naming a backend whose library is missing makes `import mujoco` itself fail.
    if ctypes.util.find_library("EGL"):
        os.environ["MUJOCO_GL"] = "egl"
    elif ctypes.util.find_library("OSMesa"):
        os.environ["MUJOCO_GL"] = "osmesa"

import contextlib
import io

# mujoco.mjx prints "Failed to import warp" on stdout when its optional Warp
# implementation is absent, and Warp, where it is installed, greets on stdout when it
# first initialises: neither line is news to a user of this package.
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
try:
    import warp
except ImportError:
    pass
else:
    warp.config.log_level = warp.LOG_WARNING

from onn_jax._src.sim.inputs import FeedbackGains, Push, Start
from onn_jax._src.sim.model import BipedConfig, biped_mapping, biped_model, biped_xml
from onn_jax._src.sim.robot import MappingError, Robot, RobotMap, make_robot, robot_map
from onn_jax._src.sim.rollout import (
    RolloutConfig,
    WalkMetrics,
    make_biped,
    rollout,
)

__all__ = [
    "BipedConfig",
    "FeedbackGains",
    "MappingError",
    "Push",
    "Robot",
    "RobotMap",
    "RolloutConfig",
    "Start",
    "WalkMetrics",
    "biped_mapping",
    "biped_model",
    "biped_xml",
    "make_biped",
    "make_robot",
    "robot_map",
    "rollout",
]
