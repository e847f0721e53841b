"""A fused Pallas kernel for the simulated swarm fitness (Eq. 1-3, 5, 7 and the RMSE).

``lax.scan`` over the network's Euler steps reads and writes the whole swarm state in
memory at every step; on a GPU that caps it near the memory-bound plateau of the naive
scan (about 6e10 neuron-steps/s on an H100). This kernel keeps a block of particles'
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
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import Array

from onn_jax import network
from onn_jax.fitness import check_teaching_signal
from onn_jax.network import NetworkSpec, ONNParams, check_params
from onn_jax.neuron import o_function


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
            total = bias[j]
            for q in range(n):
                i = j * n + q
                total = total + w[i] * o_function(a[i], v1[i] * t + th[i] + e[i])
            err = jnp.clip(total, -spec.M1, spec.M1) - y_ref[k, j]
            new_sse.append(sse[j] + err * err)
        a_next, b_next, e_next = [], [], []
        for i in range(m):
            a_next.append(a[i] + spec.T1 * (1.0 - a[i] * a[i]) * a[i] * dt)
            b_next.append(b[i] + spec.T2 * (v1[i] * v1[i] - b[i] * b[i]) * b[i] * dt)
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


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _fused_jit(spec, num_steps, block, interpret, params, y_teach):
    from jax.experimental import pallas as pl

    jn, n = spec.num_joints, spec.neurons_per_joint
    m = jn * n
    size = params.w.shape[0]
    padded = -(-size // block) * block
    # Pad the swarm with copies of its first particle (finite, discarded after).
    params = jax.tree.map(
        lambda x: jnp.concatenate([x, jnp.repeat(x[:1], padded - size, axis=0)]), params
    )
    theta0 = jax.vmap(functools.partial(network.phase_offsets, spec))(params)
    leader, _ = spec.coupling_tables()
    v1 = params.v1.reshape(padded, m)
    rho = network._safe_ratio(v1, v1[:, leader])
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
    kwargs = {}
    if not interpret:
        from jax.experimental.pallas import triton as plt

        kwargs["compiler_params"] = plt.CompilerParams(num_warps=4, num_stages=1)
    sse = pl.pallas_call(
        functools.partial(_kernel, spec, num_steps),
        out_shape=tuple(
            jax.ShapeDtypeStruct((padded,), jnp.float32) for _ in range(jn)
        ),
        grid=(padded // block,),
        in_specs=[vec] * len(columns) + [pl.BlockSpec((rows, cols), lambda i: (0, 0))],
        out_specs=tuple(vec for _ in range(jn)),
        interpret=interpret,
        **kwargs,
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
        interpret = jax.default_backend() != "gpu"
    flat = jax.tree.map(
        lambda x: jnp.asarray(x, jnp.float32).reshape((-1,) + x.shape[len(batch) :]),
        params,
    )
    out = _fused_jit(
        spec, int(y_teach.shape[0]), int(block), bool(interpret), flat, y_teach
    )
    return out.reshape(batch + (spec.num_joints,))
