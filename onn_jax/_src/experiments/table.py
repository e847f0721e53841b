"""Table II's criteria and outputs from a comparison's runs.

For each seed, over the patterns (``A`` a pattern's amplitude): the convergence time
(first epoch whose training error is at most ``rel_threshold A``), the convergence
rate (share of runs that converge), the average training error over the budget and
the average testing error of the frozen generator (the definitions in full are in
:mod:`onn_jax.experiments.compare`); tables give the mean and the standard deviation
across seeds. The harmonic reach of a pattern, whether a bias and ``N`` harmonics of
its period are within the acceptable error, says which patterns ``N`` oscillators
can learn at all.
"""

from __future__ import annotations

import csv
import dataclasses
import os

import numpy as np

from onn_jax._src.atomic import replacing, write_json
from onn_jax._src.experiments.compare import (
    EPOCH_UNIT,
    PAPER_TABLE,
    CompareConfig,
    Comparison,
    LearnerRun,
    PatternBatch,
    sized_neurons,
)


def criteria(run: LearnerRun, amplitude, rel_threshold: float) -> dict:
    """The four criteria of Table II for one seed (see the module docstring)."""
    thr = rel_threshold * np.asarray(amplitude)[:, None]
    ok = np.asarray(run.curve) <= thr
    converged = ok.any(axis=1)
    first = np.where(converged, ok.argmax(axis=1) + 1, -1)
    test = np.asarray(run.test_error)
    return {
        "convergence_time": float(first[converged].mean()) if converged.any() else None,
        "convergence_rate": float(converged.mean()),
        "training_error": float(np.nanmean(run.curve)),
        "testing_error": float(np.nanmean(test)),
        "testing_error_rel": float(np.nanmean(test / np.asarray(amplitude))),
        "test_pass_rate": float(np.mean(test <= rel_threshold * np.asarray(amplitude))),
        "wall_time_s": run.wall_time,
        "first_epoch": first,
        "converged": converged,
    }


def _criteria_per_seed(result: Comparison) -> dict:
    """``{method: [criteria of each seed's run]}``."""
    amp, thr = result.batch.amplitude, result.config.rel_threshold
    return {m: [criteria(r, amp, thr) for r in runs] for m, runs in result.runs.items()}


def summary(result: Comparison, per_run: dict | None = None) -> dict:
    """``{method: {criterion: {"mean", "std", "per_seed"}}}``; ``per_run`` is
    :func:`_criteria_per_seed` of ``result`` when the caller has it already."""
    per_run = _criteria_per_seed(result) if per_run is None else per_run
    rows = {}
    for method, per_seed in per_run.items():
        row = {
            "epoch": EPOCH_UNIT[method],
            "parameters": max(r.num_params for r in result.runs[method]),
        }
        for name in (
            "convergence_time",
            "convergence_rate",
            "training_error",
            "testing_error",
            "testing_error_rel",
            "test_pass_rate",
            "wall_time_s",
        ):
            vals = [c[name] for c in per_seed]
            good = [v for v in vals if v is not None]
            centre = np.mean
            if name == "wall_time_s" and len(good) > 1:
                # The first seed's run compiles: the others' median is the run time.
                good, centre = good[1:], np.median
            row[name] = {
                "mean": float(centre(good)) if good else None,
                "std": float(np.std(good)) if good else None,
                "per_seed": vals,
            }
        rows[method] = row
    return rows


def harmonic_reach(batch: PatternBatch, num_harmonics: int, rel_threshold: float):
    """Per pattern, whether the least-squares bias + ``num_harmonics`` harmonics fit
    (:func:`onn_jax.fitness.harmonic_fit`) is within the acceptable error: a learner
    of that many near-sinusoidal oscillators can hardly do better. ``(P,)`` bool."""
    from onn_jax._src.fitness import harmonic_fit

    n = batch.table.y.shape[-1]
    out = []
    for p in range(len(batch.names)):
        period = float(batch.table.period[p])
        t = np.arange(n) / n * period
        _, err = harmonic_fit(t, np.asarray(batch.table.y[p]), period, num_harmonics)
        out.append(err[0] <= rel_threshold * batch.amplitude[p])
    return np.asarray(out)


def _fmt(cell, scale=1.0, digits=3, pct=False):
    if cell["mean"] is None:
        return "n/a"
    m, s = cell["mean"] * scale, cell["std"] * scale
    if pct:
        return f"{m:.0f}% ± {s:.0f}"
    return f"{m:.{digits}g} ± {s:.2g}"


def markdown_table(
    rows: dict, config: CompareConfig, num_patterns: int, reach: float | None = None,
    auto: tuple[int, float] | None = None,
) -> str:  # fmt: skip
    """Table II's layout, ours then the paper's. ``reach``: the share of patterns
    within reach of a bias plus ``num_oscillators`` harmonics; ``auto``: the neurons
    of ``onn_ngpso_auto`` and the share within reach of as many harmonics."""
    lines = [
        f"{num_patterns} patterns x {config.seeds} seeds; acceptable error "
        f"{config.rel_threshold:g} x amplitude; mean ± std across seeds.",
    ]
    if reach is not None:
        lines.append(
            f"A least-squares bias + {config.num_oscillators} harmonics is within the "
            f"acceptable error on {reach:.0%} of the patterns."
        )
    if auto is not None:
        lines.append(
            f"onn_ngpso_auto has {auto[0]} neurons a pattern, chosen from the data; "
            f"a bias + {auto[0]} harmonics is within the acceptable error on "
            f"{auto[1]:.0%} of the patterns. The ONN rows but the last two start "
            "uniformly in their boxes, as in the paper; the last two start one "
            "particle at the least-squares harmonic fit."
        )
    lines += [
        "",
        "| method | parameters a pattern | epoch | convergence time (epochs) | "
        "convergence rate | "
        "average training error (rad) | testing error (rad) | "
        "testing error / amplitude | "
        + (
            "wall time a seed, compile excluded (s) |"
            if config.seeds > 1
            else "wall time, compile included (s) |"
        ),
        "|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for method, row in rows.items():
        lines.append(
            f"| {method} | {row.get('parameters') or 'n/a'} | {row['epoch']} | "
            f"{_fmt(row['convergence_time'])} | "
            f"{_fmt(row['convergence_rate'], 100, pct=True)} | "
            f"{_fmt(row['training_error'])} | {_fmt(row['testing_error'])} | "
            f"{_fmt(row['testing_error_rel'])} | {_fmt(row['wall_time_s'])} |"
        )
    lines += [
        "",
        "The paper's Table II (its units):",
        "",
        "| method | convergence time | convergence rate | training error | "
        "testing error |",
        "|---|---:|---:|---:|---:|",
    ]
    for method, p in PAPER_TABLE.items():
        lines.append(
            f"| {method} | {p['time']:g} | {p['rate'] * 100:.0f}% | {p['train']:g} | "
            f"{p['test']:g} |"
        )
    return "\n".join(lines) + "\n"


def write_outputs(result: Comparison, out: str, command: str = "") -> dict:
    """Write ``table.md``, ``table.json``, ``per_pattern.csv`` and ``curves.png``."""
    from onn_jax._src.figures import plot_compare_curves

    os.makedirs(out, exist_ok=True)
    per_run = _criteria_per_seed(result)
    rows = summary(result, per_run)
    batch, config = result.batch, result.config
    reach = harmonic_reach(batch, config.num_oscillators, config.rel_threshold)
    auto = None
    if "onn_ngpso_auto" in rows:
        n_auto = sized_neurons(batch, config)
        share = harmonic_reach(batch, n_auto, config.rel_threshold).mean()
        auto = (n_auto, float(share))
    with replacing(os.path.join(out, "table.md")) as tmp, open(tmp, "w") as f:
        if command:
            f.write(f"Command: `{command}`\n\n")
        f.write(
            markdown_table(rows, config, len(batch.names), float(reach.mean()), auto)
        )
    payload = {
        "command": command,
        "config": dataclasses.asdict(config),
        "num_patterns": len(batch.names),
        "harmonic_reach": float(reach.mean()),
        "results": rows,
        "paper_table_ii": PAPER_TABLE,
    }
    write_json(os.path.join(out, "table.json"), payload)
    path = os.path.join(out, "per_pattern.csv")
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "method",
                "seed",
                "pattern",
                "kind",
                "amplitude",
                "converged",
                "convergence_epoch",
                "training_error",
                "testing_error",
                "harmonic_reach",
            ]
        )
        for method, runs in result.runs.items():
            for s, (run, c) in enumerate(zip(runs, per_run[method], strict=True)):
                for p, name in enumerate(batch.names):
                    w.writerow(
                        [
                            method,
                            s,
                            name,
                            batch.kinds[p],
                            f"{batch.amplitude[p]:.6g}",
                            int(c["converged"][p]),
                            int(c["first_epoch"][p]),
                            f"{np.mean(run.curve[p]):.6g}",
                            f"{run.test_error[p]:.6g}",
                            int(reach[p]),
                        ]
                    )
    curves = {
        m: np.stack([r.curve / batch.amplitude[:, None] for r in runs])
        for m, runs in result.runs.items()
    }
    plot_compare_curves(
        curves,
        {m: EPOCH_UNIT[m] for m in curves},
        config.rel_threshold,
        os.path.join(out, "curves.png"),
    )
    return payload
