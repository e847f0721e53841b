"""The exact per-joint natural gradient: the fused Pallas kernel against the XLA path.

One joint's swarm (the right hip pitch, which has an incoming edge, so its d is a
coordinate) of ``P`` particles drawn in training's box, on ``--cycles`` steady cycles
of the built-in gait (100 steps a cycle), for each of ``--stages``: ``neurons`` (the w,
v1 and v2 move, as training's neuron stage) and ``all`` (all 11 coordinates, where the
Fisher block is singular but for the damping: d's column is a sum of the v2 columns).
The XLA path is :func:`onn_jax.natural_gradient.joint_natural_gradient` vmapped over
the particles (``jax.jacfwd``, ``J^T J``, the unrolled solve); the kernel is
:func:`onn_jax.fused.joint_natural_gradient_fused`. Both float32, training's sigma and
damping. Each row has the compile and run times apart, the kernel's speed-up and its
agreement with the XLA path: the largest and the median over particles of ``|x_fused
- x_xla| / |x_xla|`` (Euclidean norms of the 11-vector steps), and each path's error
against the XLA path in float64 on the first ``--check`` particles. Results go to
``benchmarks/results/ng_kernel_<backend>_<device>.json``. On a CPU the kernel only
runs interpreted, which checks it and says nothing of its speed: use ``--interpret``
and small sizes there.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _problem import gait_problem
from _timing import time_jitted, write_result

from onn_jax._src import natural_gradient as ng
from onn_jax._src.fused import joint_natural_gradient_fused
from onn_jax._src.training.config import TrainConfig
from onn_jax._src.training.problem import stage_mask

JOINT = 3  # right hip pitch: an edge into it, so the d coordinate is live


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4096, 65536])
    parser.add_argument("--cycles", type=int, nargs="+", default=[2, 10])
    parser.add_argument("--block", type=int, default=128)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--interpret", action="store_true")
    parser.add_argument("--stages", nargs="+", default=["neurons", "all"])
    parser.add_argument(
        "--check", type=int, default=256, help="particles checked against float64"
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    if not args.interpret and jax.default_backend() != "gpu":
        parser.error("the kernel runs only on a GPU; pass --interpret elsewhere")

    config = TrainConfig()
    sigma, damping = config.sigma, config.damping
    rows = []
    for cycles in args.cycles:
        problem = gait_problem(cycles)
        spec, t = problem.spec, problem.t
        # The neuron stage (d and the bias frozen) as training runs it, and every
        # coordinate at once, where d's column lies in the span of the v2 columns
        # and the Fisher block is singular but for the damping.
        stages = {
            name: (
                problem.y[:, JOINT],
                t,
                jnp.asarray(stage_mask(spec, name)[JOINT]),
            )
            for name in args.stages
        }

        def xla(z, y_j, t, active, spec=spec):
            def one(zz):
                return ng.joint_natural_gradient(
                    spec, zz, y_j, t, sigma, damping, active
                )

            return jax.vmap(one)(z)

        def fused(z, y_j, t, active, spec=spec):
            return joint_natural_gradient_fused(
                spec, z, y_j, t, sigma, damping, active,
                block=args.block, interpret=args.interpret,
            )  # fmt: skip

        for (stage, data), size in itertools.product(stages.items(), args.sizes):
            z = problem.init(config, size, jax.random.key(0)).position[JOINT]
            out = []
            ref = time_jitted(xla, z, *data, repeats=args.repeats, outputs=out)
            res = time_jitted(fused, z, *data, repeats=args.repeats, outputs=out)
            want, got = (np.asarray(x) for x in out)
            scale = np.linalg.norm(want, axis=1)
            rel = np.linalg.norm(got - want, axis=1) / np.maximum(scale, 1e-30)
            # Both against float64 on the first particles: where the two float32
            # paths differ, this says which one is off.
            check = min(args.check, size)
            with jax.enable_x64(True):
                x64 = np.asarray(
                    jax.jit(xla)(*(np.float64(x) for x in (z[:check], *data)))
                )
            x64_norm = np.maximum(np.linalg.norm(x64, axis=1), 1e-30)

            def err(x, x64=x64, x64_norm=x64_norm, check=check):
                e = np.linalg.norm(x[:check] - x64, axis=1) / x64_norm
                return {"median": float(np.median(e)), "max": float(e.max())}

            row = {
                "stage": stage,
                "particles": size,
                "steps": int(t.shape[0]),
                "block": args.block,
                "interpret": args.interpret,
                "xla": ref,
                "fused": res,
                "speedup": ref["run_s_median"] / res["run_s_median"],
                "rel_diff_max": float(rel.max()),
                "rel_diff_median": float(np.median(rel)),
                "finite": bool(np.isfinite(got).all()),
                "float64_checked": check,
                "xla_error_vs_float64": err(want),
                "fused_error_vs_float64": err(got),
                "step_norm_median": float(np.median(scale)),
            }
            rows.append(row)
            print({k: v for k, v in row.items() if k not in ("xla", "fused")})
            print(
                f"  xla {ref['run_s_median'] * 1e3:.3f} ms, fused "
                f"{res['run_s_median'] * 1e3:.3f} ms",
                flush=True,
            )
    path = write_result(
        "ng_kernel",
        {
            "network": "biped, one joint's swarm, 3 N + 2 = 11 coordinates",
            "sigma": sigma,
            "damping": damping,
            "note": "rel_diff: |x_fused - x_xla| / |x_xla| a particle, both float32; "
            "*_error_vs_float64: |x - x64| / |x64| over the first float64_checked "
            "particles, x64 the XLA path in float64",
            "results": rows,
        },
        args.out,
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
