"""The problem a training run solves: its data, its search box, its stages.

Open loop, joint j's output (Eq. 11) depends only on its own ``3 N + 1`` parameters and
on the ``d`` of the edge into it (for specs where no joint leader follows another joint,
the presets), so training runs one swarm a joint over

    z_j = [w_j0, v1_j0, v2_j0, ..., w_j,N-1, v1_j,N-1, v2_j,N-1, bias_j, d_in(j)]

(:class:`onn_jax.network.JointLayout`). Each joint searches a box: ``|w|`` up to the
signal's range, neuron k's ``v1`` in a band around harmonic ``k + 1`` of the period,
``v2`` and ``d`` periodic on ``[-pi, pi)``, the bias within the signal's extent.
Particle 0 may start at the least-squares bias + N harmonics fit
(:func:`harmonic_start`). A stage moves only its own coordinates (a mask).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import numpy as np
from jax import Array

from onn_jax._src.fitness import harmonic_design
from onn_jax._src.natural_gradient import is_shallow
from onn_jax._src.network import NetworkSpec, joint_layout
from onn_jax._src.pso import CLIP, PERIODIC, Bounds


def stage_mask(spec: NetworkSpec, name: str) -> np.ndarray:
    """``(J, 3 N + 2)`` mask of the coordinates a stage moves."""
    lay = joint_layout(spec)
    has_edge = np.asarray(spec.incoming_edge()) >= 0
    mask = np.zeros((spec.num_joints, lay.size), np.float32)
    if name in ("bias", "all"):
        mask[:, lay.bias] = 1
    if name in ("neurons", "all"):
        mask[:, : 3 * lay.neurons] = 1
    if name in ("coupling", "all"):
        mask[:, lay.d] = has_edge
    return mask


def joint_box(spec: NetworkSpec, y_teach: np.ndarray, bands) -> Bounds:
    """:func:`joint_bounds` as NumPy arrays, on the host."""
    y = np.asarray(y_teach, np.float64)
    n = spec.neurons_per_joint
    lower, upper, mode = [], [], []
    for j in range(spec.num_joints):
        span = max(float(np.ptp(y[:, j])), 0.05)
        lo = [x for k in range(n) for x in (-span, bands[k][0], -math.pi)]
        hi = [x for k in range(n) for x in (span, bands[k][1], math.pi)]
        lo += [float(y[:, j].min()) - 0.1, -math.pi]
        hi += [float(y[:, j].max()) + 0.1, math.pi]
        md = [CLIP, CLIP, PERIODIC] * n + [CLIP, PERIODIC]
        lower.append(lo)
        upper.append(hi)
        mode.append(md)
    return Bounds(
        np.asarray(lower, np.float32),
        np.asarray(upper, np.float32),
        np.asarray(mode, np.int32),
    )


def joint_bounds(spec: NetworkSpec, y_teach: np.ndarray, bands) -> Bounds:
    """Per-joint boxes ``(J, 3 N + 2)``: |w| up to the signal's range, neuron k's v1 in
    ``bands[k]``, v2 and d periodic on [-pi, pi), bias within the signal's extent."""
    return Bounds(*jax.device_put(tuple(joint_box(spec, y_teach, bands))))


def frequency_bands(spec, config, t, y, period) -> list[tuple[float, float]]:
    """The v1 search band of each neuron (see ``TrainConfig.v1_range``)."""
    n = spec.neurons_per_joint
    if config.v1_range is not None:
        bands = [tuple(config.v1_range)] * n
    else:
        period = period_in_use(t, y, period)
        if period is None:
            bands = [(1.0, spec.v1_max)] * n
        else:
            omega = 2 * math.pi / period
            if config.harmonic_bands:
                bands = [((k + 0.5) * omega, (k + 1.5) * omega) for k in range(n)]
            else:
                bands = [(0.5 * omega, (n + 0.5) * omega)] * n
    bands = [(lo, min(hi, spec.v1_max)) for lo, hi in bands]
    for k, (lo, hi) in enumerate(bands):
        if lo < hi:
            continue
        if config.v1_range is None and period is not None:
            # Neuron k's band starts at (k + 1/2) omega: those below v1_max fit.
            most = max(0, math.ceil(spec.v1_max / omega + 0.5) - 1)
            raise ValueError(
                f"neuron {k + 1}'s frequency band [{lo:.3g}, {hi:.3g}] rad/s is "
                f"empty: with a {period:.3g} s period a network of v1_max = "
                f"{spec.v1_max:g} rad/s holds at most {most} neurons a joint; use "
                f"{most} or fewer, or a shorter Euler step dt, which allows a higher "
                "v1_max (T2 v1_max^2 dt < 1; onn-jax: --neurons auto)"
            )
        raise ValueError(
            f"the frequency band [{lo:.3g}, {hi:.3g}] rad/s is empty: it lies above "
            f"the network's v1_max = {spec.v1_max:g} rad/s"
        )
    return bands


def period_in_use(t, y, period):
    """``period``, or the one detected in ``y (T, J)`` (None if it is not periodic)."""
    if period is None:
        from onn_jax._src.gaits.files import detect_period

        period, _ = detect_period(t, y)
    return period


def harmonic_start(spec: NetworkSpec, t, y_teach, period, bounds: Bounds) -> np.ndarray:
    """Each joint's least-squares fit as a particle ``(J, 3 N + 2)``, inside ``bounds``.

    The fit is ``y_j(t) ~= c_j + sum_h a_jh cos(h omega t) + b_jh sin(h omega t)``,
    ``h = 1..N``, ``omega = 2 pi / period`` (:func:`fitness.harmonic_design`);
    since ``a cos x + b sin x = A sin(x + phi)`` with ``A = hypot(a, b)`` and ``phi =
    atan2(a, b)``, and Eq. 11's neuron is ``w O(1, v1 t + v2) ~= w sin(v1 t + v2)``,
    neuron ``k`` starts at ``w = A_{k+1}``, ``v1 = (k + 1) omega``, ``v2 = phi_{k+1}``,
    the bias at ``c_j`` and the phase shift ``d`` at 0; each is then clipped (or, for
    the phases, wrapped) into its box. The O-function is within 2% of the sine, so
    this is a start near the optimum, not the optimum; training refines it.
    """
    n = spec.neurons_per_joint
    t = np.asarray(t, np.float64)
    design = harmonic_design(t, period, n)
    coef, *_ = np.linalg.lstsq(design, np.asarray(y_teach, np.float64), rcond=None)
    a, b = coef[1::2].T, coef[2::2].T  # (J, N): cos and sin coefficients
    omega = 2 * math.pi / period * np.arange(1, n + 1)
    neurons = np.stack(
        [np.hypot(a, b), np.broadcast_to(omega, a.shape), np.arctan2(a, b)], axis=-1
    )
    start = np.concatenate(
        [neurons.reshape(len(a), 3 * n), coef[:1].T, np.zeros((len(a), 1))], axis=1
    )
    lower, upper, mode = (np.asarray(x) for x in bounds)
    wrapped = lower + np.mod(start - lower, upper - lower)
    return np.where(mode == PERIODIC, wrapped, np.clip(start, lower, upper))


def validate_inputs(spec, t, y_teach, config, period=None):
    """Check what :func:`train` and :func:`sweep` are given, before anything
    compiles: ``t (T,)`` and ``y_teach (T, J)`` finite, not constant and within the
    output clip,
    ``t`` strictly increasing, the sample grid a simulated fitness needs,
    ``fisher_samples`` within ``[3 N + 2, T]``, a shallow coupling graph, and a
    given ``period`` positive and at most half the record (two cycles). Raises
    ValueError naming the problem; returns ``(t, y_teach)`` as float64 NumPy
    arrays."""
    t = np.asarray(t, np.float64)
    y = np.asarray(y_teach, np.float64)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"t must have shape (T,) with T >= 2, got {t.shape}")
    if y.shape != (len(t), spec.num_joints):
        raise ValueError(
            f"y_teach must have shape (T, J) = ({len(t)}, {spec.num_joints}), "
            f"got {y.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("t and y_teach must be finite")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise ValueError(
            f"t must increase strictly; t[{k}] = {t[k]:g} s and t[{k + 1}] = "
            f"{t[k + 1]:g} s"
        )
    if period is not None:
        span = float(t[-1] - t[0] + np.median(np.diff(t)))  # T samples of dt
        if not (math.isfinite(period) and 0 < period <= span / 2 * (1 + 1e-9)):
            raise ValueError(
                f"period must be positive and at most half the record ({span:.4g} s), "
                f"for two cycles; got {period}"
            )
    if not np.any(np.ptp(y, axis=0) > 0):
        raise ValueError(
            "y_teach is constant: every joint holds one value, there is no rhythm "
            "to learn"
        )
    peak = float(np.max(np.abs(y)))
    if peak > spec.M1:
        raise ValueError(
            f"y_teach reaches {peak:.4g}, beyond the network's output clip M1 = "
            f"{spec.M1:.4g} (Eq. 7), so it cannot be fitted: are the angles in "
            "radians?"
        )
    if config.fitness != "closed_form" and not np.allclose(
        t, np.arange(len(t)) * spec.dt, rtol=0, atol=1e-6 * max(1.0, t[-1])
    ):
        raise ValueError(
            f"fitness={config.fitness!r} needs sample times t_k = k * spec.dt "
            f"(dt = {spec.dt} s); resample the trajectory "
            "(onn_jax.gaits.resample) or use fitness='closed_form'"
        )
    k = config.fisher_samples
    rows = joint_layout(spec).size
    if k is not None and not (config.estimator == "exact" and rows <= k <= len(t)):
        raise ValueError(
            f"fisher_samples = {k} needs estimator='exact' and {rows} <= "
            f"fisher_samples <= T = {len(t)} (the rows of a joint's Fisher block)"
        )
    if not is_shallow(spec):
        raise ValueError(
            "train needs a coupling graph in which no joint leader follows another "
            "joint (each d then touches one joint); this spec has a deeper chain"
        )
    return t, y


class Problem(NamedTuple):
    """The arrays of a training run: the search box (:class:`onn_jax.pso.Bounds`, each
    ``(J, 3 N + 2)``), ``t (T,)`` and ``y (T, J)`` float32, which joints have an
    incoming edge ``has_edge (J,)``, particle 0's start ``start (J, 3 N + 2)`` (NaN
    rows: drawn like the others), and the stages' coordinate ``masks (S, J, 3 N +
    2)`` and iteration ``budgets (S,)``."""

    bounds: Bounds
    t: Array
    y: Array
    has_edge: Array
    start: Array
    masks: Array
    budgets: Array


def stages_in_use(config) -> tuple[tuple[str, int], ...]:
    """The stages with iterations: a stage of none only sets the velocities to zero,
    as the next one does again, so it is left out."""
    return tuple((name, int(budget)) for name, budget in config.stages if budget > 0)


def prepare(spec: NetworkSpec, config, t, y, period) -> Problem:
    """The :class:`Problem` of the validated ``t (T,)`` and ``y (T, J)``, all NumPy:
    the box of the harmonic fits' bands (:func:`joint_bounds`), particle 0's start
    (:func:`harmonic_start` with ``config.init == "harmonic"``, NaN otherwise) and
    the stages in use (:func:`stages_in_use`; with none, one stage of no iterations
    over every coordinate, so that the loop has arrays to index)."""
    period = period_in_use(t, y, period)
    bounds = joint_box(spec, y, frequency_bands(spec, config, t, y, period))
    has_edge = (np.asarray(spec.incoming_edge()) >= 0).astype(np.float32)
    start = np.full(bounds.lower.shape, np.nan, np.float32)
    if config.init == "harmonic" and period is not None:
        start = harmonic_start(spec, t, y, period, bounds).astype(np.float32)
    stages = stages_in_use(config) or (("all", 0),)
    masks = np.stack([stage_mask(spec, name) for name, _ in stages])
    budgets = np.asarray([budget for _, budget in stages], np.int32)
    return Problem(
        bounds, t.astype(np.float32), y.astype(np.float32), has_edge, start, masks,
        budgets,
    )  # fmt: skip
