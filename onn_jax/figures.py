"""Matplotlib figures of a network, a fit, a learning curve and a gait.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.figures import (
    PulseResponse,
    plot_compare_curves,
    plot_fit,
    plot_gait,
    plot_learning_curve,
    plot_simulation,
    pulse_response,
)

__all__ = [
    "PulseResponse",
    "plot_compare_curves",
    "plot_fit",
    "plot_gait",
    "plot_learning_curve",
    "plot_simulation",
    "pulse_response",
]
