"""Scaling curves from ``results/scaling_*.json`` (``bench_scaling.py``) as PNGs.

One figure a sweep, every device found in the results on it:

- ``scaling_particles.png``: neuron-steps/s against particles, with each device's
  float32 compute roof (the issue's figures: about 1e10 neuron-steps/s for the 2-core
  CPU, 1e12 for an H100) drawn as a horizontal line, and XLA's planned temporary
  memory against particles (sizes that were compiled only included);
- ``scaling_steps.png`` and ``scaling_neurons.png``: run time against steps and
  against neurons a joint at a fixed swarm;
- ``scaling_ng_params.png``: microseconds a particle of the exact natural gradient
  against the parameter count d, with ``d^2`` and ``d^3`` reference slopes through the
  dense solve's first point.

    python benchmarks/plot_scaling.py [--results benchmarks/results]
"""

from __future__ import annotations

import argparse
import glob
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

# Float32 compute roofs in neuron-steps/s (issue 8's figures for these machines).
ROOF = {"cpu": 1e10, "gpu": 1e12}
STYLE = {"fitness": "-o", "simulate_rmse": "--s", "simulate_fitness": ":^"}


def load(directory):
    runs = []
    for path in sorted(glob.glob(os.path.join(directory, "scaling_*.json"))):
        with open(path) as f:
            data = json.load(f)
        env = data["environment"]
        label = env["device_kind"] if env["backend"] == "gpu" else "CPU, 2 cores"
        runs.append((label, env["backend"], data["results"]))
    return runs


def legend(ax):
    """A legend, or a note where the results had no rows for this figure."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no results", transform=ax.transAxes, ha="center")


def finish(fig, ax, out, xlabel, ylabel, xbase=10):
    """Log-log axes, labels, grid and legend; save ``fig`` to ``out`` and close it."""
    ax.set_xscale("log", base=xbase)
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    legend(ax)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def rows_of(results, sweep, kernel):
    return [r for r in results if r["sweep"] == sweep and r["kernel"] == kernel]


def plot_particles(runs, out):
    fig, (ax, mem) = plt.subplots(1, 2, figsize=(11, 4.2))
    for label, backend, results in runs:
        for kernel, style in STYLE.items():
            rows = rows_of(results, "particles", kernel)
            timed = [r for r in rows if "neuron_steps_per_s" in r]
            if timed:
                ax.plot(
                    [r["particles"] for r in timed],
                    [r["neuron_steps_per_s"] for r in timed],
                    style,
                    label=f"{kernel}, {label}",
                )
            planned = [r for r in rows if "temp_bytes" in r]
            if planned:
                mem.plot(
                    [r["particles"] for r in planned],
                    [r["temp_bytes"] / 2**30 for r in planned],
                    style,
                    label=f"{kernel}, {label}",
                )
        ax.axhline(ROOF[backend], color="gray", lw=1)
        ax.annotate(
            f"float32 roof, {label}",
            (1, ROOF[backend]),
            xycoords=("axes fraction", "data"),
            ha="right",
            va="bottom",
            fontsize=7,
            color="gray",
        )
    for a in (ax, mem):
        a.set_xscale("log", base=2)
        a.set_yscale("log")
        a.set_xlabel("particles (networks of 6 joints x 3 neurons), 1000 steps")
        a.grid(alpha=0.3)
    ax.set_ylabel("neuron-steps / s")
    mem.set_ylabel("XLA temporary memory (GiB)")
    legend(ax)
    legend(mem)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def plot_fixed(runs, sweep, key, xlabel, out):
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for label, _, results in runs:
        for kernel, style in STYLE.items():
            rows = rows_of(results, sweep, kernel)
            if rows:
                ax.plot(
                    [r[key] for r in rows],
                    [r["run_s_median"] * 1e3 for r in rows],
                    style,
                    label=f"{kernel}, {label}, {rows[0]['particles']} particles",
                )
    finish(fig, ax, out, xlabel, "run time (ms)", xbase=2)


def plot_ng(runs, out):
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for label, _, results in runs:
        for kernel, style in (("ng_dense", "-o"), ("ng_structured", "--s")):
            rows = rows_of(results, "ng_params", kernel)
            if not rows:
                continue
            d = [r["num_params"] for r in rows]
            us = [r["us_per_particle"] for r in rows]
            ax.plot(d, us, style, label=f"{kernel}, {label}")
            if kernel == "ng_dense":
                for power, ls in ((2, ":"), (3, "-.")):
                    ax.plot(
                        d,
                        [us[0] * (x / d[0]) ** power for x in d],
                        ls,
                        color="gray",
                        lw=1,
                        label=f"d^{power} slope" if label == runs[0][0] else None,
                    )
    finish(
        fig,
        ax,
        out,
        "parameters d (biped, 1 to 6 neurons a joint)",
        "exact natural gradient, us / particle",
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = os.path.join(os.path.dirname(__file__), "results")
    parser.add_argument("--results", default=here)
    args = parser.parse_args(argv)
    runs = load(args.results)
    if not runs:
        raise SystemExit(f"no scaling_*.json in {args.results}: run bench_scaling.py")
    d = args.results
    plot_particles(runs, os.path.join(d, "scaling_particles.png"))
    plot_fixed(runs, "steps", "steps", "steps", os.path.join(d, "scaling_steps.png"))
    plot_fixed(
        runs,
        "neurons",
        "neurons_per_joint",
        "neurons a joint (1000 steps)",
        os.path.join(d, "scaling_neurons.png"),
    )
    plot_ng(runs, os.path.join(d, "scaling_ng_params.png"))
    print(f"wrote scaling_*.png in {d}")


if __name__ == "__main__":
    main()
