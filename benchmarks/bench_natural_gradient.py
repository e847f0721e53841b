"""Time per natural gradient of the biped network: exact (structured, dense) and eNAC.

The biped network (6 joints x 3 O-neurons, d = 63 parameters), float32, mean trajectory
``closed_form`` over ``--steps`` steps, teaching signal from another random network.
Kernels, each for one particle and for swarms of ``--sizes`` particles:

- ``exact_structured``: :func:`onn_jax.network_natural_gradient` (one Fisher block a
  joint);
- ``exact_dense``: :func:`onn_jax.exact_natural_gradient` on the same mean (a full
  ``jacfwd`` and a 63 x 63 Cholesky);
- ``enac_M64`` and ``enac_M630``: :func:`onn_jax.enac_natural_gradient` with
  ``M = d + 1`` and ``10 d`` sampled episodes;
- ``fitness``: the RMSE of ``closed_form`` alone, for the ratio.

Swarms are walked in chunks of ``--batch-size`` particles (``lax.map``) so the
per-particle Jacobians and episodes fit in memory. ``--max-size KERNEL=N`` skips sizes
above N for a kernel (the eNAC with 630 episodes is ``O(M T J d)`` a particle). Results
go to ``benchmarks/results/natural_gradient_<backend>_<device>.json``.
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

SIGMA = 0.1
DAMPING = 1e-4


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[1, 256, 1024, 4096, 16384, 65536]
    )
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument(
        "--max-size",
        nargs="*",
        default=["exact_dense=4096", "enac_M64=4096", "enac_M630=256"],
        help="KERNEL=N pairs: largest swarm to time for that kernel",
    )
    parser.add_argument("--out", default=None, help="results directory")
    args = parser.parse_args(argv)
    max_size = {k: int(v) for k, v in (item.split("=") for item in args.max_size)}

    spec = oj.NetworkSpec.biped()
    t = oj.network.time_grid(spec, args.steps)
    target = oj.closed_form(spec, oj.init_params(jax.random.key(1), spec), t)
    d = spec.num_params

    def mean(theta):
        return oj.closed_form(spec, oj.unravel_params(spec, theta), t)

    bs = args.batch_size
    kernels = {
        "fitness": lambda th: jnp.sqrt(jnp.mean((mean(th) - target) ** 2, (-2, -1))),
        "exact_structured": lambda th: oj.natural_gradient.network_natural_gradient(
            spec, th, target, SIGMA, DAMPING, t=t, batch_size=bs
        ),
        "exact_dense": lambda th: oj.exact_natural_gradient(
            mean, th, target, SIGMA, DAMPING, batch_size=bs
        ),
        "enac_M64": lambda th: oj.enac_natural_gradient(
            jax.random.key(2), mean, th, target, SIGMA, d + 1, batch_size=bs
        ),
        "enac_M630": lambda th: oj.enac_natural_gradient(
            jax.random.key(2), mean, th, target, SIGMA, 10 * d, batch_size=bs
        ),
    }
    rows = []
    for size in args.sizes:
        batch = () if size == 1 else (size,)
        theta = oj.ravel_params(oj.init_params(jax.random.key(0), spec, batch))
        for name, fn in kernels.items():
            if size > max_size.get(name, size):
                continue
            timing = time_jitted(fn, theta, repeats=args.repeats)
            per = timing["run_s_median"] / size
            rows.append(
                {
                    "kernel": name,
                    "particles": size,
                    "seconds_per_particle": per,
                    **timing,
                }
            )
            print(
                f"{name:17s} P={size:6d} compile {timing['compile_s']:6.2f}s run "
                f"{timing['run_s_median'] * 1e3:10.2f} ms  "
                f"{per * 1e6:9.2f} us/particle",
                flush=True,
            )
    fitness = {
        r["particles"]: r["run_s_median"] for r in rows if r["kernel"] == "fitness"
    }
    for r in rows:
        r["ratio_to_fitness"] = r["run_s_median"] / fitness[r["particles"]]
    path = write_result(
        "natural_gradient",
        {
            "network": "biped, 6 joints x 3 neurons, d = 63, float32",
            "steps": args.steps,
            "sigma": SIGMA,
            "damping": DAMPING,
            "batch_size": bs,
            "results": rows,
        },
        args.out,
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
