"""Programmable central pattern generator (PCPG): adaptive Hopf oscillators with
Hebbian frequency, amplitude and phase learning (Righetti & Ijspeert 2006; Righetti,
Buchli & Ijspeert 2006), as docs/baselines.md states it.

Oscillators ``i = 0..N-1``, ``r_i = sqrt(x_i^2 + y_i^2)``, learning signal
``F = P_teach - sum_i alpha_i x_i - alpha_c``:

    dx_i     = gamma (mu - r_i^2) x_i - omega_i y_i + eps F + tau sin(R_i - phi_i)
    dy_i     = gamma (mu - r_i^2) y_i + omega_i x_i
    domega_i = -eps F y_i / r_i
    dalpha_i = eta x_i F,      dalpha_c = eta F      (the constant term: the offset)
    dphi_i   = sin(R_i - theta_i - phi_i)
    R_i = (omega_i / omega_0) theta_0,   theta_i = sgn(x_i) arccos(-y_i / r_i)

with no ``tau`` term and ``dphi_0 = 0`` for oscillator 0. The output is
``P_learned = sum_i alpha_i x_i + alpha_c``. Frozen (after learning), ``eps`` and
``eta`` are 0 and the phase terms keep the oscillators locked to oscillator 0 at the
learned phase differences.

Integrated by RK4 with a fixed step (:mod:`baselines.online`); ``theta_i``
is taken in ``(-pi, pi]``, as in the papers, so ``R_i`` jumps by ``2 pi omega_i /
omega_0`` when ``theta_0`` wraps, which is harmless once the ratio is an integer.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from onn_jax._src.baselines.online import PeriodicTable, rk4_step, run_epochs, teach


@dataclasses.dataclass(frozen=True)
class PCPGConfig:
    """Static PCPG settings (the literature's typical values)."""

    num_oscillators: int = 3
    gamma: float = 8.0
    mu: float = 1.0
    eps: float = 0.9
    tau: float = 2.0
    eta: float = 0.5

    def __post_init__(self):
        if self.num_oscillators < 1:
            raise ValueError(
                f"num_oscillators must be >= 1, got {self.num_oscillators}"
            )
        for name in ("gamma", "mu", "eps", "eta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.tau < 0:
            raise ValueError(f"tau must be >= 0, got {self.tau}")


class PCPGState(NamedTuple):
    """Oscillator states and learned parameters, each ``(N,)`` but ``alpha_c ()``."""

    x: Array
    y: Array
    omega: Array  # rad/s
    alpha: Array
    phi: Array
    alpha_c: Array


def pcpg_init(omega0) -> PCPGState:
    """Oscillators on the unit limit cycle at phase 0, initial frequencies
    ``omega0 (N,)`` (rad/s), amplitudes, phases and offset 0."""
    omega0 = jnp.asarray(omega0, jnp.float32)
    if omega0.ndim != 1:
        raise ValueError(f"omega0 must have shape (N,), got {omega0.shape}")
    zeros = jnp.zeros_like(omega0)
    return PCPGState(jnp.ones_like(omega0), zeros, omega0, zeros, zeros, zeros[0])


def pcpg_output(state: PCPGState) -> Array:
    """``P_learned = sum_i alpha_i x_i + alpha_c``."""
    return jnp.sum(state.alpha * state.x, axis=-1) + state.alpha_c


def _phase(x, y, r):
    return jnp.where(x >= 0, 1.0, -1.0) * jnp.arccos(jnp.clip(-y / r, -1.0, 1.0))


def pcpg_field(config: PCPGConfig, state: PCPGState, p_teach, learn: bool = True):
    """The time derivative of ``state`` for teaching value ``p_teach`` (ignored when
    ``learn`` is False: the frozen generator)."""
    x, y, omega = state.x, state.y, state.omega
    r = jnp.sqrt(x**2 + y**2) + 1e-12
    theta = _phase(x, y, r)
    rel = omega / omega[0] * theta[0]
    follower = jnp.arange(x.shape[-1]) > 0
    big_f = p_teach - pcpg_output(state) if learn else jnp.zeros(())
    eps, eta = (config.eps, config.eta) if learn else (0.0, 0.0)
    radial = config.gamma * (config.mu - r**2)
    dx = (
        radial * x
        - omega * y
        + eps * big_f
        + jnp.where(follower, config.tau * jnp.sin(rel - state.phi), 0.0)
    )
    dy = radial * y + omega * x
    zero = jnp.zeros_like(x)
    return PCPGState(
        dx,
        dy,
        -eps * big_f * y / r if learn else zero,
        eta * x * big_f if learn else zero,
        jnp.where(follower, jnp.sin(rel - theta - state.phi), 0.0) if learn else zero,
        eta * big_f if learn else jnp.zeros(()),
    )


def pcpg_step(config: PCPGConfig, table: PeriodicTable | None, learn: bool = True):
    """``step(state, t, h)``: one RK4 step, taught by ``table`` while learning."""

    def field(t, s):
        p = teach(table, t)[0] if learn else 0.0
        return pcpg_field(config, s, p, learn)

    return lambda state, t, h: rk4_step(field, t, state, h)


def pcpg_learn(
    config: PCPGConfig,
    state: PCPGState,
    table: PeriodicTable,
    *,
    t0=0.0,
    steps_per_period: int = 400,
    epochs: int = 100,
    learn: bool = True,
):
    """``epochs`` periods of ``table`` (learning, or frozen with ``learn=False``).

    Returns ``(state, t_end, errors (epochs,))``; see
    :func:`baselines.online.run_epochs`. One pattern: ``vmap`` it over
    patterns and initial frequencies.
    """
    step = pcpg_step(config, table, learn)
    return run_epochs(step, pcpg_output, state, table, t0, steps_per_period, epochs)
