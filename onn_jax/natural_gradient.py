"""Natural gradients of the Gaussian policy's return (Eq. 10-11): exact, by eNAC
regression, and natural-gradient ascent.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.ascent import (
    AscentResult,
    natural_gradient_ascent,
    natural_gradient_preconditioner,
)
from onn_jax._src.natural_gradient import (
    ENACResult,
    enac_natural_gradient,
    exact_natural_gradient,
    network_natural_gradient,
)
from onn_jax._src.policy import (
    episode_return,
    gaussian_log_prob,
)

__all__ = [
    "AscentResult",
    "ENACResult",
    "enac_natural_gradient",
    "episode_return",
    "exact_natural_gradient",
    "gaussian_log_prob",
    "natural_gradient_ascent",
    "natural_gradient_preconditioner",
    "network_natural_gradient",
]
