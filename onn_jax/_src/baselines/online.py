"""What the online learners share: the teaching signal as a periodic table, the
classical fourth-order Runge-Kutta step, and the epoch loop.

Teaching signal. A pattern sampled at times ``t_k`` with period ``P`` is turned into a
table over one period: a cubic spline through the samples (scipy), evaluated with its
first and second time derivatives at ``n`` phases ``u_i = i / n``. At any time ``t``
the signal is the linear interpolation of the table at ``u = frac(t / P)``, so a
pattern runs on for as long as a learner needs it, and ``y``, ``dy/dt`` and
``d2y/dt2`` (which the DMP's target needs) come from the same spline.

Integration. A learner's continuous state ``s`` obeys ``ds/dt = f(t, s)`` and is
advanced by RK4,

    k1 = f(t, s), k2 = f(t + h/2, s + h k1 / 2), k3 = f(t + h/2, s + h k2 / 2),
    k4 = f(t + h, s + h k3),   s <- s + h (k1 + 2 k2 + 2 k3 + k4) / 6,

with a fixed step ``h = P / steps_per_period``, so every pattern takes the same number
of steps an epoch and patterns of different periods batch under ``vmap``.

Epochs. For the online learners an epoch is one period of the teaching signal
presented in real time. Its error is the RMSE between the learner's output and the
teaching signal over the epoch's steps, the output taken before each step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array


class PeriodicTable(NamedTuple):
    """One period of a teaching signal: ``y``, ``dy/dt``, ``d2y/dt2`` at phases
    ``i / n``, each ``(..., n)``, and the period ``(...,)`` in seconds."""

    y: Array
    yd: Array
    ydd: Array
    period: Array


def periodic_table(t, y, period: float, n: int = 1024) -> PeriodicTable:
    """The table of a pattern sampled at ``t (T,)`` with values ``y (T,)``.

    The record must cover at least one period; the spline is evaluated over the
    record's first period.
    """
    from scipy.interpolate import CubicSpline

    t = np.asarray(t, np.float64)
    y = np.asarray(y, np.float64)
    if t.ndim != 1 or y.shape != t.shape or len(t) < 4:
        raise ValueError(
            f"t and y must be (T,) with T >= 4, got {t.shape} and {y.shape}"
        )
    if not (period > 0 and np.isfinite(period)):
        raise ValueError(f"period must be positive, got {period}")
    if t[-1] - t[0] < period * (1 - 1e-9):
        raise ValueError(
            f"the record spans {t[-1] - t[0]:.4g} s, less than one period "
            f"({period:.4g} s)"
        )
    spline = CubicSpline(t, y)
    tt = t[0] + np.minimum(np.arange(n) / n * period, t[-1] - t[0])
    return PeriodicTable(
        jnp.asarray(spline(tt), jnp.float32),
        jnp.asarray(spline(tt, 1), jnp.float32),
        jnp.asarray(spline(tt, 2), jnp.float32),
        jnp.asarray(period, jnp.float32),
    )


def teach(table: PeriodicTable, t) -> tuple[Array, Array, Array]:
    """``(y, dy/dt, d2y/dt2)`` of one (unbatched) table at time ``t`` (s)."""
    n = table.y.shape[-1]
    u = jnp.mod(t / table.period, 1.0) * n
    i0 = jnp.floor(u).astype(jnp.int32) % n
    i1 = (i0 + 1) % n
    a = u - jnp.floor(u)

    def lerp(v):
        return v[i0] + a * (v[i1] - v[i0])

    return lerp(table.y), lerp(table.yd), lerp(table.ydd)


def rk4_step(f: Callable, t, s, h):
    """One classical Runge-Kutta step of ``ds/dt = f(t, s)`` for a pytree ``s``."""

    def add(a, b, c):
        return jax.tree.map(lambda x, y: x + c * y, a, b)

    k1 = f(t, s)
    k2 = f(t + h / 2, add(s, k1, h / 2))
    k3 = f(t + h / 2, add(s, k2, h / 2))
    k4 = f(t + h, add(s, k3, h))
    return jax.tree.map(
        lambda x, a, b, c, d: x + h / 6 * (a + 2 * b + 2 * c + d), s, k1, k2, k3, k4
    )


def run_epochs(
    step: Callable, output: Callable, state, table: PeriodicTable, t0, steps, epochs
):
    """``epochs`` periods of ``table`` in ``steps`` steps each, from time ``t0`` (one
    learner, unbatched), with ``h = period / steps``.

    ``step(state, t, h) -> state`` advances the learner by ``h`` from ``t``;
    ``output(state) -> y`` is its output. Returns the final state, the end time and
    the per-epoch RMSE against ``table`` ``(epochs,)``.
    """
    h = table.period / steps

    def one_step(carry, k):
        s, t_start, sq = carry
        t = t_start + k * h  # from the epoch start: no drift of a running sum
        err = output(s) - teach(table, t)[0]
        return (step(s, t, h), t_start, sq + err**2), None

    def one_epoch(carry, _):
        s, t_start = carry
        (s, _, sq), _ = jax.lax.scan(
            one_step, (s, t_start, jnp.zeros((), jnp.float32)), jnp.arange(steps)
        )
        return (s, t_start + steps * h), jnp.sqrt(sq / steps)

    (state, t_end), errors = jax.lax.scan(
        one_epoch, (state, jnp.asarray(t0, jnp.float32)), None, length=epochs
    )
    return state, t_end, errors
