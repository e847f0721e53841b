"""Compile time of the particles-minor swarm fitness against steps and particles, the
mean over T as one reduction (``whole``) and in blocks (``blocked``).

Off the CPU :func:`onn_jax.fitness.closed_form_fitness` and training's swarm fitness
(``swarm_fitness``) lay out the outputs ``(T, J, P)`` and take the mean of the
squared error over T. On an H200, XLA compiled that one reduction at 65536 particles in
0.83 s for 250 steps and not within two minutes for 1000; the library now sums it
:data:`onn_jax.fitness.TIME_BLOCK` steps a kernel (:func:`onn_jax.fitness.
time_blocked_mean_square`). Each case runs in its own process under ``--timeout``
seconds, so that a compile that does not end costs only its box; a case past it is
recorded with ``timed_out``. Rows: kernel, variant, particles, steps, compile and run
time (``_timing.time_jitted``), neuron-steps/s.

    python benchmarks/bench_fitness_compile.py [--cases fitness:blocked:65536:1000 ...]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))

DEFAULT_CASES = [
    "fitness:whole:65536:250",
    "fitness:whole:65536:1000",
    "fitness:blocked:65536:1000",
    "fitness:blocked:65536:4000",
    "fitness:whole:262144:1000",
    "fitness:blocked:262144:1000",
    "fitness:blocked:1048576:1000",
    "train:blocked:65536:1000",
]


def run_case(kernel: str, variant: str, particles: int, steps: int) -> dict:
    """One case in this process: compile and time it, return its row."""
    import jax
    import jax.numpy as jnp
    from _timing import time_jitted

    import onn_jax as oj
    from onn_jax._src import fitness
    from onn_jax._src.training import step
    from onn_jax._src.training.config import TrainConfig
    from onn_jax._src.training.problem import Problem
    from onn_jax._src.training.step import swarm_fitness

    if variant == "whole":  # one reduction over T, however long
        fitness.time_blocked_mean_square = functools.partial(
            fitness.time_blocked_mean_square, block=steps
        )
        step.time_blocked_mean_square = fitness.time_blocked_mean_square
    spec = oj.NetworkSpec.biped()
    t = oj.network.time_grid(spec, steps)
    y = oj.closed_form(spec, oj.init_params(jax.random.key(1), spec), t)
    params = oj.init_params(jax.random.key(0), spec, (particles,))
    if kernel == "fitness":

        def fn(p):
            return fitness.closed_form_fitness(spec, p, t, y)

        arg = params
    else:
        has_edge = jnp.asarray([float(e >= 0) for e in spec.incoming_edge()])
        settings = TrainConfig(num_particles=particles).settings()
        problem = Problem(None, t, y, has_edge, None, None, None)

        def fn(p):
            return swarm_fitness(spec, settings, problem, p)

        b = 3 * spec.neurons_per_joint + 2
        arg = jax.random.uniform(jax.random.key(2), (spec.num_joints, particles, b))
    timing = time_jitted(fn, arg, repeats=3)
    neuron_steps = particles * steps * spec.num_neurons
    return {
        **timing,
        "neuron_steps": neuron_steps,
        "neuron_steps_per_s": neuron_steps / timing["run_s_median"],
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cases",
        nargs="+",
        default=DEFAULT_CASES,
        help="KERNEL:VARIANT:PARTICLES:STEPS, kernel fitness or train, variant "
        "whole or blocked",
    )
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds a case")
    parser.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    if args.worker:
        kernel, variant, particles, steps = args.worker
        print(json.dumps(run_case(kernel, variant, int(particles), int(steps))))
        return

    from _timing import write_result

    rows = []
    for case in args.cases:
        kernel, variant, particles, steps = case.split(":")
        row = {
            "kernel": kernel,
            "variant": variant,
            "particles": int(particles),
            "steps": int(steps),
        }
        start = time.perf_counter()
        try:
            done = subprocess.run(
                [sys.executable, __file__, "--worker", *case.split(":")],
                capture_output=True,
                text=True,
                timeout=args.timeout,
            )
            if done.returncode == 0:
                row.update(json.loads(done.stdout.strip().splitlines()[-1]))
            else:
                row["error"] = done.stderr[-2000:]
        except subprocess.TimeoutExpired:
            row["timed_out"] = True
        row["process_s"] = time.perf_counter() - start
        rows.append(row)
        print(
            f"{kernel:8s} {variant:8s} P={row['particles']:8d} T={row['steps']:5d} "
            + (
                f"compile {row['compile_s']:6.2f}s {row['neuron_steps_per_s']:.3e}"
                " neuron-steps/s"
                if "compile_s" in row
                else ("timed out" if row.get("timed_out") else "failed")
            )
            + f" ({row['process_s']:.1f} s in all)",
            flush=True,
        )
        path = write_result(
            "fitness_compile",
            {
                "network": "biped (6 joints x 3 neurons), float32",
                "timeout_s": args.timeout,
                "block": "onn_jax.fitness.TIME_BLOCK steps a kernel (blocked)",
                "results": rows,
            },
            args.out,
        )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
