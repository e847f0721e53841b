"""onn_jax: oscillatory neural networks of O-neurons, trained by natural-gradient PSO.

Shahbazi, Jamshidi, Monadjemi, Eslami Manoochehri, "Training oscillatory neural networks
using natural gradient particle swarm optimization", Robotica.
"""

from onn_jax.ascent import natural_gradient_ascent, natural_gradient_preconditioner
from onn_jax.dynamics import (
    network_init,
    network_output,
    network_phase,
    network_step,
    simulate,
    time_grid,
)
from onn_jax.natural_gradient import (
    ENACResult,
    enac_natural_gradient,
    exact_natural_gradient,
    network_natural_gradient,
)
from onn_jax.network import (
    BIPED_JOINTS,
    JointLayout,
    NetworkSpec,
    NetworkState,
    NeuronInputs,
    ONNParams,
    check_params,
    closed_form,
    init_params,
    joint_layout,
    joint_output,
    phase_offsets,
    ravel_params,
    unravel_params,
)
from onn_jax.neuron import (
    NeuronState,
    neuron_init,
    neuron_output,
    neuron_step,
    o_function,
    o_function_dc,
    phi,
    psi,
)
from onn_jax.pso import (
    Bounds,
    PSOHyperparams,
    SwarmState,
)
from onn_jax.training import (
    CheckpointError,
    SweepResult,
    TrainConfig,
    TrainResult,
    sweep,
    train,
)

__version__ = "0.1.0"

__all__ = [
    "BIPED_JOINTS",
    "Bounds",
    "CheckpointError",
    "ENACResult",
    "JointLayout",
    "NetworkSpec",
    "NetworkState",
    "NeuronInputs",
    "NeuronState",
    "ONNParams",
    "PSOHyperparams",
    "SwarmState",
    "SweepResult",
    "TrainConfig",
    "TrainResult",
    "check_params",
    "closed_form",
    "enac_natural_gradient",
    "exact_natural_gradient",
    "init_params",
    "joint_layout",
    "joint_output",
    "natural_gradient_ascent",
    "natural_gradient_preconditioner",
    "network_init",
    "network_natural_gradient",
    "network_output",
    "network_phase",
    "network_step",
    "neuron_init",
    "neuron_output",
    "neuron_step",
    "o_function",
    "o_function_dc",
    "phase_offsets",
    "phi",
    "psi",
    "ravel_params",
    "simulate",
    "sweep",
    "time_grid",
    "train",
    "unravel_params",
]
