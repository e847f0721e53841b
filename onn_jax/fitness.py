"""How a network is scored against a teaching signal: RMSE by simulation or
closed form, and the harmonic least-squares yardstick.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.dynamics import (
    simulate_fitness,
)
from onn_jax._src.fitness import (
    closed_form_fitness,
    harmonic_fit,
    harmonic_spectrum,
    joint_rmse,
    overall_rmse,
    rmse,
)

__all__ = [
    "closed_form_fitness",
    "harmonic_fit",
    "harmonic_spectrum",
    "joint_rmse",
    "overall_rmse",
    "rmse",
    "simulate_fitness",
]
