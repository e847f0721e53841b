"""The O-neuron: O-function (Eq. 5-6), derivative (Eq. 15-16), Euler step (Eq. 1-4).

The O-function is a cheap sine. With ``x = c mod 2 pi`` and the centre of each half
period,

    Phi(c) = (x - pi/2)^2   if x < pi   else (x - 3 pi/2)^2                 (Eq. 6)
    s(c)   = +1             if x < pi   else -1
    O(a,c) = s a (1 - Phi (C1 - Phi C2)),     C1 = 0.5, C2 = 0.0416          (Eq. 5)

``1 - Phi/2 + Phi^2/24`` is the fourth-order Taylor series of the cosine about the
centre of each half period, so ``|O(a, c) - a sin c| <= 0.0196 |a|`` for every real
``c``.

The printed Eq. 5 takes the sign from ``sign(c)`` for ``|c| < pi`` and ``-sign(c)``
otherwise. That agrees with the half-period rule above only while ``|c| < 2 pi``; the
phase ``c`` of a running neuron grows without bound, so this module uses the half-period
rule throughout.

Derivative (Eq. 15-16, with 2 C1 = 1): with ``Psi = x - pi/2`` or ``x - 3 pi/2`` on the
same halves,

    dO/dc = s a Psi (4 C2 Psi^2 - 1).

The neuron's state is ``[a, b, c]`` (amplitude, angular frequency, phase); one explicit
Euler step with time step ``dt`` is

    a' = a + (T1 (a0^2 - a^2) a + Pa) dt                                    (Eq. 1)
    b' = b + (T2 (b0^2 - b^2) b + Pb) dt                                    (Eq. 2)
    c' = c + b dt + Pc + Pdc                                                (Eq. 3)
    a0 = 1,  b0 = v1,  c0 = v2                                              (Eq. 4)

Linearising Eq. 1-2 about their fixed points shows that the step is stable only for
``T1 dt < 1`` and ``T2 v1^2 dt < 1``; :class:`onn_jax.NetworkSpec` refuses other
settings. Eq. 1 has stable fixed points at both ``+a0`` and ``-a0``: a negative ``Pa``
pulse stronger than ``max_a T1 (1 - a^2) a = 2 T1 / (3 sqrt 3)`` drives ``a`` through
zero, and the neuron then settles at ``a = -1``, a half-period phase flip. Eq. 2
likewise has ``b = +-|v1|``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

C1 = 0.5
C2 = 0.0416
TWO_PI = 2.0 * jnp.pi

# Largest |O(a, c) - a sin c| / |a| over all c (docs/o-neuron.md).
O_FUNCTION_MAX_ERROR = 0.0196


def half_period(c: ArrayLike) -> tuple[Array, Array]:
    """Signed offset Psi from the centre of c's half period, and that half's sign s."""
    # One floor of c / pi gives the half period and, by its parity, the sign: the same
    # arithmetic as c mod 2 pi followed by a comparison, with one rounding fewer.
    y = jnp.asarray(c) * (1.0 / jnp.pi)  # promotes integer phases to float
    half = jnp.floor(y)  # index of the half period: x < pi for even, x >= pi for odd
    psi = (y - half - 0.5) * jnp.pi
    sign = 1.0 - 2.0 * (half - 2.0 * jnp.floor(0.5 * half))
    return psi, sign


def psi(x: ArrayLike) -> Array:
    """Eq. 16: ``x mod 2 pi`` minus the centre of its half period, in ``[-pi/2, pi/2)``.

    Elementwise; any shape. ``dPhi/dx = 2 Psi``.
    """
    return half_period(x)[0]


def phi(x: ArrayLike) -> Array:
    """Eq. 6: ``Phi(x) = Psi(x)^2``, in ``[0, (pi/2)^2]``. Elementwise; any shape."""
    p = psi(x)
    return p * p


def o_function(a: ArrayLike, c: ArrayLike) -> Array:
    """Eq. 5, half-period form: ``O(a, c) = s a (1 - Phi (C1 - Phi C2)) ~= a sin c``.

    Elementwise with broadcasting over ``a`` and ``c``. Correct for every real ``c``
    (negative, or many periods away from zero), unlike the printed ``sign(c)`` rule; the
    error against ``a sin c`` is at most ``0.0196 |a|``. Differentiable almost
    everywhere; ``jax.grad`` agrees with :func:`o_function_dc` away from the half-period
    boundaries.
    """
    return _eq5(a, *half_period(c))


def o_function_dc(a: ArrayLike, c: ArrayLike) -> Array:
    """Eq. 15-16: the analytic ``dO/dc = s a Psi (4 C2 Psi^2 - 1)``. Elementwise."""
    return _eq15(a, *half_period(c))


def o_function_and_dc(a: ArrayLike, c: ArrayLike) -> tuple[Array, Array]:
    """Eq. 5 and Eq. 15-16 together, ``(O(a, c), dO/dc)``, from one half period (the
    inner loop of a kernel that needs both). Elementwise."""
    p, s = half_period(c)
    return _eq5(a, p, s), _eq15(a, p, s)


def _eq5(a, p, s):
    """``O = s a (1 - Phi (C1 - Phi C2))`` with ``Phi = Psi^2`` of one half period."""
    ph = p * p
    return s * a * (1.0 - ph * (C1 - ph * C2))


def _eq15(a, p, s):
    """``dO/dc = s a Psi (4 C2 Psi^2 - 1)`` of one half period."""
    return s * a * p * (4.0 * C2 * p * p - 1.0)


class NeuronState(NamedTuple):
    """State ``[a, b, c]`` of O-neurons (Eq. 1-4); each field of any common shape."""

    a: Array  # amplitude, limit cycle at a0 = 1
    b: Array  # angular frequency (rad/s), limit cycle at |v1|
    c: Array  # phase (rad), no limit cycle


def neuron_init(v1: ArrayLike, v2: ArrayLike) -> NeuronState:
    """Eq. 4: ``a = 1``, ``b = v1``, ``c = v2`` (broadcast to a common shape)."""
    v1, v2 = jnp.broadcast_arrays(jnp.asarray(v1), jnp.asarray(v2))
    return NeuronState(a=jnp.ones_like(v1), b=v1, c=v2)


def neuron_step(
    state: NeuronState,
    v1: ArrayLike,
    *,
    dt: float,
    T1: float,
    T2: float,
    pa: ArrayLike = 0.0,
    pb: ArrayLike = 0.0,
    pc: ArrayLike = 0.0,
    pdc: ArrayLike = 0.0,
) -> NeuronState:
    """One explicit Euler step of Eq. 1-3 with inputs ``Pa, Pb, Pc, Pdc``.

    ``Pa`` and ``Pb`` are rates (multiplied by ``dt``); ``Pc`` and ``Pdc`` are phase
    increments added as they are. Elementwise over any common shape; usable inside a
    user's ``lax.scan``. The caller is responsible for ``T1 dt < 1`` and
    ``T2 v1^2 dt < 1`` (see the module docstring).
    """
    a, b, c = state
    a_next, b_next = amplitude_frequency_step(
        a, b, v1, dt=dt, T1=T1, T2=T2, pa=pa, pb=pb
    )
    return NeuronState(a_next, b_next, c + b * dt + pc + pdc)


def amplitude_frequency_step(
    a: ArrayLike,
    b: ArrayLike,
    v1: ArrayLike,
    *,
    dt: float,
    T1: float,
    T2: float,
    pa: ArrayLike = 0.0,
    pb: ArrayLike = 0.0,
) -> tuple[Array, Array]:
    """Eq. 1-2, one explicit Euler step of the amplitude and the frequency:
    ``(a + (T1 (1 - a^2) a + Pa) dt, b + (T2 (v1^2 - b^2) b + Pb) dt)``. Elementwise,
    on arrays or on the scalars of a Pallas kernel: every Euler step of the library
    goes through it (the phase, Eq. 3, is carried as ``c`` here and as its deviation
    from the unperturbed phase in a network)."""
    return (
        a + (T1 * (1.0 - a * a) * a + pa) * dt,
        b + (T2 * (v1 * v1 - b * b) * b + pb) * dt,
    )


def neuron_output(state: NeuronState) -> Array:
    """An O-neuron's output ``O(a, c)`` (Eq. 5)."""
    return o_function(state.a, state.c)
