"""Which implementation runs where: the one place the JAX backend is read.

XLA's CPU backend vectorises a long minor axis, so the closed-form fitness lays time
minor there and the particles minor elsewhere (:func:`particles_minor`); the Pallas
kernels of :mod:`fused` run compiled only on a GPU, and elsewhere Pallas would
interpret them, far slower than the XLA paths (:func:`kernels_compiled`). Results
record what ran them: :func:`library_versions`.
"""

from __future__ import annotations

import importlib.metadata

import jax


def name() -> str:
    """The default backend: ``"cpu"``, ``"gpu"`` or ``"tpu"``."""
    return jax.default_backend()


def particles_minor() -> bool:
    """Lay a swarm's fitness out ``(T, J, S)``, the particles on the minor axis."""
    return name() != "cpu"


def kernels_compiled() -> bool:
    """The Pallas kernels compile for this backend (a GPU); elsewhere they interpret."""
    return name() == "gpu"


# The libraries a result depends on, as recorded beside it.
# warp-lang: MJX's Warp implementation, where the extra is installed.
LIBRARIES = ("jax", "jaxlib", "numpy", "optax", "mujoco", "mujoco-mjx", "warp-lang")


def library_versions() -> dict:
    """The installed version of each of :data:`LIBRARIES` (None: not installed)."""
    out = {}
    for lib in LIBRARIES:
        try:
            out[lib] = importlib.metadata.version(lib)
        except importlib.metadata.PackageNotFoundError:
            out[lib] = None
    return out
