"""Training a network on a teaching signal: Algorithm 1's stages as one compiled
loop (:func:`train`), many trainings at once (:func:`sweep`), checkpoints, and the
search box a run uses (:func:`joint_bounds` of :func:`frequency_bands`, with the
:func:`harmonic_start`), for other optimisers to search the same one.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.memory import (
    MemoryPlanError,
)
from onn_jax._src.training.checkpoint import (
    CheckpointError,
)
from onn_jax._src.training.config import (
    ABLATIONS,
    STAGES,
    Settings,
    TrainConfig,
    ablation,
)
from onn_jax._src.training.driver import SweepResult, TrainResult, sweep, train
from onn_jax._src.training.problem import (
    frequency_bands,
    harmonic_start,
    joint_bounds,
)

__all__ = [
    "ABLATIONS",
    "STAGES",
    "CheckpointError",
    "MemoryPlanError",
    "Settings",
    "SweepResult",
    "TrainConfig",
    "TrainResult",
    "ablation",
    "frequency_bands",
    "harmonic_start",
    "joint_bounds",
    "sweep",
    "train",
]
