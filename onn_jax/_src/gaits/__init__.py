"""Reference walking trajectories: a NAO-sized preview-control gait, files, patterns."""

from onn_jax._src.gaits.cycles import cycle_starts, ensemble_cycle, trim_cycles
from onn_jax._src.gaits.files import (
    Trajectory,
    TrajectoryError,
    TrajectoryWarning,
    detect_period,
    load_trajectory,
    resample,
    save_trajectory,
    validate_trajectory,
)
from onn_jax._src.gaits.ik import GaitLimitError, ReachError, sagittal_fk, sagittal_ik
from onn_jax._src.gaits.patterns import Pattern, pattern_suite
from onn_jax._src.gaits.recorded import RECORDINGS, recorded_walk
from onn_jax._src.gaits.signal import TeachingSignal, say_period, teaching_signal
from onn_jax._src.gaits.walk import Gait, JointLimitError, nao_walk, steady_cycles

__all__ = [
    "RECORDINGS",
    "Gait",
    "GaitLimitError",
    "JointLimitError",
    "Pattern",
    "ReachError",
    "TeachingSignal",
    "Trajectory",
    "TrajectoryError",
    "TrajectoryWarning",
    "cycle_starts",
    "detect_period",
    "ensemble_cycle",
    "load_trajectory",
    "nao_walk",
    "pattern_suite",
    "recorded_walk",
    "resample",
    "sagittal_fk",
    "sagittal_ik",
    "save_trajectory",
    "say_period",
    "steady_cycles",
    "teaching_signal",
    "trim_cycles",
    "validate_trajectory",
]
