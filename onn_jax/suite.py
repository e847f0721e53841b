"""The DeepMind control suite's walker: its model, reward and episodes, scored by
dm_control itself (needs the ``control-suite`` extra).

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.sim.suite import (
    CONTROL_DT,
    EPISODE_STEPS,
    MOVE_SPEED,
    PHYSICS_STEPS,
    STAND_HEIGHT,
    SuiteReturns,
    WalkerTask,
    evaluate,
    tolerance,
    upright_state,
    walker_mapping,
    walker_model,
    walker_spec,
)

__all__ = [
    "CONTROL_DT",
    "EPISODE_STEPS",
    "MOVE_SPEED",
    "PHYSICS_STEPS",
    "STAND_HEIGHT",
    "SuiteReturns",
    "WalkerTask",
    "evaluate",
    "tolerance",
    "upright_state",
    "walker_mapping",
    "walker_model",
    "walker_spec",
]
