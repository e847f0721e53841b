"""What a training run reached, against a yardstick computed without the network.

The yardstick of a fit with ``N`` neurons a joint is the least-squares fit of a bias and
``N`` harmonics of the period to each joint,

    min || y_j - c_0 - sum_{h=1..N} (a_h cos(2 pi h t / P) + b_h sin(2 pi h t / P)) ||

the best a network of ``N`` near-sinusoidal O-neurons (Eq. 11) can do at that period. It
is taken at the period in use and at the data's own, refined on the signal itself
(:func:`onn_jax.gaits.refine_period`: the best fit of ``N`` harmonics within its main
lobe), and the better of the two is kept, so that neither a wrong period in use nor a
detector's error can make a wrong fit look optimal. Beside it, each joint's
variance by harmonic (:func:`onn_jax.fitness.harmonic_spectrum`) says how much of the
signal lies beyond ``N`` harmonics, out of any ``N``-neuron network's reach.
"""

from __future__ import annotations

import numpy as np

from onn_jax._src.fitness import harmonic_fit, harmonic_spectrum, overall_rmse
from onn_jax._src.gaits.period import refine_period


def yardstick(t, y, period: float, data_period: float, num_neurons: int):
    """``(fits, best)``: the harmonic fit's RMSE per joint ``(J,)`` (rad) at the
    period in use and at the data's own as the signal confirms it, by period, and
    the better of the two, the yardstick's (module docstring)."""
    confirmed = refine_period(t, y, data_period, num_neurons)
    fits = {p: harmonic_fit(t, y, p, num_neurons)[1] for p in {period, confirmed}}
    return fits, min(fits, key=lambda p: float(overall_rmse(fits[p])))


def fit_report(
    rmse_per_joint, t, y, period: float, data_period: float, num_neurons: int,
    joint_names,
) -> dict:  # fmt: skip
    """The run's RMSE ``rmse_per_joint (J,)`` (rad) against the yardstick on ``t
    (T,)``, ``y (T, J)``: overall and per joint, with the ratio and the variance
    beyond ``num_neurons`` harmonics. JSON-ready (floats and lists)."""
    n = num_neurons
    rmse_per_joint = np.asarray(rmse_per_joint, np.float64)
    fits, yard_period = yardstick(t, y, period, data_period, n)
    yard = fits[yard_period]
    yard_all = float(overall_rmse(yard))
    rmse = float(overall_rmse(rmse_per_joint))
    spectrum = harmonic_spectrum(t, y, period, 8)  # (J, 8)
    per_joint = {
        name: {
            "rmse_rad": float(rmse_per_joint[j]),
            "yardstick_rmse_rad": float(yard[j]),
            "ratio": float(rmse_per_joint[j] / yard[j]) if yard[j] else None,
            "variance_in_harmonics_1_to_8": [float(x) for x in spectrum[j]],
            f"variance_beyond_{n}_harmonics": float(1 - spectrum[j, :n].sum()),
        }
        for j, name in enumerate(joint_names)
    }
    return {
        "rmse_rad": rmse,
        "rmse_per_joint_rad": {
            name: float(rmse_per_joint[j]) for j, name in enumerate(joint_names)
        },
        "yardstick_rmse_rad": yard_all,
        "yardstick": f"least squares of a bias + {n} harmonics of the period "
        f"{yard_period:.4f} s, per joint",
        "yardstick_period_s": yard_period,
        "yardstick_at_period_in_use_rad": float(overall_rmse(fits[period])),
        "ratio_to_yardstick": rmse / yard_all if yard_all > 0 else None,
        "period_s": period,
        "per_joint": per_joint,
    }


def fit_summary(report: dict, num_neurons: int) -> list[str]:
    """The report in a few lines for a console: the ratio to the yardstick, a period
    that is not the data's, and the joint with the most variance out of reach."""
    n, lines = num_neurons, []
    ratio, yard = report["ratio_to_yardstick"], report["yardstick_rmse_rad"]
    if ratio is not None:
        lines.append(
            f"{ratio:.2f} x the yardstick: a least-squares bias + {n} harmonics of the "
            f"{report['yardstick_period_s']:.3f} s period reaches {yard:.4f} rad"
        )
    # Said where it costs the fit more than 1%: a period refined by a hair is not news.
    if report["yardstick_at_period_in_use_rad"] > 1.01 * yard:
        lines.append(
            f"the period in use, {report['period_s']:.4f} s, is not the data's: its "
            f"best fit reaches only {report['yardstick_at_period_in_use_rad']:.4f} rad"
        )
    key = f"variance_beyond_{n}_harmonics"
    beyond = {k: v[key] for k, v in report["per_joint"].items()}
    worst = max(beyond, key=beyond.get)
    if beyond[worst] > 0.01:
        lines.append(
            f"{100 * beyond[worst]:.1f}% of {worst}'s variance is not in harmonics "
            f"1-{n} of the period (higher harmonics, noise or drift), out of reach of "
            f"{n} neurons a joint (metrics.json: per_joint)"
        )
    return lines
