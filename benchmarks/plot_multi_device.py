"""Scaling efficiency from ``results/multi_device_*.json`` (``bench_multi_device.py``).

One PNG a results file, ``multi_device_<mode>_<backend>_<device>.png``: weak-scaling
efficiency ``t_1 / t_n`` (left) and strong-scaling efficiency ``t_1 / (n t_n)``
(right) against the device count, one line a workload, with the issue's 90% goal.

    python benchmarks/plot_multi_device.py [--results benchmarks/results]
"""

from __future__ import annotations

import argparse
import glob
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def plot(path: str) -> str:
    with open(path) as f:
        data = json.load(f)
    env = data["environment"]
    host = f", {data['host_devices']} XLA host devices" if data["host_devices"] else ""
    card = env["device_kind"] if env["backend"] == "gpu" else f"CPU{host}"
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for ax, scaling in zip(axes, ("weak", "strong"), strict=True):
        for workload in sorted({r["workload"] for r in data["results"]}):
            rows = sorted(
                (
                    r
                    for r in data["results"]
                    if r["workload"] == workload and r["scaling"] == scaling
                ),
                key=lambda r: r["devices"],
            )
            if rows:
                size = rows[0]["size"]  # the one-device row's
                each = "in all" if scaling == "strong" else "a device"
                label = f"{workload} ({size} {each})"
                ax.plot(
                    [r["devices"] for r in rows],
                    [100 * r["efficiency"] for r in rows],
                    "-o",
                    label=label,
                )
        ax.axhline(90, color="k", ls="--", lw=0.8, label="goal 90%")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("devices")
        ax.set_title(f"{scaling} scaling")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("efficiency (%)")
    fig.suptitle(f"{data['mode']} mode, {card}", fontsize=9)
    fig.tight_layout()
    out = os.path.splitext(path)[0] + ".png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.path.join(os.path.dirname(__file__), "results")
    parser.add_argument("--results", default=default)
    args = parser.parse_args(argv)
    for path in sorted(glob.glob(os.path.join(args.results, "multi_device_*.json"))):
        print("wrote", plot(path))


if __name__ == "__main__":
    main()
