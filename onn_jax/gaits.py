"""Reference walking trajectories: a NAO-sized preview-control gait, recorded
walks, files, periods and cycles, pattern suites.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.gaits.cycles import (
    cycle_starts,
    ensemble_cycle,
    trim_cycles,
)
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
from onn_jax._src.gaits.ik import (
    GaitLimitError,
    ReachError,
    sagittal_fk,
    sagittal_ik,
)
from onn_jax._src.gaits.patterns import (
    Pattern,
    pattern_suite,
)
from onn_jax._src.gaits.period import (
    Period,
    estimate_period,
    refine_period,
)
from onn_jax._src.gaits.recorded import (
    RECORDINGS,
    recorded_walk,
    source_of,
)
from onn_jax._src.gaits.signal import (
    TeachingSignal,
    teaching_signal,
)
from onn_jax._src.gaits.synthetic import (
    gait_like,
)
from onn_jax._src.gaits.walk import (
    Gait,
    JointLimitError,
    nao_walk,
    steady_cycles,
)

__all__ = [
    "RECORDINGS",
    "Gait",
    "GaitLimitError",
    "JointLimitError",
    "Pattern",
    "Period",
    "ReachError",
    "TeachingSignal",
    "Trajectory",
    "TrajectoryError",
    "TrajectoryWarning",
    "cycle_starts",
    "detect_period",
    "ensemble_cycle",
    "estimate_period",
    "gait_like",
    "load_trajectory",
    "nao_walk",
    "pattern_suite",
    "recorded_walk",
    "refine_period",
    "resample",
    "sagittal_fk",
    "sagittal_ik",
    "save_trajectory",
    "source_of",
    "steady_cycles",
    "teaching_signal",
    "trim_cycles",
    "validate_trajectory",
]
