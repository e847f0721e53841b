"""Scaling of the swarm kernels: particles, steps, neurons per joint, and the natural
gradient's parameter count, with XLA's memory plan for every size.

Four sweeps on the current device, float32, the biped network unless varied:

- ``particles``: ``fitness`` (:func:`onn_jax.fitness.closed_form_fitness`, Eq. 11 and
  the per-joint RMSE, what training calls), ``simulate_rmse`` (the Euler scan of Eq.
  1-3, its stored trajectory and its RMSE) and ``simulate_fitness``
  (:func:`onn_jax.fitness.simulate_fitness`, the squared error summed in the scan) for
  ``--particles`` swarms at 1000 steps. Sizes above
  ``--run-max`` are compiled only: their memory plan is recorded, not their time (1M
  particles needs about 25 GB for the fitness, more than this CPU machine has).
- ``steps``: the same three kernels for ``--steps`` at ``--fixed`` particles.
- ``neurons``: the same for ``--neurons`` O-neurons a joint.
- ``ng_params``: one exact natural gradient a particle, dense (a ``jacfwd`` of the
  whole network, ``J^T J`` and a d x d Cholesky) and structured (one block a joint),
  for the biped with 1 to 6 neurons a joint (``d = 6 (3 N + 1) + 3``), over
  ``--ng-size`` particles. The model cost of the dense one is ``2 T J d^2`` flops
  for the Fisher and ``d^3 / 3`` for the solve.

Every row has the run time (median of ``--repeats`` after a warm-up), the compile time,
and ``argument_bytes``, ``output_bytes`` and ``temp_bytes`` from
``compiled.memory_analysis()``. Results go to
``benchmarks/results/scaling_<backend>_<device>.json``; ``plot_scaling.py`` draws them.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(__file__))
from _timing import memory_bytes, time_jitted, write_result

import onn_jax as oj
from onn_jax.fitness import closed_form_fitness, overall_rmse, simulate_fitness


def swarm_kernels(spec, steps):
    t = oj.network.time_grid(spec, steps)
    target = oj.closed_form(spec, oj.init_params(jax.random.key(1), spec), t)

    def fitness(p):
        return overall_rmse(closed_form_fitness(spec, p, t, target))

    def simulate_rmse(p):
        out = oj.simulate(spec, p, steps)
        return jnp.sqrt(jnp.mean((out - target) ** 2, axis=(-2, -1)))

    def sim_fitness(p):
        return overall_rmse(simulate_fitness(spec, p, target))

    return {
        "fitness": fitness,
        "simulate_rmse": simulate_rmse,
        "simulate_fitness": sim_fitness,
    }


def measure(sweep, spec, steps, size, repeats, run):
    rows = []
    params = jax.eval_shape(lambda: oj.init_params(jax.random.key(0), spec, (size,)))
    for name, fn in swarm_kernels(spec, steps).items():
        row = {
            "sweep": sweep,
            "kernel": name,
            "particles": size,
            "steps": steps,
            "neurons_per_joint": spec.neurons_per_joint,
            "neuron_steps": size * steps * spec.num_neurons,
        }
        if run:
            concrete = oj.init_params(jax.random.key(0), spec, (size,))
            timing = time_jitted(fn, concrete, repeats=repeats)
            row.update(timing)
            row["neuron_steps_per_s"] = row["neuron_steps"] / timing["run_s_median"]
        else:
            start = time.perf_counter()
            compiled = jax.jit(fn).lower(params).compile()
            row.update(compile_s=time.perf_counter() - start, **memory_bytes(compiled))
            row["compiled_only"] = True
        rows.append(row)
        rate = row.get("neuron_steps_per_s")
        print(
            f"{sweep:9s} {name:14s} P={size:8d} T={steps:5d} N={spec.neurons_per_joint}"
            f" compile {row['compile_s']:6.2f}s"
            f" temp {row.get('temp_bytes', 0) / 1e6:10.1f} MB"
            + (f"  {rate:.3e} neuron-steps/s" if rate else "  (compiled only)"),
            flush=True,
        )
    return rows


def ng_rows(neurons, steps, size, repeats):
    rows = []
    for n in neurons:
        spec = oj.NetworkSpec.biped(neurons_per_joint=n)
        t = oj.network.time_grid(spec, steps)
        y = oj.closed_form(spec, oj.init_params(jax.random.key(1), spec), t)
        theta = oj.ravel_params(oj.init_params(jax.random.key(0), spec, (size,)))
        d = spec.num_params

        def mean(th, spec=spec, t=t):
            return oj.closed_form(spec, oj.unravel_params(spec, th), t)

        kernels = {
            "ng_dense": lambda th, mean=mean, y=y: oj.exact_natural_gradient(
                mean, th, y, 0.1, 1e-4, batch_size=min(size, 64)
            ),
            "ng_structured": lambda th, spec=spec, y=y: (
                oj.natural_gradient.network_natural_gradient(
                    spec, th, y, 0.1, 1e-4, batch_size=min(size, 64)
                )
            ),
        }
        for name, fn in kernels.items():
            timing = time_jitted(fn, theta, repeats=repeats)
            row = {
                "sweep": "ng_params",
                "kernel": name,
                "particles": size,
                "steps": steps,
                "neurons_per_joint": n,
                "num_params": d,
                "model_flops_fisher": 2 * steps * spec.num_joints * d**2,
                "model_flops_solve": d**3 / 3,
                "us_per_particle": timing["run_s_median"] / size * 1e6,
                **timing,
            }
            rows.append(row)
            print(
                f"ng_params {name:14s} d={d:3d} "
                f"{row['us_per_particle']:10.1f} us/particle",
                flush=True,
            )
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--particles",
        type=int,
        nargs="*",
        default=[64, 256, 1024, 4096, 16384, 65536, 262144, 1048576],
    )
    parser.add_argument("--run-max", type=int, default=65536)
    parser.add_argument("--fixed", type=int, default=4096, help="particles")
    parser.add_argument(
        "--steps", type=int, nargs="*", default=[125, 250, 500, 1000, 2000, 4000]
    )
    parser.add_argument("--neurons", type=int, nargs="*", default=[1, 2, 3, 4, 6, 8])
    parser.add_argument("--ng-neurons", type=int, nargs="*", default=[1, 2, 3, 4, 6])
    parser.add_argument("--ng-size", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)

    biped = oj.NetworkSpec.biped()
    rows = []

    def save(complete):
        # Written after every size, so that a run cut short by a time box keeps what
        # it measured (``complete`` false until every sweep has run).
        return write_result(
            "scaling",
            {
                "network": "biped (6 joints), float32; 3 neurons a joint unless varied",
                "flops_per_neuron_step": 15,
                "complete": complete,
                "results": rows,
            },
            args.out,
        )

    for size in args.particles:
        rows += measure(
            "particles", biped, 1000, size, args.repeats, size <= args.run_max
        )
        save(False)
    for steps in args.steps:
        rows += measure("steps", biped, steps, args.fixed, args.repeats, True)
        save(False)
    for n in args.neurons:
        spec = oj.NetworkSpec.biped(neurons_per_joint=n)
        rows += measure("neurons", spec, 1000, args.fixed, args.repeats, True)
        save(False)
    if args.ng_neurons:
        rows += ng_rows(args.ng_neurons, 1000, args.ng_size, args.repeats)
    path = save(True)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
