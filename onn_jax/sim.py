"""Robots in MuJoCo: any MJCF through a mapping, the built-in biped, closed-loop
rollouts on MJX or MuJoCo's C engine (one ``rollout``, engines behind one ``reset`` /
``step`` contract), learning to walk and learning from a task's return, rendering.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.sim.control import (
    TRAIN_SEEDS,
    VALIDATION_SEEDS,
    ControlResult,
    control_box,
    noisy_starts,
    rhythmic_draw,
    robot_spec,
    task_returns,
    train_control,
    training_seeds,
    validation_seeds,
)
from onn_jax._src.sim.controller import (
    load_controller,
    load_spec,
    load_stored_mapping,
    save_controller,
    walker_params,
    walking_gait,
)
from onn_jax._src.sim.cpu import (
    CEngine,
)
from onn_jax._src.sim.engine import (
    Action,
    MJXEngine,
    Observation,
    State,
)
from onn_jax._src.sim.family import family_box, family_size, family_theta
from onn_jax._src.sim.inputs import (
    FeedbackGains,
    Push,
    Start,
)
from onn_jax._src.sim.learn import (
    WalkTrainResult,
    train_walking,
)
from onn_jax._src.sim.model import (
    BipedConfig,
    biped_mapping,
    biped_model,
    biped_xml,
)
from onn_jax._src.sim.render import (
    RenderUnavailable,
    render_frames,
    save_gif,
    save_png,
    save_strip,
)
from onn_jax._src.sim.reward import (
    MappedTask,
    mapped_task,
)
from onn_jax._src.sim.robot import (
    MappingError,
    Robot,
    RobotMap,
    load_mapping,
    load_model,
    make_robot,
    robot_map,
)
from onn_jax._src.sim.rollout import (
    ENGINES,
    RolloutConfig,
    WalkMetrics,
    make_biped,
    rollout,
)
from onn_jax._src.training.config import (
    ControlConfig,
    WalkTrainConfig,
)

__all__ = [
    "ENGINES",
    "TRAIN_SEEDS",
    "VALIDATION_SEEDS",
    "Action",
    "BipedConfig",
    "CEngine",
    "ControlConfig",
    "ControlResult",
    "FeedbackGains",
    "MJXEngine",
    "MappedTask",
    "MappingError",
    "Observation",
    "Push",
    "RenderUnavailable",
    "Robot",
    "RobotMap",
    "RolloutConfig",
    "Start",
    "State",
    "WalkMetrics",
    "WalkTrainConfig",
    "WalkTrainResult",
    "biped_mapping",
    "biped_model",
    "biped_xml",
    "control_box",
    "family_box",
    "family_size",
    "family_theta",
    "load_controller",
    "load_mapping",
    "load_model",
    "load_spec",
    "load_stored_mapping",
    "make_biped",
    "make_robot",
    "mapped_task",
    "noisy_starts",
    "render_frames",
    "rhythmic_draw",
    "robot_map",
    "robot_spec",
    "rollout",
    "save_controller",
    "save_gif",
    "save_png",
    "save_strip",
    "task_returns",
    "train_control",
    "train_walking",
    "training_seeds",
    "validation_seeds",
    "walker_params",
    "walking_gait",
]
