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
- ``enac_M<m>``: sampled eNAC with ``m`` episodes a particle.

The ratio ``generation / fitness`` is the issue's target (<= 3 at 4096 particles).
Results go to ``benchmarks/results/generation_<backend>_<device>.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _timing import time_jitted, write_result

import onn_jax as oj
from onn_jax import training as tr
from onn_jax.gaits import nao_walk, steady_cycles
from onn_jax.pso import PSOHyperparams


def variants(samples, episodes):
    out = {"none": {"estimator": "none"}, "exact": {"estimator": "exact"}}
    for k in samples:
        out[f"exact_K{k}"] = {"estimator": "exact", "fisher_samples": k}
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
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)

    gait = nao_walk(num_cycles=args.cycles + 2)  # steady cycles between transients
    t, y = (np.asarray(a, np.float64) for a in steady_cycles(gait, args.cycles))
    spec = oj.NetworkSpec.biped()
    base = tr.TrainConfig()
    bounds = tr.joint_bounds(spec, y, tr.frequency_bands(spec, base, t, y, gait.period))
    t32, y32 = jnp.asarray(t, jnp.float32), jnp.asarray(y, jnp.float32)
    has_edge = jnp.asarray(np.asarray(spec.incoming_edge()) >= 0, jnp.float32)
    mask = jnp.asarray(tr._stage_mask(spec, "all"))
    rows = []
    for size in args.sizes:
        states = tr._init_swarms(
            spec,
            tr._compiled_part(base),
            size,
            jax.random.key(0),
            bounds,
            t32,
            y32,
            mask,
            has_edge,
        )

        def fitness(position):
            return tr._swarm_fitness(spec, base, t32, y32, has_edge, position)

        fit = time_jitted(fitness, states.position, repeats=args.repeats)
        fit_s = fit["run_s_median"]
        row = {"kernel": "fitness", "particles": size, **fit, "ratio_to_fitness": 1.0}
        rows.append(row)
        print(row, flush=True)
        for name, fields in variants(args.samples, args.episodes).items():
            if name in args.skip:
                continue
            config = tr._compiled_part(dataclasses.replace(base, **fields))
            c3 = {"exact": 0.5, "enac": 0.25, "none": 0.0}[config.estimator]
            hp = PSOHyperparams.constriction(c3=c3 / (2 * config.sigma**2))

            def chunk(key, states, config=config, hp=hp):
                return tr._run_chunk(
                    spec,
                    config,
                    args.chunk,
                    key,
                    states,
                    hp,
                    bounds,
                    t32,
                    y32,
                    mask,
                    has_edge,
                )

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
    path = write_result(
        "generation",
        {
            "network": "biped, 6 joints x 3 neurons, d = 63",
            "steps": int(t.shape[0]),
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
