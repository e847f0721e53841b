"""Figures of the paper's phenomena (Fig. 2: an O-neuron's response to input pulses).

Each ``plot_*`` function builds a :class:`matplotlib.figure.Figure` without pyplot,
so it never chooses or changes matplotlib's backend (a notebook keeps its inline
figures), saves it to ``path`` when one is given, and returns it. matplotlib is
imported inside them so that ``import onn_jax`` stays light.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from onn_jax._src.atomic import replacing
from onn_jax._src.dynamics import simulate, time_grid
from onn_jax._src.network import NetworkSpec, NeuronInputs, ONNParams, closed_form


class PulseResponse(NamedTuple):
    """One O-neuron driven by pulses on one input; arrays of shape ``(T,)``."""

    t: np.ndarray
    pulse: np.ndarray
    output: np.ndarray  # O(a, c)
    unperturbed: np.ndarray  # the same neuron without the pulses
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray


def pulse_response(
    which: str,
    *,
    v1: float = 2 * math.pi,
    v2: float = 2.0,
    duration: float = 8.0,
    dt: float = 0.01,
    T1: float = 5.0,
    T2: float = 0.2,
    pulses: tuple[tuple[float, float, float], ...] | None = None,
) -> PulseResponse:
    """Fig. 2: one O-neuron (``a0 = 1``) with two pulses on ``Pa``, ``Pb`` or ``Pc``.

    ``pulses`` are ``(start_s, end_s, height)``; the defaults raise then lower the
    amplitude (Pa), the frequency (Pb), or advance the phase by 1 rad then retard it by
    0.5 rad (Pc, whose height is a phase increment per step).
    """
    if which not in ("pa", "pb", "pc"):
        raise ValueError(f"which must be 'pa', 'pb' or 'pc', got {which!r}")
    if pulses is None:
        pulses = {
            "pa": ((2.0, 2.5, 4.0), (5.0, 5.5, -1.5)),
            "pb": ((2.0, 2.5, 20.0), (5.0, 5.5, -20.0)),
            "pc": ((2.0, 2.5, 1.0 * dt / 0.5), (5.0, 5.5, -0.5 * dt / 0.5)),
        }[which]
    spec = NetworkSpec.single_joint(neurons=1, dt=dt, T1=T1, T2=T2, M1=10.0)
    params = ONNParams(
        w=jnp.ones((1, 1)),
        v1=jnp.full((1, 1), v1),
        v2=jnp.full((1, 1), v2),
        bias=jnp.zeros((1,)),
        d=jnp.zeros((0,)),
    )
    num_steps = round(duration / dt)
    t = np.asarray(time_grid(spec, num_steps))
    pulse = np.zeros(num_steps, np.float32)
    for start, end, height in pulses:
        pulse[(t >= start) & (t < end)] = height
    inputs = NeuronInputs(**{which: jnp.asarray(pulse)[:, None, None]})
    y, states = simulate(spec, params, num_steps, inputs, return_states=True)
    y0 = closed_form(spec, params, t)
    return PulseResponse(
        t=t,
        pulse=pulse,
        output=np.asarray(y[:, 0]),
        unperturbed=np.asarray(y0[:, 0]),
        a=np.asarray(states.a[:, 0, 0]),
        b=np.asarray(states.b[:, 0, 0]),
        c=np.asarray(states.c[:, 0, 0]),
    )


def _subplots(*args, figsize, constrained_layout=True, **kwargs):
    """``(fig, axes)`` like ``pyplot.subplots``, on a bare Figure."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained" if constrained_layout else None)
    return fig, fig.subplots(*args, **kwargs)


def _save(fig, path):
    if path is not None:
        with replacing(path) as tmp:
            fig.savefig(tmp, dpi=100)
    return fig


def plot_simulation(
    spec: NetworkSpec,
    params: ONNParams,
    num_steps: int,
    path: str | None = None,
    *,
    title: str = "",
):
    """The network's outputs (top) and Fig. 2's pulse responses (below)."""
    y = np.asarray(simulate(spec, params, num_steps))
    t = np.asarray(time_grid(spec, num_steps))
    names = spec.joint_names or tuple(f"output {j}" for j in range(spec.num_joints))
    fig, axes = _subplots(4, 1, figsize=(9, 11), constrained_layout=True)
    for j, name in enumerate(names):
        axes[0].plot(t, y[:, j], label=name)
    axes[0].set(
        xlabel="time (s)", ylabel="output (rad)", title=title or "network outputs"
    )
    # Beside the curves, not over them.
    axes[0].legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    labels = {
        "pa": ("Pa pulses: amplitude returns to a0", "Pa (1/s)"),
        "pb": ("Pb pulses: frequency returns to v1", "Pb (rad/s^2)"),
        "pc": ("Pc pulses: the phase moves for good", "Pc (rad/step)"),
    }
    for ax, which in zip(axes[1:], ("pa", "pb", "pc"), strict=True):
        r = pulse_response(which)
        ax.plot(r.t, r.unperturbed, color="0.7", lw=1, label="no pulse")
        ax.plot(r.t, r.output, color="C0", label="O(a, c)")
        ax.set(xlabel="time (s)", ylabel="output", title=labels[which][0])
        twin = ax.twinx()
        twin.plot(r.t, r.pulse, color="C3", lw=1)
        twin.set_ylabel(labels[which][1], color="C3")
        ax.legend(fontsize="small", loc="lower left")
    return _save(fig, path)


def support_polygon(gait) -> tuple[np.ndarray, np.ndarray]:
    """Front and back edge (m) of the support polygon along the walk, each ``(T,)``.

    One sole in single support, the span of both soles in double support.
    """
    from onn_jax._src.gaits import nao

    left, right = gait.feet_x[:, 0], gait.feet_x[:, 1]
    back = np.where(
        gait.support == 1,
        left,
        np.where(gait.support == 2, right, np.minimum(left, right)),
    )
    front = np.where(
        gait.support == 1,
        left,
        np.where(gait.support == 2, right, np.maximum(left, right)),
    )
    return front + nao.FOOT_FRONT, back - nao.FOOT_BACK


def plot_gait(gait, path: str | None = None):
    """Joint angles, and CoM, ZMP and support polygon, over time."""
    fig, axes = _subplots(3, 1, figsize=(9, 10), constrained_layout=True, sharex=True)
    for j, name in enumerate(gait.joint_names):
        axes[0].plot(gait.t, np.degrees(gait.joints[:, j]), label=name)
    start, stop = gait.steady
    for ax in axes:
        ax.axvspan(gait.t[start], gait.t[stop - 1], color="0.93", zorder=0)
    axes[0].set(ylabel="angle (deg)", title="joint angles (grey: steady-state cycles)")
    axes[0].legend(fontsize="small", ncol=2)
    front, back = support_polygon(gait)
    axes[1].fill_between(gait.t, back, front, color="C2", alpha=0.25, label="support")
    axes[1].plot(gait.t, gait.zmp_ref, "k--", lw=1, label="ZMP reference")
    axes[1].plot(gait.t, gait.zmp, "C3", label="ZMP (cart-table)")
    axes[1].plot(gait.t, gait.com, "C0", label="CoM")
    axes[1].set(ylabel="position along walk (m)", title="CoM, ZMP and support polygon")
    axes[1].legend(fontsize="small")
    axes[2].plot(gait.t, gait.feet_z[:, 0] * 1e3, label="left ankle")
    axes[2].plot(gait.t, gait.feet_z[:, 1] * 1e3, label="right ankle")
    axes[2].set(xlabel="time (s)", ylabel="height (mm)", title="swing feet")
    axes[2].legend(fontsize="small")
    return _save(fig, path)


def plot_fit(t, y_teach, outputs, names, path: str | None = None, *, title: str = ""):
    """Fig. 12: each joint's reference against the trained network's output (deg)."""
    num = len(names)
    rows = (num + 1) // 2
    fig, axes = _subplots(rows, 2, figsize=(10, 2.6 * rows), constrained_layout=True)
    for j, ax in enumerate(np.atleast_1d(axes).ravel()):
        if j >= num:
            ax.set_visible(False)
            continue
        ax.plot(t, np.degrees(y_teach[:, j]), "k", lw=2, alpha=0.4, label="reference")
        ax.plot(t, np.degrees(outputs[:, j]), "C3", lw=1.2, label="network")
        ax.set(title=names[j], xlabel="time (s)", ylabel="angle (deg)")
        ax.legend(fontsize="small")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_learning_curve(history, stages, names, path: str | None = None):
    """Fig. 11: each joint's best RMSE (rad) after every iteration, stages marked."""
    history = np.asarray(history)
    it = np.arange(1, len(history) + 1)
    fig, ax = _subplots(figsize=(8, 4.5), constrained_layout=True)
    for j, name in enumerate(names):
        ax.semilogy(it, history[:, j], label=name)
    for k in range(1, len(stages)):
        if stages[k] != stages[k - 1]:
            ax.axvline(k + 0.5, color="0.6", ls=":")
            ax.text(k + 1, ax.get_ylim()[1], stages[k], va="top", fontsize="small")
    ax.set(xlabel="iteration", ylabel="best RMSE (rad)", title="learning curves")
    ax.legend(fontsize="small", ncol=2)
    return _save(fig, path)


def plot_compare_curves(curves, units, rel_threshold, path: str | None = None):
    """Fig. 14: each method's training error over epochs, relative to the pattern's
    amplitude, median over patterns and seeds with the interquartile band.

    ``curves`` maps a method to ``(seeds, patterns, epochs)``; ``units`` maps it to
    its epoch's name. Swarm iterations and presented periods are different epochs,
    so the two kinds get a panel each.
    """
    kinds = sorted(set(units.values()))
    fig, axes = _subplots(
        1, len(kinds), figsize=(6 * len(kinds), 4.5), constrained_layout=True
    )
    axes = np.atleast_1d(axes)
    # One colour a method across both panels.
    colour = {m: f"C{i}" for i, m in enumerate(curves)}
    for ax, kind in zip(axes, kinds, strict=True):
        for method, c in curves.items():
            if units[method] != kind:
                continue
            flat = np.asarray(c).reshape(-1, np.shape(c)[-1])
            lo, mid, hi = np.nanpercentile(flat, [25, 50, 75], axis=0)
            ep = np.arange(1, flat.shape[1] + 1)
            ax.semilogy(ep, mid, color=colour[method], label=method)
            ax.fill_between(ep, lo, hi, color=colour[method], alpha=0.2)
        ax.axhline(rel_threshold, color="0.4", ls="--", lw=1, label="acceptable")
        learners = "swarm learners" if "iteration" in kind else "online learners"
        ax.set(
            xlabel=f"epoch ({kind})",
            ylabel="training RMSE / amplitude",
            title=f"{learners} (median, quartiles)",
        )
        ax.legend(fontsize="small")
    return _save(fig, path)
