"""Fused Pallas kernels: the simulated swarm fitness (Eq. 1-3, 5, 7 and the RMSE) and
the exact per-joint natural gradient (Eq. 11, 15-16 and the Gauss-Newton solve).

``lax.scan`` over the network's Euler steps reads and writes the whole swarm state in
memory at every step; on a GPU that caps it near the memory-bound plateau of the naive
scan. This kernel keeps a block of particles'
states in registers for all ``T`` steps: each program of the grid owns ``block``
particles, holds every neuron's ``a, b, e`` as a ``(block,)`` vector, and loops over the
steps with ``lax.fori_loop``, so memory is touched only to read the parameters and the
teaching signal and to write one squared-error sum per joint. It computes, open loop
(no ``Pa, Pb, Pc`` inputs), exactly what :func:`onn_jax.fitness.simulate_fitness` does:

    y_jk   = clip(bias_j + sum_n w_jn O(a_jn, v1_jn t_k + theta_jn(0) + e_jn), +-M1)
    sse_j += (y_jk - y_teach,kj)^2                                   (before step k)
    a     <- a + T1 (1 - a^2) a dt                                    (Eq. 1)
    b     <- b + T2 (v1^2 - b^2) b dt                                 (Eq. 2)
    e     <- e + (b - v1) dt + kappa (rho e_leader - e) [follower]    (Eq. 3, Pdc)

with ``rho = v1 / v1_leader`` and ``rmse_j = sqrt(sse_j / T)``. The XLA scan stays the
reference and the fallback: the kernel is compared with it in the tests, run there in
Pallas's interpret mode on the CPU (which checks the kernel's logic, not its speed).
The GPU lowering is Triton's; every value in the kernel is a 1-D vector over the block,
and the teaching signal is read one scalar a joint and step.

The second kernel, :func:`joint_natural_gradient_fused`, does for training's exact
natural gradient what the first does for the fitness: per particle of one joint's
swarm, ``g_NG = (w J^T J / sigma^2 + lambda I)^-1 2 w J^T (y - g)`` with ``J`` the
closed-form Jacobian of Eq. 11 (Eq. 15-16 for ``dO/dc``), summed step by step in
registers instead of stored as ``(S, T, 3 N + 2)`` and multiplied, then solved
unrolled. Its reference is :func:`natural_gradient.joint_natural_gradient`
(``jax.jacfwd``), which the tests compare it with in float64.

Both kernels call the scalar primitives the XLA path calls (the Euler step
``neuron.amplitude_frequency_step``, ``o_function`` and ``o_function_and_dc``, Eq. 7's
``network.synapse``, the leader's ``network.clamped_frequency``): each equation is
written once.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import Array

from onn_jax._src import backend, network
from onn_jax._src.fitness import check_teaching_signal
from onn_jax._src.linalg import psd_solve_entries
from onn_jax._src.network import (
    NetworkSpec,
    ONNParams,
    check_params,
    clamped_frequency,
    synapse,
)
from onn_jax._src.neuron import (
    amplitude_frequency_step,
    o_function,
    o_function_and_dc,
)


def _kernel(spec: NetworkSpec, num_steps: int, *refs):
    jn, n = spec.num_joints, spec.neurons_per_joint
    m = jn * n
    w_refs, v1_refs = refs[:m], refs[m : 2 * m]
    th_refs, rho_refs = refs[2 * m : 3 * m], refs[3 * m : 4 * m]
    bias_refs, y_ref = refs[4 * m : 4 * m + jn], refs[4 * m + jn]
    out_refs = refs[4 * m + jn + 1 :]
    w = [r[...] for r in w_refs]
    v1 = [r[...] for r in v1_refs]
    th = [r[...] for r in th_refs]
    rho = [r[...] for r in rho_refs]
    bias = [r[...] for r in bias_refs]
    leader, follows = spec.coupling_tables()
    dt = spec.dt

    def body(k, carry):
        a, b, e, sse = carry
        t = k.astype(jnp.float32) * dt
        new_sse = []
        for j in range(jn):
            terms = [
                w[i] * o_function(a[i], v1[i] * t + th[i] + e[i])
                for i in range(j * n, (j + 1) * n)
            ]
            err = synapse(bias[j], terms, spec.M1) - y_ref[k, j]
            new_sse.append(sse[j] + err * err)
        a_next, b_next, e_next = [], [], []
        for i in range(m):
            a_i, b_i = amplitude_frequency_step(
                a[i], b[i], v1[i], dt=dt, T1=spec.T1, T2=spec.T2
            )
            a_next.append(a_i)
            b_next.append(b_i)
            step = e[i] + (b[i] - v1[i]) * dt
            if follows[i]:
                step = step + spec.kappa * (rho[i] * e[leader[i]] - e[i])
            e_next.append(step)
        return tuple(a_next), tuple(b_next), tuple(e_next), tuple(new_sse)

    ones = jnp.ones_like(w[0])
    zeros = jnp.zeros_like(w[0])
    carry = (
        tuple(ones for _ in range(m)),
        tuple(v1),
        tuple(zeros for _ in range(m)),
        tuple(zeros for _ in range(jn)),
    )
    *_, sse = jax.lax.fori_loop(0, num_steps, body, carry)
    for j in range(jn):
        out_refs[j][...] = sse[j]


def _next_pow2(x: int) -> int:
    return 1 << max(0, int(x - 1).bit_length())


def _pad_swarm(tree, padded: int):
    """Every leaf's leading (particle) axis padded to ``padded`` with copies of the
    first particle: finite values, discarded after the kernel."""
    return jax.tree.map(
        lambda x: jnp.concatenate([x, jnp.repeat(x[:1], padded - x.shape[0], axis=0)]),
        tree,
    )


def _triton_kwargs(interpret: bool) -> dict:
    """``pallas_call``'s compiler parameters: Triton's, unless interpreted."""
    if interpret:
        return {}
    from jax.experimental.pallas import triton as plt

    return {"compiler_params": plt.CompilerParams(num_warps=4, num_stages=1)}


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _fused_jit(spec, num_steps, block, interpret, params, y_teach):
    from jax.experimental import pallas as pl

    jn, n = spec.num_joints, spec.neurons_per_joint
    m = jn * n
    size = params.w.shape[0]
    padded = -(-size // block) * block
    params = _pad_swarm(params, padded)
    theta0 = jax.vmap(functools.partial(network.phase_offsets, spec))(params)
    leader, _ = spec.coupling_tables()
    v1 = params.v1.reshape(padded, m)
    rho = network.safe_ratio(v1, v1[:, leader])
    columns = (
        [params.w.reshape(padded, m)[:, i] for i in range(m)]
        + [v1[:, i] for i in range(m)]
        + [theta0.reshape(padded, m)[:, i] for i in range(m)]
        + [rho[:, i] for i in range(m)]
        + [params.bias[:, j] for j in range(jn)]
    )
    # Triton blocks have power-of-two sides: pad the teaching signal's table.
    rows, cols = _next_pow2(num_steps), _next_pow2(jn)
    table = jnp.zeros((rows, cols), jnp.float32).at[:num_steps, :jn].set(y_teach)
    vec = pl.BlockSpec((block,), lambda i: (i,))
    sse = pl.pallas_call(
        functools.partial(_kernel, spec, num_steps),
        out_shape=tuple(
            jax.ShapeDtypeStruct((padded,), jnp.float32) for _ in range(jn)
        ),
        grid=(padded // block,),
        in_specs=[vec] * len(columns) + [pl.BlockSpec((rows, cols), lambda i: (0, 0))],
        out_specs=tuple(vec for _ in range(jn)),
        interpret=interpret,
        **_triton_kwargs(interpret),
    )(*columns, table)
    return jnp.sqrt(jnp.stack(sse, axis=-1)[:size] / num_steps)


def simulate_fitness_fused(
    spec: NetworkSpec,
    params: ONNParams,
    y_teach: Array,
    *,
    block: int = 128,
    interpret: bool | None = None,
) -> Array:
    """Per-joint RMSE ``batch + (J,)`` of the open-loop simulated network against
    ``y_teach (T, J)``, from the fused Pallas kernel (module docstring).

    Equals :func:`onn_jax.fitness.simulate_fitness` without inputs, to float32
    rounding. ``block`` particles a program (a power of two; the swarm is padded to a
    multiple of it). ``interpret`` runs the kernel in Pallas's interpreter; None
    interprets everywhere but on a GPU. float32 only.
    """
    batch = check_params(spec, params)
    y_teach = check_teaching_signal(spec, y_teach).astype(jnp.float32)
    if block < 1 or block & (block - 1):
        raise ValueError(f"block must be a power of two, got {block}")
    if interpret is None:
        interpret = not backend.kernels_compiled()
    flat = jax.tree.map(
        lambda x: jnp.asarray(x, jnp.float32).reshape((-1,) + x.shape[len(batch) :]),
        params,
    )
    out = _fused_jit(
        spec, int(y_teach.shape[0]), int(block), bool(interpret), flat, y_teach
    )
    return out.reshape(batch + (spec.num_joints,))


# -- the closed-form output of one joint, for vectors of particles


def _ratios(v1):
    """``r_k = v1_k / v1_0`` for a joint's frequencies (a list of vectors) as
    ``network.safe_ratio`` forms it, with ``1 / v1_0`` and a 0/1 vector that is 0
    where the denominator is clamped (``|v1_0| < MIN_FREQ``, a constant there)."""
    den, small = clamped_frequency(v1[0])
    inv = 1.0 / den
    return [v * inv for v in v1], inv, jnp.where(small, 0.0, 1.0)


def _joint_terms(w, v1, theta0, bias, t):
    """One step of a joint's output, Eq. 11 before its clip (a = 1), for lists of
    vectors ``w, v1, theta0`` (one a neuron) and ``bias``: ``(total, [O_i], [w_i
    dO_i/dc])``, the last from Eq. 15-16."""
    total, o, q = bias, [], []
    for i in range(len(w)):
        o_i, dc_i = o_function_and_dc(1.0, v1[i] * t + theta0[i])
        o.append(o_i)
        q.append(w[i] * dc_i)  # w dO/dc
        total = total + w[i] * o_i
    return total, o, q


# -- the exact natural gradient of one joint, fused


def _ng_kernel(n, num_steps, m1, gram_scale, grad_scale, damping, *refs):
    d = 3 * n + 2
    z = [r[...] for r in refs[:d]]
    table, act_ref, out_refs = refs[d], refs[d + 1], refs[d + 2 :]
    act = [act_ref[i] for i in range(d)]
    w, v1, v2 = z[0 : 3 * n : 3], z[1 : 3 * n : 3], z[2 : 3 * n : 3]
    bias, shift = z[3 * n], z[3 * n + 1]
    # r_k = v1_k / v1_0 as network.safe_ratio forms it, and its derivatives: a
    # clamped denominator (|v1_0| < MIN_FREQ) is a constant, as jnp.where makes it.
    ratio, inv, live = _ratios(v1)
    theta0 = [v2[k] + ratio[k] * shift for k in range(n)]
    # d r_k / d v1_0 (for k = 0 the two terms cancel unless the ratio is clamped).
    dr0 = [(inv if k == 0 else 0.0) - v1[k] * inv * inv * live for k in range(n)]

    def body(k, carry):
        gram, grad = carry
        t, y = table[k, 0], table[k, 1]
        total, o, q = _joint_terms(w, v1, theta0, bias, t)
        gate = jnp.where((total > -m1) & (total < m1), 1.0, 0.0)  # d clip / d total
        jac = []
        for i in range(n):
            # c_i = v1_i t + v2_i + r_i D: v1_i moves t's term and r_i, v1_0 every r.
            dv1 = q[i] * (t + shift * inv) if i else q[0] * t
            if i == 0:
                dv1 = dv1 + shift * sum((q[m] * dr0[m] for m in range(n)), 0.0)
            jac += [o[i], dv1, q[i]]
        jac += [jnp.ones_like(total), sum((q[i] * ratio[i] for i in range(n)), 0.0)]
        jac = [gate * act[i] * jac[i] for i in range(d)]
        err = y - jnp.clip(total, -m1, m1)
        gram = tuple(
            gram[i * (i + 1) // 2 + j] + jac[i] * jac[j]
            for i in range(d)
            for j in range(i + 1)
        )
        grad = tuple(grad[i] + jac[i] * err for i in range(d))
        return gram, grad

    zeros = jnp.zeros_like(bias)
    init = (
        tuple(zeros for _ in range(d * (d + 1) // 2)),
        tuple(zeros for _ in range(d)),
    )
    gram, grad = jax.lax.fori_loop(0, num_steps, body, init)
    a = [[None] * d for _ in range(d)]
    for i in range(d):
        for j in range(i + 1):
            a[i][j] = gram_scale * gram[i * (i + 1) // 2 + j]
        # Inactive coordinates get a unit diagonal, as in joint_natural_gradient.
        a[i][i] = a[i][i] + damping * act[i] + (1.0 - act[i])
    step = psd_solve_entries(a, [grad_scale * g for g in grad])
    for i in range(d):
        out_refs[i][...] = step[i]


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3, 4, 5))
def _ng_jit(spec, sigma, damping, weight, block, interpret, z, y_j, t, active):
    from jax.experimental import pallas as pl

    n = spec.neurons_per_joint
    d = 3 * n + 2
    size, num_steps = z.shape[0], t.shape[0]
    padded = -(-size // block) * block
    z = _pad_swarm(z, padded)
    dtype = z.dtype
    rows = _next_pow2(num_steps)
    table = jnp.zeros((rows, 2), dtype).at[:num_steps].set(jnp.stack([t, y_j], 1))
    act = jnp.zeros(_next_pow2(d), dtype).at[:d].set(active)
    vec = pl.BlockSpec((block,), lambda i: (i,))
    kernel = functools.partial(
        _ng_kernel, n, num_steps, spec.M1, weight / sigma**2, 2.0 * weight, damping
    )
    step = pl.pallas_call(
        kernel,
        out_shape=tuple(jax.ShapeDtypeStruct((padded,), dtype) for _ in range(d)),
        grid=(padded // block,),
        in_specs=[vec] * d
        + [
            pl.BlockSpec((rows, 2), lambda i: (0, 0)),
            pl.BlockSpec((act.shape[0],), lambda i: (0,)),
        ],
        out_specs=tuple(vec for _ in range(d)),
        interpret=interpret,
        **_triton_kwargs(interpret),
    )(*[z[:, i] for i in range(d)], table, act)
    return jnp.stack(step, axis=-1)[:size]


def joint_natural_gradient_fused(
    spec: NetworkSpec,
    z: Array,
    y_j: Array,
    t: Array,
    sigma: float,
    damping: float,
    active: Array,
    weight: float = 1.0,
    *,
    block: int = 128,
    interpret: bool | None = None,
) -> Array:
    """:func:`natural_gradient.joint_natural_gradient` for a swarm ``z (S, 3 N
    + 2)`` of one joint, in one fused Pallas kernel: ``(S, 3 N + 2)``.

    The XLA path forms each particle's Jacobian ``J (T, 3 N + 2)`` with ``jax.jacfwd``
    and stores it, then ``J^T J``. Here each program of the grid owns ``block``
    particles and, over the steps with ``lax.fori_loop``, computes the joint's output
    (Eq. 11) and its derivatives in closed form,

        dg/dw_i = O_i,   dg/dv2_i = w_i O'_i,   dg/dbias = 1,
        dg/dD = sum_i w_i O'_i r_i,
        dg/dv1_i = w_i O'_i (t + D / v1_0) (i > 0),
        dg/dv1_0 = w_0 O'_0 t - D sum_{i>0} w_i O'_i v1_i / v1_0^2,

    with ``O_i = O(1, c_i)``, ``O'_i = dO/dc`` (Eq. 15-16), ``c_i = v1_i t + v2_i + r_i
    D`` and ``r_i = v1_i / v1_0``, all zero where the output clips at ``+-M1``; it
    accumulates ``J^T J`` (its lower triangle) and ``J^T (y - g)`` in registers, and
    solves ``(weight J^T J / sigma^2 + damping I) x = 2 weight J^T (y - g)`` unrolled
    (:func:`linalg.psd_solve_entries`). Nothing of size T leaves the
    kernel. ``y_j (T,)``, ``t (T,)``, ``active (3 N + 2,)`` as in
    ``joint_natural_gradient``; ``sigma``, ``damping`` and ``weight`` are static.
    ``block`` particles a program (a power of two); ``interpret`` as in
    :func:`simulate_fitness_fused`. It computes in float32, or in float64 where ``z``
    is float64 (with ``jax_enable_x64``): the tests run it so, interpreted, against
    the float64 reference.
    """
    d = 3 * spec.neurons_per_joint + 2
    dtype = jnp.float64 if jnp.asarray(z).dtype == jnp.float64 else jnp.float32
    z = jnp.asarray(z, dtype)
    if z.ndim != 2 or z.shape[1] != d:
        raise ValueError(f"z must have shape (S, {d}) (3 N + 2 = {d}), got {z.shape}")
    t = jnp.asarray(t, dtype)
    y_j = jnp.asarray(y_j, dtype)
    if t.ndim != 1 or y_j.shape != t.shape:
        raise ValueError(
            f"t and y_j must both have shape (T,), got {t.shape}, {y_j.shape}"
        )
    active = jnp.asarray(active, dtype)
    if active.shape != (d,):
        raise ValueError(f"active must have shape ({d},), got {active.shape}")
    if block < 1 or block & (block - 1):
        raise ValueError(f"block must be a power of two, got {block}")
    if not (sigma > 0 and damping >= 0 and weight > 0):
        raise ValueError(
            "need sigma > 0, damping >= 0 and weight > 0, got "
            f"{sigma}, {damping}, {weight}"
        )
    if interpret is None:
        interpret = not backend.kernels_compiled()
    return _ng_jit(
        spec, float(sigma), float(damping), float(weight), int(block), bool(interpret),
        z, y_j, t, active,
    )  # fmt: skip
