"""The O-neuron (Eq. 1-5): the O-function, its pieces and one neuron's Euler step.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.neuron import (
    NeuronState,
    neuron_init,
    neuron_output,
    neuron_step,
    o_function,
    o_function_dc,
    phi,
    psi,
)

__all__ = [
    "NeuronState",
    "neuron_init",
    "neuron_output",
    "neuron_step",
    "o_function",
    "o_function_dc",
    "phi",
    "psi",
]
