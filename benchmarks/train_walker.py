"""Push training of the walking controller: PSO on the mean score of pushed walks.

Starts from a controller (the committed walker by default) and runs
:func:`onn_jax.sim.learn.train_walking` with ``--pushes`` pushed rollouts (plus one
unpushed) per particle, the same pushes for every particle and iteration (common
random numbers, drawn from ``--seed``, never from the evaluation seed of
``eval_walker.py``). The swarm is ``--particles`` wide, so one iteration simulates
``particles x (pushes + 1)`` walks of ``--horizon`` seconds: sized for the GPU machine
with ``--engine mjx``, or small on the CPU with ``--engine cpu``. ``--estimator enac``
adds NG-PSO's natural-gradient term (eNAC from ``--ng-episodes`` perturbed walks a
particle, ``M + 1`` times the walks an iteration); the default ``none`` is plain PSO.

Writes ``controller.npz`` and ``controller.json`` (configuration, score history, wall
time, device) to ``--out``; evaluate them with ``eval_walker.py --params``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _timing import environment

import onn_jax as oj
from onn_jax.gaits import steady_cycles
from onn_jax.sim import (
    ENGINES,
    RolloutConfig,
    WalkTrainConfig,
    load_controller,
    make_biped,
    save_controller,
    train_walking,
    walker_params,
    walking_gait,
)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", default=None, help="start controller (built-in)")
    parser.add_argument("--particles", type=int, default=64)
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--pushes", type=int, default=31)
    parser.add_argument("--push-force", type=float, default=8.0, help="N")
    parser.add_argument("--horizon", type=float, default=20.0, help="s")
    parser.add_argument("--init-spread", type=float, default=0.1)
    parser.add_argument(
        "--reflex-range", type=float, default=0.0,
        help="half-width of the set-point reflex's box (0: not trained)",
    )  # fmt: skip
    parser.add_argument(
        "--w-fall", type=float, default=RolloutConfig.w_fall,
        help="m of score a fall costs (the walking score's weight)",
    )  # fmt: skip
    parser.add_argument("--engine", choices=ENGINES, default="mjx")
    parser.add_argument(
        "--estimator", choices=("none", "enac"), default="none",
        help="enac: NG-PSO's natural-gradient term (none: plain PSO)",
    )  # fmt: skip
    parser.add_argument("--ng-episodes", type=int, default=8, help="eNAC's M")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument(
        "--time-limit", type=float, default=None, help="s; stop after the iteration"
    )
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    if args.estimator == "enac" and args.ng_episodes < 2:
        parser.error("--ng-episodes must be >= 2 with --estimator enac")

    params, gains = load_controller(args.params) if args.params else walker_params()
    spec = oj.NetworkSpec.biped()
    biped = make_biped(np.asarray(oj.closed_form(spec, params, jnp.zeros(1)))[0])
    t, y = steady_cycles(walking_gait(), 2)
    try:
        config = WalkTrainConfig(
            num_particles=args.particles,
            iterations=args.iterations,
            horizon=args.horizon,
            init_spread=args.init_spread,
            engine=args.engine,
            pushes=args.pushes,
            push_force=args.push_force,
            reflex_range=args.reflex_range,
            estimator=args.estimator,
            num_episodes=args.ng_episodes,
        )
    except ValueError as err:  # a negative --pushes, say
        parser.error(str(err))
    scoring = RolloutConfig(w_fall=args.w_fall)

    start = time.perf_counter()

    def progress(iteration, best):
        elapsed = time.perf_counter() - start
        n = config.iterations
        print(f"{config.method} {iteration}/{n}: fitness {best:.4f}, {elapsed:.0f} s")
        sys.stdout.flush()
        return args.time_limit is not None and elapsed > args.time_limit

    res = train_walking(
        jax.random.key(args.seed),
        biped,
        spec,
        params,
        t,
        y,
        config,
        gains=gains,
        rollout_config=scoring,
        callback=progress,
    )
    os.makedirs(args.out, exist_ok=True)
    info = {
        "started_from": args.params or "onn_jax/_src/sim/data/walker.npz",
        "seed": args.seed,
        "score": res.score,
        "iterations_run": len(res.history),
        "history": res.history.tolist(),
        "wall_time_s": res.wall_time,
        "config": dataclasses.asdict(config),
        "w_fall": args.w_fall,
        "environment": environment(),
    }
    save_controller(
        os.path.join(args.out, "controller.npz"), res.params, res.gains, info
    )
    print(f"score {res.score:.3f} in {res.wall_time:.0f} s; wrote {args.out}")


if __name__ == "__main__":
    main()
