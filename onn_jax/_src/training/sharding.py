"""The swarms' particle axis split over devices (``jax.sharding``).

A 1-D ``Mesh`` named ``"p"`` over the local devices and a ``NamedSharding`` of axis 1
of every ``(J, S, ...)`` field; jit propagates it, and each global best is a reduction
across the shards, so a sharded run equals the unsharded one.
"""

from __future__ import annotations

import jax
import numpy as np

from onn_jax._src.pso import SwarmState


def to_host(x) -> np.ndarray:
    """A replicated (or local) array on the host, also when it spans processes."""
    if getattr(x, "is_fully_addressable", True):
        return np.asarray(x)
    return np.asarray(x.addressable_shards[0].data)


def to_host_many(xs: tuple) -> tuple:
    """:func:`to_host` of each of ``xs``, in one transfer where all are local."""
    if all(getattr(x, "is_fully_addressable", True) for x in xs):
        return tuple(np.asarray(x) for x in jax.device_get(xs))
    return tuple(to_host(x) for x in xs)


def shard_swarms(states: SwarmState, devices=None) -> SwarmState:
    """Place the particle axis (axis 1 of ``(J, S, ...)`` fields) across ``devices``."""
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    devices = jax.devices() if devices is None else devices
    size = states.position.shape[1]
    if size % len(devices):
        raise ValueError(
            f"num_particles = {size} must be a multiple of the {len(devices)} devices "
            "to shard the swarm"
        )
    mesh = Mesh(np.asarray(devices), ("p",))

    def place(x, spec):
        sharding = NamedSharding(mesh, spec)
        if jax.process_count() == 1:
            return jax.device_put(x, sharding)
        # Several processes: every one holds the same full array (same key, same
        # data), and each contributes the shards of its own devices.
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda i: host[i])

    particle = {"position", "velocity", "pbest", "pbest_fitness"}
    return SwarmState(
        **{
            name: place(value, P(None, "p") if name in particle else P())
            for name, value in states._asdict().items()
        }
    )
