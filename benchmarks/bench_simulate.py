"""Throughput of ``simulate`` (Eq. 1-3, lax.scan) and ``closed_form`` (Eq. 11).

The biped network (6 joints x 3 O-neurons), float32, ``--steps`` Euler steps, swarms of
``--sizes`` particles. For each of the two, two outputs are timed: the full ``(P, T,
6)`` trajectories, and the RMSE against a reference trajectory (what a fitness needs;
nothing of size P T leaves the kernel). A fifth kernel, ``fitness``, is
:func:`onn_jax.fitness.closed_form_fitness`, the swarm fitness that training calls,
which computes with time as the minor axis, and a sixth, ``simulate_fitness``, is
:func:`onn_jax.fitness.simulate_fitness`, the scan that sums the squared error in its
carry instead of storing the trajectory (``_unroll8``: eight steps a loop
iteration). On a GPU, ``simulate_fitness_pallas_b<block>`` is the fused Pallas kernel
of :mod:`onn_jax.fused` with ``block`` particles a program. Throughput is
neuron-steps per second, ``P T J N / run time``; compile
time is reported apart. Results go to
``benchmarks/results/simulate_<backend>_<device>.json``.

    python benchmarks/bench_simulate.py [--sizes 256 1024 ...] [--steps 1000]
"""

from __future__ import annotations

import argparse
import os
import sys

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(__file__))
from _timing import time_jitted, write_result

import onn_jax as oj
from onn_jax.fitness import closed_form_fitness, overall_rmse, simulate_fitness

# Naive lax.scan of this network, measured for the project before onn_jax existed.
REFERENCE_NEURON_STEPS = {"cpu (2 cores)": 4.4e7, "H100": 6.7e10}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[256, 1024, 4096, 16384, 65536]
    )
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None, help="results directory")
    args = parser.parse_args(argv)

    spec = oj.NetworkSpec.biped()
    t = oj.network.time_grid(spec, args.steps)
    target = oj.closed_form(spec, oj.init_params(jax.random.key(1), spec), t)

    def sim_full(p):
        return oj.simulate(spec, p, args.steps)

    def cf_full(p):
        return oj.closed_form(spec, p, t)

    def rmse(fn):
        return lambda p: jnp.sqrt(jnp.mean((fn(p) - target) ** 2, axis=(-2, -1)))

    def fitness(p):  # the swarm fitness of training: per-joint RMSE, time minor
        return overall_rmse(closed_form_fitness(spec, p, t, target))

    def sim_fitness(p):  # the squared error summed in the scan, no trajectory
        return overall_rmse(simulate_fitness(spec, p, target))

    def sim_fitness_unrolled(p):  # 8 steps a loop iteration, for the GPU's fusion
        return overall_rmse(simulate_fitness(spec, p, target, unroll=8))

    kernels = {
        "simulate_full": sim_full,
        "simulate_rmse": rmse(sim_full),
        "simulate_fitness": sim_fitness,
        "simulate_fitness_unroll8": sim_fitness_unrolled,
        "closed_form_full": cf_full,
        "closed_form_rmse": rmse(cf_full),
        "fitness": fitness,
    }
    if jax.default_backend() == "gpu":  # interpreted elsewhere: a check, not a speed
        from onn_jax._src.fused import simulate_fitness_fused

        for block in (128, 256):
            kernels[f"simulate_fitness_pallas_b{block}"] = lambda p, block=block: (
                overall_rmse(simulate_fitness_fused(spec, p, target, block=block))
            )
    rows = []
    for size in args.sizes:
        params = oj.init_params(jax.random.key(0), spec, (size,))
        work = size * args.steps * spec.num_neurons
        for name, fn in kernels.items():
            try:
                timing = time_jitted(fn, params, repeats=args.repeats)
            except Exception as err:  # a kernel that fails to lower is a result too
                rows.append({"kernel": name, "particles": size, "error": repr(err)})
                print(f"{name:18s} P={size:7d} failed: {err!r}"[:400], flush=True)
                continue
            rate = work / timing["run_s_median"]
            rows.append(
                {
                    "kernel": name,
                    "particles": size,
                    "neuron_steps": work,
                    "neuron_steps_per_s": rate,
                    **timing,
                }
            )
            print(
                f"{name:18s} P={size:7d} compile {timing['compile_s']:6.2f}s "
                f"run {timing['run_s_median'] * 1e3:9.2f} ms  "
                f"{rate:.3e} neuron-steps/s",
                flush=True,
            )
    path = write_result(
        "simulate",
        {
            "network": "biped, 6 joints x 3 neurons, float32",
            "steps": args.steps,
            "reference_naive_scan_neuron_steps_per_s": REFERENCE_NEURON_STEPS,
            "results": rows,
        },
        args.out,
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
