"""The DeepMind control suite's locomotion domains (walker, cheetah, hopper, quadruped
and swimmer): their models, their tasks' rewards in JAX, their episodes' starts, and the
evaluation of a controller by dm_control itself (needs the ``control-suite`` extra).

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.sim.suite import (
    CONTROL_DT,
    EPISODE_STEPS,
    PHYSICS_STEPS,
    SuiteReturns,
    evaluate,
    suite_mapping,
    suite_model,
    suite_starts,
    suite_task,
    upright_state,
    walker_mapping,
    walker_model,
    walker_spec,
)
from onn_jax._src.sim.tasks import (
    TASKS,
    CheetahTask,
    HopperTask,
    QuadrupedTask,
    SwimmerTask,
    TaskInputs,
    WalkerTask,
    tolerance,
)

__all__ = [
    "CONTROL_DT",
    "EPISODE_STEPS",
    "PHYSICS_STEPS",
    "TASKS",
    "CheetahTask",
    "HopperTask",
    "QuadrupedTask",
    "SuiteReturns",
    "SwimmerTask",
    "TaskInputs",
    "WalkerTask",
    "evaluate",
    "suite_mapping",
    "suite_model",
    "suite_starts",
    "suite_task",
    "tolerance",
    "upright_state",
    "walker_mapping",
    "walker_model",
    "walker_spec",
]
