"""The biped goals of the walking controller, measured: speed over 20 s, and pushes.

1. One 20 s rollout of the controller: forward speed, time alive.
2. ``--rollouts`` rollouts of 20 s, each with one random horizontal push on the torso
   (uniform in ``+-F`` newtons for 0.1 s at a uniform time in [1, 19] s, seeded),
   for each ``F`` of ``--forces``; the share that keeps walking (never falls and ends
   ahead of its start), with the feedback gains and with them set to zero (open
   loop).

3. For each ``F`` of ``--largest``: the same with pushes of exactly ``F`` newtons,
   forwards or backwards at even odds; the largest ``F`` that at least 90% of the
   rollouts survive walking, open and closed loop (``largest_push_90``).

``--engine cpu`` runs MuJoCo's C engine (the CPU machine); ``mjx`` the MJX rollouts.
Results go to ``benchmarks/results/walker_<backend>_<device>.json``.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _timing import write_result

import onn_jax as oj
from onn_jax.sim import (
    ENGINES,
    Push,
    load_controller,
    make_biped,
    rollout,
    walker_params,
)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", default=None, help="controller .npz (built-in)")
    parser.add_argument("--rollouts", type=int, default=1000)
    parser.add_argument("--forces", type=float, nargs="+", default=[5.0, 10.0])
    parser.add_argument(
        "--largest", type=float, nargs="*", default=[], help="fixed push sizes, N"
    )
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--engine", choices=ENGINES, default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)

    params, gains = load_controller(args.params) if args.params else walker_params()
    spec = oj.NetworkSpec.biped()
    biped = make_biped(oj.closed_form(spec, params, jnp.zeros(1))[0])
    steps = round(args.seconds / spec.dt)
    run = functools.partial(rollout, engine=args.engine)

    def batch(n, open_loop=False):
        g = jax.tree.map(jnp.zeros_like, gains) if open_loop else gains
        return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), (params, g))

    rows = []
    for open_loop in (False, True):
        p, g = batch(1, open_loop)
        m = run(biped, spec, p, steps, g)
        rows.append(
            {
                "test": "walk",
                "open_loop": open_loop,
                "seconds": args.seconds,
                "speed_m_s": float(m.distance[0]) / args.seconds,
                "time_alive_s": float(m.time_alive[0]),
                "fell": bool(m.fell[0]),
                "cost_of_transport": float(m.cost_of_transport[0]),
            }
        )
        print(rows[-1], flush=True)
    tests = [("push", f, False) for f in args.forces]
    tests += [("push_fixed", f, True) for f in args.largest]
    for test, force, fixed in tests:
        push = Push.random(
            jax.random.key(args.seed), args.rollouts, force, args.seconds, fixed=fixed
        )
        for open_loop in (False, True):
            p, g = batch(args.rollouts, open_loop)
            start = time.perf_counter()
            m = run(biped, spec, p, steps, g, push)
            walking = (~np.asarray(m.fell)) & (np.asarray(m.distance) > 0)
            rows.append(
                {
                    "test": test,
                    "open_loop": open_loop,
                    "max_force_n": force,
                    "push_duration_s": 0.1,
                    "rollouts": args.rollouts,
                    "share_walking": float(walking.mean()),
                    "mean_speed_m_s": float(np.mean(m.distance)) / args.seconds,
                    "run_s": time.perf_counter() - start,
                }
            )
            print(rows[-1], flush=True)
    largest = {}
    for name, open_loop in (("closed_loop", False), ("open_loop", True)):
        held = [
            r["max_force_n"]
            for r in rows
            if r["test"] == "push_fixed"
            and r["open_loop"] == open_loop
            and r["share_walking"] >= 0.9
        ]
        largest[name] = max(held) if held else None  # None: not even the smallest
    path = write_result(
        "walker",
        {
            "controller": args.params or "onn_jax/_src/sim/data/walker.npz",
            "backend_engine": args.engine,
            "seed": args.seed,
            "largest_push_90": largest if args.largest else None,
            "largest_tried_n": sorted(args.largest),
            "results": rows,
        },
        args.out,
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
