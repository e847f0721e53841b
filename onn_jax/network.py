"""The oscillatory network (Eq. 6-7): its spec and parameters, the Euler
simulation, the closed-form output and the flat parameter layout.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.dynamics import (
    network_init,
    network_output,
    network_phase,
    network_step,
    simulate,
    time_grid,
)
from onn_jax._src.network import (
    JointLayout,
    NetworkState,
    NeuronInputs,
    ONNParams,
    check_params,
    closed_form,
    flat_to_joints,
    init_params,
    joint_layout,
    joint_output,
    joints_to_flat,
    joints_to_params,
    phase_offsets,
    ravel_params,
    unravel_params,
)
from onn_jax._src.sizing import (
    neurons_needed,
    sized_spec,
)
from onn_jax._src.spec import (
    BIPED_JOINTS,
    NetworkSpec,
)

__all__ = [
    "BIPED_JOINTS",
    "JointLayout",
    "NetworkSpec",
    "NetworkState",
    "NeuronInputs",
    "ONNParams",
    "check_params",
    "closed_form",
    "flat_to_joints",
    "init_params",
    "joint_layout",
    "joint_output",
    "joints_to_flat",
    "joints_to_params",
    "network_init",
    "network_output",
    "network_phase",
    "network_step",
    "neurons_needed",
    "phase_offsets",
    "ravel_params",
    "simulate",
    "sized_spec",
    "time_grid",
    "unravel_params",
]
