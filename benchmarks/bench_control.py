"""Controllers learnt from a control-suite task's return: each method on the same
parameters, starts, horizon and wall-clock budget, scored on held-out dm_control
episodes.

For each ``--tasks`` entry and each ``--methods`` entry (PSO, NG-PSO, evosax's CMA-ES
and OpenAI-ES), :func:`onn_jax.sim.train_control` searches the same box (the robot's
network and its feedback, :func:`onn_jax.sim.control_box`) from the same ``--starts``
training starts of the suite's own episodes for ``--minutes``, then
:func:`onn_jax.suite.evaluate` runs the best controller in ``dm_control`` on
``--episodes`` held-out episodes (seeded from 0; training's from 1,000,000). A row has
the parameters, the rollouts run, the wall time, and the held-out return's mean, std
and min. The ``sine`` row is the baseline: one O-neuron a joint and no feedback, an
open-loop sine gait tuned by the same PSO on the same budget. Results go to
``benchmarks/results/control_<backend>_<device>.json``.

    python benchmarks/bench_control.py --tasks walker-stand hopper-stand --minutes 10
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np
from _timing import write_result

from onn_jax import suite
from onn_jax.sim import (
    ControlConfig,
    control_box,
    make_robot,
    robot_spec,
    train_control,
)

METHODS = {
    "PSO": {"method": "pso"},
    "NG-PSO": {"method": "pso", "estimator": "enac"},
    "CMA-ES": {"method": "cma_es"},
    "OpenAI-ES": {"method": "open_es"},
    # The baseline: an open-loop sine a joint (one O-neuron, no feedback: the gains'
    # box is empty), its amplitudes, frequency, phases and biases tuned by the same
    # PSO on the same budget.
    "sine": {"method": "pso", "gain": 0.0, "reflex": 0.0},
}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["hopper-stand"],
                        choices=suite.TASKS)  # fmt: skip
    parser.add_argument("--methods", nargs="+", default=list(METHODS),
                        choices=list(METHODS))  # fmt: skip
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--particles", type=int, default=32)
    parser.add_argument("--starts", type=int, default=8)
    parser.add_argument("--horizon", type=int, default=300)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--sensors", choices=("torso", "state"), default="state")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--name", default="control", help="results/NAME_<backend>_<device>.json"
    )
    args = parser.parse_args(argv)

    rows = []
    for name in args.tasks:
        domain = name.split("-")[0]
        mapping = suite.suite_mapping(domain, sensors=args.sensors)
        model = suite.suite_model(domain)
        robot = make_robot(model, mapping)
        task = suite.suite_task(name, model)
        seeds = 1_000_000 + np.arange(args.starts)
        starts = suite.suite_starts(name, seeds)
        for label in args.methods:
            config = ControlConfig(
                num_particles=args.particles, minutes=args.minutes,
                starts=args.starts, horizon=args.horizon, **METHODS[label],
            )  # fmt: skip
            spec = robot_spec(robot, neurons_per_joint=1 if label == "sine" else 2)
            box = control_box(spec, robot.map.num_sensors, config)
            dims = int(np.sum(box.upper > box.lower))  # the coordinates searched
            began = time.perf_counter()
            res = train_control(
                jax.random.key(args.seed), robot, spec, task, starts, config
            )
            wall = time.perf_counter() - began
            per_iteration = config.num_particles * args.starts
            if config.estimator == "enac":
                per_iteration *= 1 + config.num_episodes
            held_out = suite.evaluate(
                spec, res.params, res.gains, task=name, episodes=args.episodes,
                seed=args.seed, mapping=mapping,
            ).summary()  # fmt: skip
            row = {
                "task": name,
                "method": label,
                "parameters": dims,
                "iterations": res.iterations,
                "rollouts": per_iteration * res.iterations,
                "horizon_steps": args.horizon,
                "training_starts": args.starts,
                "wall_s": wall,
                "train_return": res.train_return,
                "held_out": held_out,
            }
            rows.append(row)
            print(row, flush=True)
            path = write_result(args.name, {"config": vars(args), "rows": rows})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
