"""Particle swarm optimisation with a natural-gradient term (Eq. 8-9, Algorithm
1) as an ask/tell strategy over pytrees.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.pso import (
    CLIP,
    PERIODIC,
    REFLECT,
    Bounds,
    PSOHyperparams,
    SwarmState,
    ask,
    draw,
    frozen,
    init,
    poli_stable,
    pso_coefficients,
    tell,
)

__all__ = [
    "CLIP",
    "PERIODIC",
    "REFLECT",
    "Bounds",
    "PSOHyperparams",
    "SwarmState",
    "ask",
    "draw",
    "frozen",
    "init",
    "poli_stable",
    "pso_coefficients",
    "tell",
]
