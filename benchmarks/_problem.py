"""The training problem the swarm benchmarks share: the biped network on steady
cycles of the built-in gait, as :func:`onn_jax.train` compiles it."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import onn_jax as oj
from onn_jax import training as tr
from onn_jax.gaits import nao_walk, steady_cycles


class GaitProblem(NamedTuple):
    """The arrays of ``train``'s loop: ``t (T,)``, ``y (T, J)`` float32, the search
    box, which joints have an incoming edge ``(J,)`` and the all-stage mask."""

    spec: oj.NetworkSpec
    t: jax.Array
    y: jax.Array
    bounds: tr.Bounds
    has_edge: jax.Array
    mask: jax.Array

    def init(self, config, size, key):
        """A swarm of ``size`` particles a joint, drawn and scored."""
        return tr._init_swarms(
            self.spec,
            tr._compiled_part(config),
            size,
            key,
            self.bounds,
            self.t,
            self.y,
            self.mask,
            self.has_edge,
        )

    def chunk(self, config, length, key, states, hp=None):
        """``length`` generations of ``train``'s compiled loop (``hp`` as there)."""
        return tr._run_chunk(
            self.spec,
            tr._compiled_part(config),
            length,
            key,
            states,
            tr._loop_hyperparams(config, hp),
            self.bounds,
            self.t,
            self.y,
            self.mask,
            self.has_edge,
        )


def gait_problem(cycles: int) -> GaitProblem:
    """``cycles`` steady cycles of the built-in gait (100 steps a cycle)."""
    gait = nao_walk(num_cycles=cycles + 2)  # steady cycles between the transients
    t, y = (np.asarray(a, np.float64) for a in steady_cycles(gait, cycles))
    spec = oj.NetworkSpec.biped()
    bands = tr.frequency_bands(spec, tr.TrainConfig(), t, y, gait.period)
    return GaitProblem(
        spec,
        jnp.asarray(t, jnp.float32),
        jnp.asarray(y, jnp.float32),
        tr.joint_bounds(spec, y, bands),
        jnp.asarray(np.asarray(spec.incoming_edge()) >= 0, jnp.float32),
        jnp.asarray(tr._stage_mask(spec, "all")),
    )
