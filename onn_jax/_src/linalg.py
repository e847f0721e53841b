"""Float32 linear algebra of the natural gradient: a pivot-dropping Cholesky solve.

``psd_solve`` solves ``A x = b`` for a symmetric positive semi-definite ``A`` by

    A = L L^T,   L y = b,   L^T x = y,

dropping a column whose pivot falls below ``eps max diag A`` (dependent on the earlier
ones), so a singular Fisher matrix gives an exact basic solution and no NaN. Every
product is asked for in full float32 (``precision=HIGHEST``): a recent NVIDIA GPU
would otherwise run float32 dot products on TF32 tensor cores, 10 bits of mantissa,
which a near-singular Gauss-Newton matrix does not survive.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import Array

# Every product of a Fisher matrix, a gradient or a solve in full float32 (module
# docstring); on the CPU this is the default anyway.
matmul = functools.partial(jnp.matmul, precision=jax.lax.Precision.HIGHEST)


def _cholesky(matrix: Array) -> tuple[Array, Array]:
    """Lower Cholesky factor of a PSD ``(d, d)`` matrix, dropping dependent columns.

    Column j of ``L`` is ``v / sqrt(v_j)`` with ``v = A[:, j] - L L[j]^T`` (the
    columns of ``L`` from j on are still zero, so the whole product is the partial
    sum). A pivot ``v_j <= tol`` (``tol = eps max diag A``) marks column j as
    linearly dependent on the earlier ones: it stays zero and ``keep[j]`` is False.
    """
    d = matrix.shape[-1]
    eps = jnp.finfo(matrix.dtype).eps
    # Rounding leaves an exactly dependent column a pivot of about eps max diag. A
    # larger cutoff also drops weakly determined but real directions, and the fits
    # got worse.
    tol = eps * jnp.max(jnp.abs(jnp.diagonal(matrix)))
    rows = jnp.arange(d)

    def column(j, carry):
        low, keep = carry
        v = matrix[:, j] - matmul(low, low[j])
        pivot = v[j]
        ok = pivot > tol
        col = jnp.where((rows >= j) & ok, v / jnp.sqrt(jnp.where(ok, pivot, 1.0)), 0)
        return low.at[:, j].set(col), keep.at[j].set(ok)

    init = (jnp.zeros_like(matrix), jnp.zeros(d, bool))
    return jax.lax.fori_loop(0, d, column, init)


def _solve_triangular_pair(low: Array, keep: Array, rhs: Array) -> Array:
    """``x`` with ``L L^T x = rhs`` on the kept coordinates and 0 on the dropped."""
    d = low.shape[-1]
    diag = jnp.where(keep, jnp.diagonal(low), 1.0)

    def forward(j, y):
        value = (rhs[j] - matmul(low[j], y)) / diag[j]
        return y.at[j].set(jnp.where(keep[j], value, 0))

    def backward(i, x):
        j = d - 1 - i
        value = (y[j] - matmul(low[:, j], x)) / diag[j]
        return x.at[j].set(jnp.where(keep[j], value, 0))

    y = jax.lax.fori_loop(0, d, forward, jnp.zeros_like(rhs))
    return jax.lax.fori_loop(0, d, backward, jnp.zeros_like(rhs))


def psd_solve(matrix: Array, rhs: Array) -> Array:
    """Solve ``matrix x = rhs`` for a symmetric positive semi-definite ``(d, d)``.

    Cholesky without pivoting, written in ``jax.numpy``; a column whose pivot falls
    below ``eps max diag`` (linearly dependent on the earlier ones, so the
    matrix is singular) is dropped and its entry of ``x`` set to 0. For ``rhs`` in
    the range of the matrix (every gradient ``J^T r`` is in that of ``J^T J``) this
    is an exact solution, the basic one rather than the minimum-norm one; no NaN
    leaves the solve. ``rhs (d,)``; batch it with vmap.

    Why not LAPACK: jaxlib's CPU LAPACK kernels share XLA's intra-op thread pool,
    and two batched factorisations that XLA schedules at once (the two sides of a
    vmapped fallback, the blocks of several joints) can each wait on that pool for
    ever (a 1024-particle swarm on a 2-core machine hung; a test holds the compiled
    solve free of LAPACK calls). The loops below are plain fused
    arithmetic and hold no thread. Cost ``O(d^3)`` in d sequential steps; up to
    ``d = 16`` the same arithmetic is unrolled (:func:`_psd_solve_unrolled`).
    """
    if matrix.shape[-1] <= _UNROLL_MAX:
        return _psd_solve_unrolled(matrix, rhs)
    low, keep = _cholesky(matrix)
    return _solve_triangular_pair(low, keep, rhs)


# Up to this size psd_solve is unrolled into scalar arithmetic (about d^3 / 3 multiply-
# adds in the graph); above it the d-step loops keep the graph small.
_UNROLL_MAX = 16


def _psd_solve_unrolled(matrix: Array, rhs: Array) -> Array:
    """:func:`psd_solve` unrolled over the entries, for small static ``d``.

    The same factorisation, pivot rule and triangular solves as the loops, written
    entry by entry (:func:`psd_solve_entries`): under vmap every entry is a vector over
    the batch, so the solve is elementwise arithmetic that XLA fuses, cheaper for a
    swarm of 11 x 11 Fisher blocks than the loops' batched ``(d, d)`` products
    (``benchmarks/bench_generation.py``).
    """
    d = matrix.shape[-1]
    a = [[matrix[..., i, j] for j in range(d)] for i in range(d)]
    return jnp.stack(psd_solve_entries(a, [rhs[..., j] for j in range(d)]), axis=-1)


def psd_solve_entries(a: list, rhs: list) -> list:
    """:func:`psd_solve` on a matrix given entry by entry: ``a[i][j]`` and ``rhs[i]``
    arrays of one shape (a batch, elementwise), the solution as a list of ``d``.

    Only ``a[i][j]`` with ``i >= j`` is read (the matrix is symmetric). Plain
    elementwise arithmetic, so it also runs inside a Pallas kernel on ``(block,)``
    vectors (:mod:`fused`).
    """
    d = len(rhs)
    eps = float(jnp.finfo(jnp.asarray(rhs[0]).dtype).eps)
    tol = eps * functools.reduce(jnp.maximum, [jnp.abs(a[i][i]) for i in range(d)])
    low = [[None] * d for _ in range(d)]  # low[i][j], i >= j
    keep, diag = [], []
    for j in range(d):
        pivot = a[j][j] - sum((low[j][k] ** 2 for k in range(j)), 0.0)
        ok = pivot > tol
        # A dependent column (pivot <= tol) stays zero, as in _cholesky.
        inv = jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, pivot, 1.0)), 0.0)
        low[j][j] = pivot * inv
        for i in range(j + 1, d):
            v = a[i][j] - sum((low[i][k] * low[j][k] for k in range(j)), 0.0)
            low[i][j] = v * inv
        keep.append(ok)
        diag.append(jnp.where(ok, low[j][j], 1.0))
    y = []
    for j in range(d):
        v = rhs[j] - sum((low[j][k] * y[k] for k in range(j)), 0.0)
        y.append(jnp.where(keep[j], v / diag[j], 0.0))
    x = [None] * d
    for j in reversed(range(d)):
        v = y[j] - sum((low[i][j] * x[i] for i in range(j + 1, d)), 0.0)
        x[j] = jnp.where(keep[j], v / diag[j], 0.0)
    return x
