"""onn_jax: oscillatory neural networks of O-neurons, trained by natural-gradient PSO.

Shahbazi, Jamshidi, Monadjemi, Eslami Manoochehri, "Training oscillatory neural networks
using natural gradient particle swarm optimization", Robotica.

The names here are the main path: a :class:`NetworkSpec`, its :class:`ONNParams`,
:func:`simulate` or :func:`closed_form` to run it, :func:`train` (and :func:`sweep`) to
fit it to a teaching signal by NG-PSO (:class:`TrainConfig`, :class:`PSOHyperparams`).
Each part has its own public module:

==========================  =========================================================
``onn_jax.neuron``          the O-neuron (Eq. 1-5)
``onn_jax.network``         the network (Eq. 6-7): spec, parameters, simulation
``onn_jax.pso``             the ask/tell swarm (Eq. 8-9, Algorithm 1)
``onn_jax.natural_gradient``  exact and eNAC natural gradients (Eq. 10-11), ascent
``onn_jax.fitness``         RMSE by simulation or closed form, the harmonic yardstick
``onn_jax.training``        :func:`train`, :func:`sweep`, their config and results
``onn_jax.gaits``           reference trajectories: built-in, recorded, from files
``onn_jax.sim``             MuJoCo robots, closed-loop rollouts, learning to walk
``onn_jax.suite``           the DeepMind control suite's walker (an optional extra)
``onn_jax.figures``         matplotlib figures
``onn_jax.experiments``     the paper's Table II
``onn_jax.baselines``       the paper's peers: CDS-ODS, PCPG, the look-up table
``onn_jax.cli``             the ``onn-jax`` command
==========================  =========================================================

Names and modules load on first use (``import onn_jax`` alone imports no JAX, and
``onn_jax.sim`` imports MuJoCo). Everything under
``onn_jax._src`` is internal and may change between releases.
"""

import importlib

__version__ = "0.1.0"


MODULES = (
    "baselines",
    "cli",
    "experiments",
    "figures",
    "fitness",
    "gaits",
    "natural_gradient",
    "network",
    "neuron",
    "pso",
    "sim",
    "suite",
    "training",
)


# Where each top-level name lives: ``import onn_jax`` imports nothing heavy (not even
# JAX), so that ``onn-jax --help`` answers at once; a name loads when first used.
_HOMES = {
    "CheckpointError": "training.checkpoint",
    "NetworkSpec": "spec",
    "ONNParams": "network",
    "PSOHyperparams": "pso",
    "SweepResult": "training.driver",
    "TrainConfig": "training.config",
    "TrainResult": "training.driver",
    "closed_form": "network",
    "enac_natural_gradient": "natural_gradient",
    "exact_natural_gradient": "natural_gradient",
    "init_params": "network",
    "natural_gradient_ascent": "ascent",
    "ravel_params": "network",
    "simulate": "dynamics",
    "sweep": "training.driver",
    "train": "training.driver",
    "unravel_params": "network",
}

__all__ = list(_HOMES)


def __getattr__(name):
    # Public modules and names load when first named (``oj.sim.rollout``,
    # ``oj.train``), as scipy's do.
    if name in MODULES:
        return importlib.import_module(f"onn_jax.{name}")
    if name in _HOMES:
        value = getattr(importlib.import_module(f"onn_jax._src.{_HOMES[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'onn_jax' has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *MODULES, *_HOMES})
