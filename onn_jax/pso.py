"""Particle swarm optimisation with a natural-gradient term (Eq. 8-9, Algorithm
1) as an ask/tell strategy over pytrees: the :class:`PSO` object (evosax's manner:
static sizes and box, runtime hyperparameters, ``tell`` returning metrics) or the
functions it calls.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.pso import (
    CLIP,
    PERIODIC,
    PSO,
    REFLECT,
    Bounds,
    PSOHyperparams,
    SwarmState,
    TellMetrics,
    ask,
    draw,
    frozen,
    init,
    neighbourhood_best,
    poli_stable,
    pso_coefficients,
    tell,
)

__all__ = [
    "CLIP",
    "PERIODIC",
    "PSO",
    "REFLECT",
    "Bounds",
    "PSOHyperparams",
    "SwarmState",
    "TellMetrics",
    "ask",
    "draw",
    "frozen",
    "init",
    "neighbourhood_best",
    "poli_stable",
    "pso_coefficients",
    "tell",
]
