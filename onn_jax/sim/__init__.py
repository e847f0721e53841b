"""The biped in MuJoCo: model, batched MJX rollouts, the C-engine backend, rendering.

Importing this package picks EGL for MuJoCo's offscreen rendering unless ``MUJOCO_GL``
is already set (MuJoCo reads it once, when it is first imported).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from onn_jax.sim.model import BipedConfig, biped_model, biped_xml
from onn_jax.sim.rollout import (
    Biped,
    FeedbackGains,
    Push,
    RolloutConfig,
    WalkMetrics,
    make_biped,
    rollout,
)

__all__ = [
    "Biped",
    "BipedConfig",
    "FeedbackGains",
    "Push",
    "RolloutConfig",
    "WalkMetrics",
    "biped_model",
    "biped_xml",
    "make_biped",
    "rollout",
]
