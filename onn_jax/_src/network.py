"""Networks of coupled O-neurons: spec, parameters, simulation and the closed form.

A network has ``J`` joints (outputs), each a one-dimensional network of ``N`` O-neurons
(Fig. 6) feeding a synaptic neuron with a limiter (Eq. 7):

    y_j = clip(sum_k w_jk O(a_jk, c_jk) + bias_j, -M1, M1)                    (Eq. 7)

Coupling (Fig. 4-8). Inside a joint, neuron 0 leads and other neurons may follow a
leader (``intra_edges``); between joints, the leader neuron of a follower joint follows
the leader neuron of its leader joint (``inter_edges``, Fig. 7-8), with a trained
difference ``d_ij``. A follower ``j`` of leader ``i`` receives (docs/network.md)

    Pdc_j = kappa (rho_ij c_i + delta_ij - c_j),   rho_ij = v1_j / v1_i     (coupling)

with ``delta_ij`` the phase relation of the unperturbed network, so ``Pdc`` vanishes on
the unperturbed trajectory and a perturbed follower returns to the learned relation at
the rate ``(1 - kappa)`` per step.

Phases of the unperturbed network. Neuron ``k`` of joint ``j`` runs at ``v1_jk`` with
phase ``theta_jk(t) = v1_jk t + v2_jk + (v1_jk / v1_j0) D_j``, where ``D_j`` is the
phase shift of the joint's fundamental: ``D_j = 0`` for a root joint and ``D_j = (v1_j0
/ v1_i0) D_i + d_ij`` along an inter-joint edge ``i -> j``. So ``d_ij`` delays the whole
joint ``j`` (all its harmonics, coherently) by ``d_ij`` radians of its fundamental
relative to joint ``i``: ``d = pi`` with equal per-joint parameters is a half-period
shift, the symmetric gait. The unperturbed output is Eq. 11 with Eq. 7's bias and
limiter (:func:`closed_form`):

    g_j(t) = clip(sum_k w_jk O(1, theta_jk(t)) + bias_j, -M1, M1)          (Eq. 11)

One joint's coordinates. Training searches joint by joint, over ``z_j = [w_j0, v1_j0,
v2_j0, ..., w_j,N-1, v1_j,N-1, v2_j,N-1, bias_j, D_j]`` (``3 N + 2``,
:class:`JointLayout`); :func:`joint_output` is Eq. 11 on that layout and
:func:`closed_form` on the whole network, both through :func:`unperturbed_output`, the
one place Eq. 11 is written.

Simulation (:mod:`dynamics`). :func:`simulate` integrates Eq. 1-3
(:mod:`onn_jax.neuron`) with ``lax.scan``. It carries the phase as its deviation ``e = c
- theta(t)`` from the unperturbed phase instead of ``c`` itself: the maths is Eq. 3
unchanged (``e' = e + (b - v1) dt + Pc + Pdc``, and the coupling becomes ``Pdc_j = kappa
(rho_ij e_i - e_j)``), but float32 keeps full precision on long runs where ``c`` reaches
hundreds of radians and ``rho c_i - c_j`` would cancel catastrophically. On an
unperturbed run ``e`` stays exactly zero, so ``simulate`` equals ``closed_form`` to
rounding.

Parameters (Eq. 12) per joint: ``[w, v1, v2]`` per neuron and the bias; one ``d`` per
inter-joint edge. Shapes: ``w, v1, v2: (..., J, N)``, ``bias: (..., J)``, ``d: (...,
E)``; leading dimensions are a batch (a swarm) and are vmapped over.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from onn_jax._src.neuron import o_function
from onn_jax._src.spec import BIPED_JOINTS, MIN_FREQ, NetworkSpec

__all__ = [
    "BIPED_JOINTS",
    "MIN_FREQ",
    "NetworkSpec",
]  # re-exported from spec


class ONNParams(NamedTuple):
    """Trainable parameters (Eq. 12 plus bias and ``d``); leading dims are a batch.

    ``w, v1, v2: (..., J, N)``, ``bias: (..., J)``, ``d: (..., E)``.
    """

    w: Array
    v1: Array
    v2: Array
    bias: Array
    d: Array


class NeuronInputs(NamedTuple):
    """Sensory inputs ``Pa, Pb, Pc`` of Eq. 1-3, each ``(J, N)`` a step or ``None`` (0).

    For :func:`simulate` each given field is a time series ``(num_steps, J, N)``, shared
    by the batch, or ``batch + (num_steps, J, N)``.
    """

    pa: ArrayLike | None = None
    pb: ArrayLike | None = None
    pc: ArrayLike | None = None


class NetworkState(NamedTuple):
    """State of an unbatched network: per neuron ``(J, N)`` amplitude ``a``, frequency
    ``b`` and phase deviation ``e = c - theta(t)``; ``step`` the integer time index."""

    a: Array
    b: Array
    e: Array
    step: Array


# -- validation
# -------------------------------------------------------------------------------


def is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def check_params(spec: NetworkSpec, params: ONNParams) -> tuple[int, ...]:
    """Validate ``params`` against ``spec`` before tracing; return the batch shape.

    Raises ValueError naming the field for a wrong shape or dtype and, when the values
    are concrete (not traced), for NaN/inf or ``|v1| > spec.v1_max``.
    """
    if not isinstance(spec, NetworkSpec):
        raise TypeError(f"spec must be a NetworkSpec, got {type(spec).__name__}")
    if not isinstance(params, ONNParams):
        raise TypeError(f"params must be an ONNParams, got {type(params).__name__}")
    jn, n, ne = spec.num_joints, spec.neurons_per_joint, spec.num_edges
    w_shape = jnp.shape(params.w)
    if len(w_shape) < 2:
        raise ValueError(f"params.w must have shape (..., {jn}, {n}), got {w_shape}")
    batch = tuple(w_shape[:-2])
    expected = {
        "w": batch + (jn, n),
        "v1": batch + (jn, n),
        "v2": batch + (jn, n),
        "bias": batch + (jn,),
        "d": batch + (ne,),
    }
    for name, shape in expected.items():
        value = getattr(params, name)
        if tuple(jnp.shape(value)) != shape:
            raise ValueError(
                f"params.{name} must have shape {shape} (batch {batch}, J={jn}, N={n}, "
                f"E={ne}), got {tuple(jnp.shape(value))}"
            )
        if not jnp.issubdtype(jnp.result_type(value), jnp.floating):
            raise ValueError(f"params.{name} must be floating point, got {value.dtype}")
    for name in ONNParams._fields:
        value = getattr(params, name)
        if is_concrete(value) and not np.all(np.isfinite(np.asarray(value))):
            raise ValueError(f"params.{name} contains NaN or inf")
    if is_concrete(params.v1) and np.size(params.v1):
        top = float(np.max(np.abs(np.asarray(params.v1))))
        if top > spec.v1_max:
            raise ValueError(
                f"params.v1 has |v1| = {top:g} > spec.v1_max = {spec.v1_max:g}, "
                "where the "
                "Euler step of Eq. 2 is not guaranteed stable"
            )
    return batch


def check_teaching_signal(spec: NetworkSpec, y_teach) -> Array:
    """``y_teach`` as an array, or a ValueError naming the expected ``(T, J)``."""
    y_teach = jnp.asarray(y_teach)
    if y_teach.ndim != 2 or y_teach.shape[1] != spec.num_joints:
        raise ValueError(
            f"y_teach must have shape (T, {spec.num_joints}), got {y_teach.shape}"
        )
    return y_teach


# -- parameters
# ---------------------------------------------------------------------------------


def init_params(
    key: Array,
    spec: NetworkSpec,
    batch_shape: Sequence[int] = (),
    *,
    w_range: tuple[float, float] = (-1.0, 1.0),
    v1_range: tuple[float, float] = (1.0, 10.0),
    v2_range: tuple[float, float] = (-math.pi, math.pi),
    bias_range: tuple[float, float] = (-0.5, 0.5),
    d_range: tuple[float, float] = (-math.pi, math.pi),
    dtype=jnp.float32,
) -> ONNParams:
    """Draw parameters uniformly in the given ranges, with leading ``batch_shape``.

    Args:
      key: PRNG key (consumed; split it yourself to reuse).
      spec: the network.
      batch_shape: leading shape, e.g. ``(num_particles,)`` for a swarm.
      *_range: ``(low, high)`` of each field; ``v1_range`` must lie within
        ``[-spec.v1_max, spec.v1_max]``.

    Returns:
      ``ONNParams`` with ``w, v1, v2: batch + (J, N)``, ``bias: batch + (J,)``,
      ``d: batch + (E,)``.
    """
    batch = tuple(batch_shape)
    if not all(isinstance(s, (int, np.integer)) and s >= 0 for s in batch):
        raise ValueError(
            f"batch_shape must be a tuple of non-negative integers, got {batch_shape!r}"
        )
    batch = tuple(int(s) for s in batch)
    ranges = dict(w=w_range, v1=v1_range, v2=v2_range, bias=bias_range, d=d_range)
    for name, (lo, hi) in ranges.items():
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(
                f"{name}_range must be finite with low <= high, got {(lo, hi)}"
            )
    if max(abs(v1_range[0]), abs(v1_range[1])) > spec.v1_max:
        raise ValueError(f"v1_range {v1_range} exceeds spec.v1_max = {spec.v1_max}")
    jn, n = spec.num_joints, spec.neurons_per_joint
    shapes = dict(w=(jn, n), v1=(jn, n), v2=(jn, n), bias=(jn,), d=(spec.num_edges,))
    keys = jax.random.split(key, len(shapes))
    fields = {
        name: jax.random.uniform(
            k,
            batch + shapes[name],
            dtype,
            minval=ranges[name][0],
            maxval=ranges[name][1],
        )
        for k, name in zip(keys, shapes, strict=True)
    }
    return ONNParams(**fields)


def ravel_params(params: ONNParams) -> Array:
    """Flatten to ``batch + (P,)`` with ``P = J (3 N + 1) + E = spec.num_params``.

    Layout, joint by joint as in Eq. 12: ``[w_j0, v1_j0, v2_j0, w_j1, ..., bias_j]``,
    then the ``E`` values of ``d``. Each joint's block is contiguous, which keeps the
    open-loop Fisher matrix block-diagonal apart from ``d``.
    """
    w, v1, v2, bias, d = (jnp.asarray(x) for x in params)
    batch = w.shape[:-2]
    neurons = jnp.stack([w, v1, v2], axis=-1).reshape(batch + (w.shape[-2], -1))
    joints = jnp.concatenate([neurons, bias[..., None]], axis=-1)
    return jnp.concatenate([joints.reshape(batch + (-1,)), d], axis=-1)


def unravel_params(spec: NetworkSpec, flat: ArrayLike) -> ONNParams:
    """Inverse of :func:`ravel_params`: ``batch + (P,)`` to ``ONNParams``."""
    flat = jnp.asarray(flat)
    if flat.ndim < 1 or flat.shape[-1] != spec.num_params:
        raise ValueError(
            f"flat must have shape (..., {spec.num_params}) for this spec, "
            f"got {flat.shape}"
        )
    jn, n, ne = spec.num_joints, spec.neurons_per_joint, spec.num_edges
    batch = flat.shape[:-1]
    joints = flat[..., : jn * (3 * n + 1)].reshape(batch + (jn, 3 * n + 1))
    neurons = joints[..., : 3 * n].reshape(batch + (jn, n, 3))
    return ONNParams(
        w=neurons[..., 0],
        v1=neurons[..., 1],
        v2=neurons[..., 2],
        bias=joints[..., 3 * n],
        d=flat[..., jn * (3 * n + 1) :].reshape(batch + (ne,)),
    )


# -- Eq. 11
# --------------------------------------------------------------------------------------


def clamped_frequency(den: Array) -> tuple[Array, Array]:
    """``(den', clamped)``: ``den`` with ``|den|`` raised to :data:`MIN_FREQ` where it
    is smaller (sign kept), and where that happened (bool). A leader's frequency
    divides its followers' (:func:`safe_ratio`); the clamp keeps the ratio finite."""
    clamped = jnp.abs(den) < MIN_FREQ
    tiny = jnp.where(den < 0, -MIN_FREQ, MIN_FREQ).astype(den.dtype)
    return jnp.where(clamped, tiny, den), clamped


def safe_ratio(num: Array, den: Array) -> Array:
    """``num / den`` with ``|den|`` at least :data:`MIN_FREQ` (sign kept)."""
    return num / clamped_frequency(den)[0]


def joint_shifts(spec: NetworkSpec, params: ONNParams) -> Array:
    """Each joint's phase shift ``D_j`` ``(J,)``: 0 at a root, ``(v1_j0 / v1_i0) D_i +
    d_ij`` along an inter-joint edge ``i -> j``. Unbatched."""
    shift = [None] * spec.num_joints  # None: a root joint, D_j = 0
    for e, i, j in spec.joint_order():
        inherited = 0.0
        if shift[i] is not None:
            inherited = safe_ratio(params.v1[j, 0], params.v1[i, 0]) * shift[i]
        shift[j] = inherited + params.d[e]
    zero = jnp.zeros((), params.v2.dtype)
    return jnp.stack([zero if s is None else s for s in shift])


def phase_at_zero(v1: Array, v2: Array, v1_leader: Array, shift: Array) -> Array:
    """``theta(0) = v2 + (v1 / v1_0) D``: a neuron's unperturbed phase at ``t = 0``,
    elementwise, with ``v1_0`` its joint's leader frequency and ``D`` the joint's
    shift."""
    return v2 + safe_ratio(v1, v1_leader) * shift


def phase_offsets(spec: NetworkSpec, params: ONNParams) -> Array:
    """Unperturbed phase at ``t = 0`` of every neuron, ``theta_jk(0)``: ``(J, N)``.

    ``v2_jk + (v1_jk / v1_j0) D_j`` with ``D_j`` accumulated along inter-joint edges
    (:func:`joint_shifts`, module docstring). Unbatched.
    """
    shifts = joint_shifts(spec, params)[:, None]
    return phase_at_zero(params.v1, params.v2, params.v1[:, :1], shifts)


def unperturbed_output(neurons, bias, shift, t, m1: float) -> Array:
    """Eq. 11, ``clip(bias + sum_k w_k O(1, v1_k t + theta_k(0)), -M1, M1)``.

    ``neurons`` is a sequence of the ``N`` triples ``(w_k, v1_k, v2_k)``, neuron 0
    the leader; they, ``bias``, the shift ``D`` and the times ``t`` broadcast together,
    and the result has their broadcast shape. The layout (time minor on the CPU,
    particles minor on a GPU) is the caller's, by the shapes it passes.
    """
    v1_leader = neurons[0][1]
    terms = [
        w * o_function(1.0, v1 * t + phase_at_zero(v1, v2, v1_leader, shift))
        for w, v1, v2 in neurons
    ]
    return synapse(bias, terms, m1)


def synapse(bias, terms, m1: float) -> Array:
    """Eq. 7: ``clip(bias + sum_k terms_k, -M1, M1)``, the joint's limiter of its
    neurons' weighted outputs ``terms_k = w_k O_k`` (a sequence; any broadcasting
    shapes, or a kernel's scalars). Every output of the library goes through it."""
    # A Python sum over the static N neurons: XLA's CPU backend runs a reduction over a
    # minor axis of size 3 much slower than these fused elementwise adds.
    total = bias
    for term in terms:
        total = total + term
    return jnp.clip(total, -m1, m1)


class JointLayout(NamedTuple):
    """Where one joint's coordinates sit in its particle ``z_j`` ``(3 N + 2,)``:
    ``w_k, v1_k, v2_k`` at ``3 k, 3 k + 1, 3 k + 2``, the bias at ``3 N``, the shift
    ``D`` (the ``d`` of the edge into the joint) at ``3 N + 1``."""

    neurons: int

    @property
    def bias(self) -> int:
        return 3 * self.neurons

    @property
    def d(self) -> int:
        return 3 * self.neurons + 1

    @property
    def size(self) -> int:
        return 3 * self.neurons + 2


def joint_layout(spec: NetworkSpec) -> JointLayout:
    """The :class:`JointLayout` of ``spec``'s joints."""
    return JointLayout(spec.neurons_per_joint)


def joint_output(spec: NetworkSpec, z: Array, t: Array, shift=None) -> Array:
    """Eq. 11 of one joint from its coordinates ``z (..., 3 N + 2)`` (or ``3 N + 1``,
    without ``D``) at times ``t``, which broadcast against ``z``'s batch shape ``...``.

    ``shift`` is ``D`` (default: ``z``'s last coordinate; 0 without one).
    """
    lay = joint_layout(spec)
    if shift is None:
        shift = z[..., lay.d] if z.shape[-1] == lay.size else 0.0
    neurons = [
        (z[..., 3 * k], z[..., 3 * k + 1], z[..., 3 * k + 2])
        for k in range(lay.neurons)
    ]
    return unperturbed_output(neurons, z[..., lay.bias], shift, t, spec.M1)


def closed_form_time_minor(spec: NetworkSpec, params: ONNParams, t: Array) -> Array:
    """Eq. 11 of one (unbatched) network with time as the minor axis: ``(J, T)``."""
    # Time minor: XLA's CPU backend vectorises the long T axis, where the (T, J, N)
    # layout leaves lanes of 6 and 3.
    neurons = [
        (params.w[:, k, None], params.v1[:, k, None], params.v2[:, k, None])
        for k in range(spec.neurons_per_joint)
    ]
    shifts = joint_shifts(spec, params)[:, None]
    return unperturbed_output(neurons, params.bias[:, None], shifts, t, spec.M1)


def closed_form_unbatched(spec: NetworkSpec, params: ONNParams, t: Array) -> Array:
    """Eq. 11 of one (unbatched) network, time major: ``(T, J)``."""
    neurons = [
        (params.w[:, k], params.v1[:, k], params.v2[:, k])
        for k in range(spec.neurons_per_joint)
    ]
    shifts = joint_shifts(spec, params)
    return unperturbed_output(neurons, params.bias, shifts, t[:, None], spec.M1)


def batched(fn, num_batch_dims: int, in_axes):
    """``fn`` vmapped ``num_batch_dims`` times over leading axes (``in_axes``)."""
    for _ in range(num_batch_dims):
        fn = jax.vmap(fn, in_axes=in_axes)
    return fn


_closed_form_jit = jax.jit(
    lambda spec, params, t: batched(
        functools.partial(closed_form_unbatched, spec), params.w.ndim - 2, (0, None)
    )(params, t),
    static_argnums=0,
)


def closed_form(spec: NetworkSpec, params: ONNParams, t: ArrayLike) -> Array:
    """Eq. 11 with Eq. 7's bias and limiter: the unperturbed outputs at times ``t``.

    ``g_j(t) = clip(sum_k w_jk O(1, theta_jk(t)) + bias_j, -M1, M1)`` with
    ``theta_jk(t) = v1_jk t + theta_jk(0)`` (:func:`phase_offsets`).

    Args:
      spec: the network (static).
      params: ``ONNParams`` with any batch shape (vmapped).
      t: times ``(T,)`` in seconds.

    Returns:
      ``batch + (T, J)``.
    """
    check_params(spec, params)
    t = jnp.asarray(t)
    if t.ndim != 1:
        raise ValueError(f"t must have shape (T,), got {t.shape}")
    if is_concrete(t) and not np.all(np.isfinite(np.asarray(t))):
        raise ValueError("t contains NaN or inf")
    params = ONNParams(*(jnp.asarray(x) for x in params))
    t = t.astype(jnp.result_type(params.v1))
    return _closed_form_jit(spec, params, t)


def joints_to_flat(spec: NetworkSpec, z: Array) -> Array:
    """The one map between the two parameter layouts: every joint's coordinates ``z
    (J, 3 N + 2)`` (:class:`JointLayout`, the swarms' and the per-joint natural
    gradient's) to the flat vector ``(P,)`` of :func:`ravel_params`. Each edge's ``d``
    is the ``D`` of the joint it leads into; a joint without an incoming edge has an
    inert ``D``, which the flat vector has no room for. Linear: it maps a direction
    in joint coordinates to the flat one as it maps a point."""
    z = jnp.asarray(z)
    b = 3 * spec.neurons_per_joint + 1
    edge_of = spec.incoming_edge()
    rows = np.asarray([edge_of.index(e) for e in range(spec.num_edges)], np.int32)
    return jnp.concatenate([z[:, :b].reshape(-1), z[rows, b]])


def flat_to_joints(spec: NetworkSpec, theta: Array) -> Array:
    """Inverse of :func:`joints_to_flat` on its image: ``(P,)`` to ``(J, 3 N + 2)``,
    with ``D = 0`` at a joint without an incoming edge."""
    theta = jnp.asarray(theta)
    jn, b, ne = spec.num_joints, 3 * spec.neurons_per_joint + 1, spec.num_edges
    edge_of = np.asarray(spec.incoming_edge())
    d_full = jnp.concatenate([theta[jn * b :], jnp.zeros(1, theta.dtype)])
    shifts = d_full[np.where(edge_of >= 0, edge_of, ne)]
    return jnp.concatenate([theta[: jn * b].reshape(jn, b), shifts[:, None]], axis=1)


def joints_to_params(spec: NetworkSpec, z: Array) -> ONNParams:
    """Network parameters from every joint's coordinates ``z (J, 3 N + 2)``
    (:func:`joints_to_flat`, then :func:`unravel_params`)."""
    return unravel_params(spec, joints_to_flat(spec, z))
