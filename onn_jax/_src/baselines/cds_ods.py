"""CDS-ODS: a canonical dynamical system of adaptive-frequency oscillators finds the
frequency, a rhythmic DMP output system learns the waveform (Gams, Ijspeert, Schaal,
Lenarcic 2009), as docs/baselines.md states it.

Canonical system (CDS): a pool of ``M`` adaptive phase oscillators fed by the
residual ``e = y_demo - alpha_c - sum_i alpha_i cos phi_i``:

    dphi_i = omega_i - K e sin phi_i,   domega_i = -K e sin phi_i,
    dalpha_i = eta e cos phi_i,         dalpha_c = eta e       (the offset)

The fundamental ``(Omega, Phi)`` is the ``(omega_i, phi_i)`` of the lowest frequency
whose amplitude is significant, ``|alpha_i| >= significance * max_k |alpha_k|``, among
the oscillators faster than ``min_frequency``: an oscillator that slows to 0 with a
large amplitude is capturing the signal's offset, not a rhythm, and would make
``f_targ``'s ``1 / Omega^2`` blow up.

Output system (ODS): the rhythmic DMP with goal ``g = alpha_c`` and amplitude
``r = 1``,

    dz = Omega (alpha_z (beta_z (g - y) - z) + sum_i psi_i w_i r / sum_i psi_i),
    dy = Omega z,   psi_i = exp(h_i (cos(Phi - c_i) - 1)),  c_i = 2 pi i / N,

whose weights are learned online by recursive least squares with forgetting factor
``lambda`` after every integration step:

    P_i <- (P_i - P_i^2 r^2 / (lambda / psi_i + P_i r^2)) / lambda,
    w_i <- w_i + psi_i P_i r (f_targ - w_i r),
    f_targ = ydd_demo / Omega^2 - alpha_z (beta_z (g - y_demo) - yd_demo / Omega).

The continuous part (pool and DMP) is integrated by RK4, the RLS update is applied
between steps. Frozen, ``K``, ``eta`` and the RLS are off: the pool runs at its
learned frequencies and the DMP reproduces the learned waveform.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from onn_jax._src.baselines.online import PeriodicTable, rk4_step, run_epochs, teach


@dataclasses.dataclass(frozen=True)
class CDSODSConfig:
    """Static CDS-ODS settings (the literature's typical values)."""

    num_oscillators: int = 3
    coupling: float = 20.0  # K
    eta: float = 1.0
    significance: float = 0.25
    min_frequency: float = 1.0  # rad/s
    num_kernels: int = 25
    kernel_width: float | None = None  # h_i; None: 2.5 num_kernels
    alpha_z: float = 8.0
    beta_z: float = 2.0
    forgetting: float = 0.995  # lambda
    rls_init: float = 1.0  # P_i at the start

    def __post_init__(self):
        if self.num_oscillators < 1 or self.num_kernels < 1:
            raise ValueError("num_oscillators and num_kernels must be >= 1")
        if not 0 < self.forgetting <= 1:
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting}")
        for name in ("coupling", "eta", "alpha_z", "beta_z", "rls_init"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not self.min_frequency > 0:
            raise ValueError(
                f"min_frequency must be positive, got {self.min_frequency}"
            )
        if not 0 < self.significance <= 1:
            raise ValueError(f"significance must be in (0, 1], got {self.significance}")

    @property
    def width(self) -> float:
        return (
            2.5 * self.num_kernels if self.kernel_width is None else self.kernel_width
        )


class CDSODSState(NamedTuple):
    """Pool ``phi, omega, alpha (M,)`` and offset ``alpha_c ()``; DMP ``y, z ()``,
    weights ``w (N,)`` and RLS variances ``p (N,)``."""

    phi: Array
    omega: Array  # rad/s
    alpha: Array
    alpha_c: Array
    y: Array
    z: Array
    w: Array
    p: Array


def cds_ods_init(config: CDSODSConfig, omega0, y0=0.0) -> CDSODSState:
    """Pool at phase 0 with frequencies ``omega0 (M,)`` (rad/s), amplitudes 0; the
    DMP at rest at ``y0`` with zero weights."""
    omega0 = jnp.asarray(omega0, jnp.float32)
    if omega0.shape != (config.num_oscillators,):
        raise ValueError(
            f"omega0 must have shape ({config.num_oscillators},), got {omega0.shape}"
        )
    zero = jnp.zeros((), jnp.float32)
    n = config.num_kernels
    return CDSODSState(
        jnp.zeros_like(omega0),
        omega0,
        jnp.zeros_like(omega0),
        zero,
        zero + y0,
        zero,
        jnp.zeros(n, jnp.float32),
        jnp.full(n, config.rls_init, jnp.float32),
    )


def fundamental(config: CDSODSConfig, state: CDSODSState) -> tuple[Array, Array]:
    """``(Omega, Phi)``: the lowest pool frequency with a significant amplitude."""
    rhythmic = state.omega >= config.min_frequency
    amp = jnp.where(rhythmic, jnp.abs(state.alpha), 0.0)
    significant = rhythmic & (amp >= config.significance * jnp.max(amp))
    # With no rhythmic oscillator left, the fastest one stands in (floored below).
    i = jnp.where(
        significant.any(),
        jnp.argmin(jnp.where(significant, state.omega, jnp.inf)),
        jnp.argmax(state.omega),
    )
    return jnp.maximum(state.omega[i], config.min_frequency), state.phi[i]


def _kernels(config: CDSODSConfig, phase) -> Array:
    centres = 2 * jnp.pi * jnp.arange(config.num_kernels) / config.num_kernels
    return jnp.exp(config.width * (jnp.cos(phase - centres) - 1.0))


def cds_ods_output(state: CDSODSState) -> Array:
    """The DMP's output ``y``."""
    return state.y


def cds_ods_field(config: CDSODSConfig, state: CDSODSState, y_demo, learn=True):
    """Time derivative of the continuous part (the RLS fields are left at 0)."""
    e = y_demo - state.alpha_c - jnp.sum(state.alpha * jnp.cos(state.phi))
    k, eta = (config.coupling, config.eta) if learn else (0.0, 0.0)
    drive = -k * e * jnp.sin(state.phi)
    big_omega, big_phi = fundamental(config, state)
    psi = _kernels(config, big_phi)
    forcing = jnp.sum(psi * state.w) / (jnp.sum(psi) + 1e-30)
    dz = big_omega * (
        config.alpha_z * (config.beta_z * (state.alpha_c - state.y) - state.z) + forcing
    )
    zeros = jnp.zeros_like(state.w)
    return CDSODSState(
        state.omega + drive,
        drive,
        eta * e * jnp.cos(state.phi),
        eta * e,
        big_omega * state.z,
        dz,
        zeros,
        zeros,
    )


def rls_update(config: CDSODSConfig, state: CDSODSState, y, yd, ydd) -> CDSODSState:
    """One RLS step of the DMP weights towards the demo's target forcing."""
    big_omega, big_phi = fundamental(config, state)
    psi = _kernels(config, big_phi)
    lam = config.forgetting
    f_targ = ydd / big_omega**2 - config.alpha_z * (
        config.beta_z * (state.alpha_c - y) - yd / big_omega
    )
    # r = 1. psi underflows to 0 far from a kernel's centre: the floor turns the
    # division into the formula's limit there, P <- P / lambda.
    p = (state.p - state.p**2 / (lam / jnp.maximum(psi, 1e-30) + state.p)) / lam
    w = state.w + psi * p * (f_targ - state.w)
    return state._replace(p=p, w=w)


def cds_ods_step(config: CDSODSConfig, table: PeriodicTable | None, learn=True):
    """``step(state, t, h)``: one RK4 step, then the RLS update while learning."""

    def field(t, s):
        y_demo = teach(table, t)[0] if learn else 0.0
        return cds_ods_field(config, s, y_demo, learn)

    def step(state, t, h):
        new = rk4_step(field, t, state, h)
        # Only sin and cos of a phase matter: wrapping keeps float32 resolution,
        # which an unbounded phase loses within a few hundred periods.
        new = new._replace(phi=jnp.mod(new.phi, 2 * jnp.pi))
        if not learn:
            return new
        return rls_update(config, new, *teach(table, t + h))

    return step


def cds_ods_learn(
    config: CDSODSConfig,
    state: CDSODSState,
    table: PeriodicTable,
    *,
    t0=0.0,
    steps_per_period: int = 400,
    epochs: int = 100,
    learn: bool = True,
):
    """``epochs`` periods of ``table`` (learning, or frozen with ``learn=False``).

    Returns ``(state, t_end, errors (epochs,))``; one pattern, ``vmap`` it.
    """
    step = cds_ods_step(config, table, learn)
    return run_epochs(step, cds_ods_output, state, table, t0, steps_per_period, epochs)
