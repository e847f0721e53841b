"""Throughput of batched closed-loop biped rollouts: MJX against MuJoCo's C engine.

The planar biped of :mod:`onn_jax.sim.model` under the project's walking controller
(:func:`onn_jax.sim.walker_params`, feedback gains on), ``--steps`` control
steps of ``substeps`` physics steps each, ``B`` rollouts at once. Physics steps per
second = ``B * steps * substeps / run time``. MJX is timed with compile apart
(:func:`_timing.time_jitted`); the C engine (``mujoco.rollout`` on all host threads
with the same jitted controller) only on CPU machines and up to ``--cpu-max``.
``--impl jax warp`` times MJX's JAX and Warp implementations (the ``warp`` extra;
Warp is built for NVIDIA GPUs and runs on a CPU too) in the same run, row by row.
Results go to ``benchmarks/results/mjx_<backend>_<device>.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(__file__))
from _timing import write_result

import onn_jax as oj
from onn_jax.sim import (
    BipedConfig,
    RolloutConfig,
    make_biped,
    rollout,
    walker_params,
)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 64, 256])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--cpu-max", type=int, default=256)
    parser.add_argument("--solver", choices=("Newton", "CG"), default="Newton")
    parser.add_argument("--iterations", type=int, default=None, help="solver")
    parser.add_argument("--ls-iterations", type=int, default=None)
    parser.add_argument(
        "--impl", nargs="+", choices=("jax", "warp"), default=["jax"],
        help="MJX implementations to time, each at every size",
    )  # fmt: skip
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)

    spec = oj.NetworkSpec.biped()
    params, gains = walker_params()
    solver = {"iterations": args.iterations, "ls_iterations": args.ls_iterations}
    model = BipedConfig(
        solver=args.solver, **{k: v for k, v in solver.items() if v is not None}
    )
    config = RolloutConfig(model=model)
    start_pose = oj.closed_form(spec, params, jnp.zeros(1))[0]
    sub = config.model.substeps
    rows = []
    for impl in args.impl:
        try:
            biped = make_biped(start_pose, config, impl=impl)
        except ValueError as err:  # Warp absent, or no GPU for it
            print(f"impl {impl}: {err}", flush=True)
            rows.append({"backend_engine": "mjx", "impl": impl, "error": str(err)})
            continue
        rows += _time_sizes(args, biped, spec, params, gains, config, impl)
    path = write_result(
        "mjx",
        {
            "model": "planar NAO-sized biped, 9 dof, feet-only contacts",
            "timestep_s": config.model.timestep,
            "substeps": sub,
            "solver": f"{config.model.solver}, {config.model.iterations} iterations, "
            f"{config.model.ls_iterations} line-search iterations",
            "results": rows,
        },
        args.out,
    )
    print(f"wrote {path}")


def _time_sizes(args, biped, spec, params, gains, config, impl) -> list[dict]:
    """MJX rows of one implementation at every size (and the C engine's, once)."""
    sub = config.model.substeps
    rows = []
    for size in args.sizes:
        batch_p = jax.tree.map(
            lambda x, n=size: jnp.broadcast_to(x, (n,) + x.shape), params
        )
        batch_g = jax.tree.map(
            lambda x, n=size: jnp.broadcast_to(x, (n,) + x.shape), gains
        )
        start = time.perf_counter()
        jax.block_until_ready(
            rollout(biped, spec, batch_p, args.steps, batch_g, config=config)
        )
        first = time.perf_counter() - start
        runs = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            metrics = jax.block_until_ready(
                rollout(biped, spec, batch_p, args.steps, batch_g, config=config)
            )
            runs.append(time.perf_counter() - start)
        run_s = min(runs)
        row = {
            "backend_engine": "mjx",
            "impl": impl,
            "rollouts": size,
            "control_steps": args.steps,
            "physics_steps_per_s": size * args.steps * sub / run_s,
            "compile_plus_first_run_s": first,
            "run_s": runs,
            "alive_share": float(jnp.mean(~metrics.fell)),
        }
        rows.append(row)
        print(row, flush=True)
        on_cpu = jax.default_backend() == "cpu" and impl == args.impl[0]
        if on_cpu and size <= args.cpu_max:
            start = time.perf_counter()
            rollout(
                biped, spec, batch_p, args.steps, batch_g, config=config, engine="cpu"
            )
            run_s = time.perf_counter() - start
            row = {
                "backend_engine": "mujoco_c",
                "rollouts": size,
                "control_steps": args.steps,
                "physics_steps_per_s": size * args.steps * sub / run_s,
                "run_s": [run_s],
                "threads": os.cpu_count(),
            }
            rows.append(row)
            print(row, flush=True)
    return rows


if __name__ == "__main__":
    main()
