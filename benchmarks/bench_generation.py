"""Cost of one NG-PSO generation against one swarm fitness evaluation, in one run.

The training loop of :func:`onn_jax.train` (six per-joint swarms of ``P`` particles,
together ``P`` biped networks; ``--cycles`` steady cycles of the built-in gait at 100
samples a cycle, 10 by default for the issue's 1000 steps, float32). A generation is
one iteration of the compiled chunk: the PSO move (with the natural-gradient term of
Eq. 8 where the estimator has one), the swarm fitness of the moved particles, and the
personal and global bests. It is timed as a chunk of
``--chunk`` iterations divided by ``--chunk``, against the swarm fitness alone on the
same positions (the closed form of Eq. 11 and its RMSE, every joint):

- ``none``: plain PSO (c3 = 0), the floor of the loop's own cost;
- ``exact``: the exact per-joint Gauss-Newton natural gradient over all T steps;
- ``exact_K<k>``: the same from ``k`` stratified steps (``TrainConfig.fisher_samples``,
  :func:`onn_jax.natural_gradient.stratified_steps`), sums scaled by ``T / k``;
- ``enac_M<m>``: sampled eNAC with ``m`` episodes a particle;
- with ``--fused``, ``exact_fused`` and ``exact_K<k>_fused``: the exact ones with the
  fused Pallas kernel (``TrainConfig.ng_kernel``; only on a GPU, elsewhere they would
  be the XLA path again).

The ratio ``generation / fitness`` is the issue's target (<= 3 at 4096 particles).
With ``--peers``, an ``evosax_pso`` row times a chunk of evosax's PSO generations on
the same gait and ``P`` networks (one swarm of ``P`` particles of 63 dimensions, the
peer of ``bench_time_to_target.py``), against the same fitness.
Results go to ``benchmarks/results/generation_<backend>_<device>.json``
(``generation_T<steps>_...`` for other than 10 cycles).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import jax

sys.path.insert(0, os.path.dirname(__file__))
from _problem import evosax_pso, flat_box, gait_problem
from _timing import time_jitted, write_result

from onn_jax import training as tr


def variants(samples, episodes, fused=False):
    # The exact variants through XLA, the "_fused" ones through the Pallas kernel.
    xla = {"estimator": "exact", "ng_kernel": "xla"}
    out = {"none": {"estimator": "none"}, "exact": xla}
    for k in samples:
        out[f"exact_K{k}"] = {**xla, "fisher_samples": k}
    if fused:
        for name in [k for k in out if k.startswith("exact")]:
            out[f"{name}_fused"] = {**out[name], "ng_kernel": "fused"}
    for m in episodes:
        out[f"enac_M{m}"] = {"estimator": "enac", "num_episodes": m}
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--samples", type=int, nargs="*", default=[16, 32, 64])
    parser.add_argument("--episodes", type=int, nargs="*", default=[])
    parser.add_argument(
        "--skip",
        nargs="*",
        default=[],
        help="variants to leave out (the exact estimator over all steps needs "
        "J x P x 11 x T floats: 69 GB at 262144 particles)",
    )
    parser.add_argument("--cycles", type=int, default=10, help="gait cycles")
    parser.add_argument("--chunk", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--peers", action="store_true", help="also time evosax's PSO generations"
    )
    parser.add_argument(
        "--fused", action="store_true", help="also the fused natural-gradient kernel"
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    if args.fused and jax.default_backend() != "gpu":
        parser.error("--fused times the Pallas kernel, which runs only on a GPU")

    problem = gait_problem(args.cycles)
    spec, base = problem.spec, tr.TrainConfig()
    rows = []
    for size in args.sizes:
        states = problem.init(base, size, jax.random.key(0))

        def fitness(position):
            return problem.fitness(base, position)

        fit = time_jitted(fitness, states.position, repeats=args.repeats)
        fit_s = fit["run_s_median"]
        row = {"kernel": "fitness", "particles": size, **fit, "ratio_to_fitness": 1.0}
        rows.append(row)
        print(row, flush=True)
        for name, fields in variants(args.samples, args.episodes, args.fused).items():
            if name in args.skip:
                continue
            config = dataclasses.replace(base, **fields)

            def chunk(key, states, config=config):
                return problem.chunk(config, args.chunk, key, states)

            res = time_jitted(chunk, jax.random.key(1), states, repeats=args.repeats)
            per_gen = res["run_s_median"] / args.chunk
            row = {
                "kernel": name,
                "particles": size,
                **fields,
                **res,
                "generation_s": per_gen,
                "ratio_to_fitness": per_gen / fit_s,
            }
            rows.append(row)
            print(row, flush=True)
        if args.peers:
            box = flat_box(spec, problem.bounds)
            start, chunk = evosax_pso(spec, problem.t, problem.y, box, size, args.chunk)
            state = start(jax.random.key(0))
            res = time_jitted(chunk, state, jax.random.key(1), repeats=args.repeats)
            per_gen = res["run_s_median"] / args.chunk
            row = {
                "kernel": "evosax_pso",
                "particles": size,
                **res,
                "generation_s": per_gen,
                "ratio_to_fitness": per_gen / fit_s,
            }
            rows.append(row)
            print(row, flush=True)
    steps = int(problem.t.shape[0])
    path = write_result(
        # The 1000 steps keep the plain name; other lengths are tagged.
        "generation" if steps == 1000 else f"generation_T{steps}",
        {
            "network": "biped, 6 joints x 3 neurons, d = 63",
            "steps": steps,
            "chunk": args.chunk,
            "note": "generation_s = chunk time / chunk; ratio_to_fitness against the "
            "swarm fitness of the same positions in the same run",
            "results": rows,
        },
        args.out,
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
