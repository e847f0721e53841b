"""The gait family: a low-dimensional slice of the control box in which every
point is one rhythm, searched before the whole box.

A point of the family is

    z = [f, phi, a_0 .. a_{n-1}, psi_0 .. psi_{n-1}, b_0 .. b_{J-1}, r_0 .. r_{S-1}]

and its controller (:func:`family_theta`) has, for every joint ``j`` and neuron
``k``, the amplitude ``w_jk = a_k``, the frequency ``v1_jk = min((k + 1) f, v1_max)``
(neuron ``k`` the ``k + 1``-th harmonic of one fundamental), the phase ``v2_jk =
psi_k``, the bias ``b_j`` (the posture), joint shifts a wave travelling along the
joints' order, ``d_ij = wrap(-phi (j - i))`` on every coupling edge ``(i, j)``, no
sensor gains into the neurons and each sensor's set-point reflex the same for every
joint, ``K_q[s, j] = r_s``; a get-up mode, where the box holds one, shut (no law, the
gate's bias at its lowest). So every joint follows one periodic waveform, shifted;
the shift, the waveform, the posture and the steering are the ``2 + 2 n + J + S``
coordinates searched. A uniform point of the whole box is ``J n`` unrelated
frequencies and feedback at random gains, nearly never a gait; the family holds
every travelling or alternating wave, and standing still (``a = 0``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from onn_jax._src.network import NetworkSpec, unravel_params
from onn_jax._src.pso import Bounds
from onn_jax._src.sim.learn import pack, unpack


def harmonics(spec: NetworkSpec, f, v1_max) -> jax.Array:
    """``v1 (N, J, n)``: neuron ``k`` of every joint at ``min((k + 1) f, v1_max)``,
    for fundamentals ``f (N,)``."""
    n = spec.neurons_per_joint
    v1 = jnp.minimum(f[:, None, None] * jnp.arange(1, n + 1), v1_max)
    return jnp.broadcast_to(v1, (f.shape[0], spec.num_joints, n))


def travelling_wave(spec: NetworkSpec, phi) -> jax.Array:
    """The joint shifts ``d (N, E)`` of a wave along the joints' order, ``d_ij =
    wrap(-phi (j - i))`` on every coupling edge ``(i, j)``, for lags ``phi (N,)``."""
    edges = jnp.asarray(spec.inter_edges, jnp.float32).reshape(-1, 2)
    lag = edges[:, 1] - edges[:, 0]
    return jnp.mod(-phi[:, None] * lag + math.pi, 2 * math.pi) - math.pi


def family_size(spec: NetworkSpec, num_sensors: int) -> int:
    """The family's coordinates: ``2 + 2 n + J + S``."""
    return 2 + 2 * spec.neurons_per_joint + spec.num_joints + num_sensors


def family_box(spec: NetworkSpec, num_sensors: int, bounds: Bounds) -> Bounds:
    """The family's box within ``bounds`` (the whole box, :func:`control_box` of
    ``num_sensors``): ``f`` in its frequency band, ``phi`` and ``psi`` in ``[-pi,
    pi]``, ``a`` in the amplitudes' range, ``b`` in the biases' and ``r`` in the
    reflex's."""
    p, n, j = spec.num_params, spec.neurons_per_joint, spec.num_joints
    net = unravel_params(spec, jnp.stack([bounds.lower[:p], bounds.upper[:p]]))
    k = num_sensors * j
    reflex = bounds.upper[p + 2 * k : p + 3 * k]  # one half-width for all
    half = jnp.max(reflex) if k else jnp.zeros(())

    def side(i, sign):
        return jnp.concatenate([
            jnp.stack([net.v1[i, 0, 0], sign * math.pi]),
            jnp.full(n, net.w[i, 0, 0]), jnp.full(n, sign * math.pi),
            jnp.full(j, net.bias[i, 0]), jnp.full(num_sensors, sign * half),
        ])  # fmt: skip

    return Bounds.box(side(0, -1.0), side(1, 1.0))


def family_theta(
    spec: NetworkSpec, num_sensors: int, bounds: Bounds, z: jax.Array
) -> jax.Array:
    """The whole box's ``theta (N, D)`` of family points ``z (N, F)``
    (module docstring), clipped into ``bounds``."""
    num = z.shape[0]
    j, n = spec.num_joints, spec.neurons_per_joint
    lo, hi = bounds.lower, bounds.upper
    centre = jnp.broadcast_to((lo + hi) / 2, (num,) + lo.shape)
    net, gains = unpack(spec, centre, num_sensors)
    v1_max = unravel_params(spec, hi[: spec.num_params]).v1[0, 0]
    a, psi = z[:, 2 : 2 + n], z[:, 2 + n : 2 + 2 * n]
    b, r = z[:, 2 + 2 * n : 2 + 2 * n + j], z[:, 2 + 2 * n + j :]
    net = net._replace(
        w=jnp.broadcast_to(a[:, None], (num, j, n)),
        v1=harmonics(spec, z[:, 0], v1_max),
        v2=jnp.broadcast_to(psi[:, None], (num, j, n)),
        bias=b,
        d=travelling_wave(spec, z[:, 1]),
    )
    setpoint = jnp.broadcast_to(r[:, :, None], gains.pa.shape[:-1])
    gains = gains._replace(setpoint=setpoint)
    if gains.has_mode:  # shut: the gate's bias at its lowest
        gains = gains._replace(gate_bias=jnp.broadcast_to(lo[-1], (num,)))
    theta = jax.vmap(lambda q, g: pack(q, g, reflex=True))(net, gains)
    return jnp.clip(theta, lo, hi)
