"""Controllers learnt from a control-suite task's return: each method on the same
parameters, starts, horizon and wall-clock budget, scored on held-out dm_control
episodes.

For each ``--tasks`` entry and each ``--methods`` entry (PSO, NG-PSO, evosax's CMA-ES
and OpenAI-ES), :func:`onn_jax.sim.train_control` searches the same box (the robot's
network and its feedback, :func:`onn_jax.sim.control_box`) from the same ``--starts``
training starts of the suite's own episodes for ``--minutes``, then
:func:`onn_jax.suite.evaluate` runs the best controller in ``dm_control`` on
``--episodes`` held-out episodes (seeded from ``--seed``; training's from 1,000,000,
each method's own way: PSO one set, evosax's methods fresh starts every iteration,
:func:`onn_jax.sim.training_seeds`; every method's choice on validation starts). A
row has the parameters, the rollouts run, the wall time, and the held-out return's
mean, std and min. The ``sine`` row is the baseline: one O-neuron a joint and no
feedback, an open-loop sine gait tuned by the same PSO on the same budget.

``--throughput B1 B2 ...`` first measures the cost of a control step on MuJoCo's C
engine: the closed loop (:func:`onn_jax.sim.task_returns`: physics, controller and
the task's reward) against ``mujoco.rollout`` alone stepping the same model, batch and
physics steps under random controls, in physics steps/s and as a ratio, at each batch
size. Results go to ``benchmarks/results/control_<backend>_<device>.json``.

    python benchmarks/bench_control.py --tasks walker-stand hopper-stand --minutes 10
    python benchmarks/bench_control.py --tasks walker-walk --methods --throughput 64 256
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import mujoco
import numpy as np

# The shared helpers beside this script, found however it is run or loaded.
sys.path.insert(0, os.path.dirname(__file__))
from _timing import write_result
from mujoco import rollout as mj_rollout

import onn_jax as oj
from onn_jax import suite
from onn_jax.sim import (
    ControlConfig,
    FeedbackGains,
    control_box,
    make_robot,
    robot_spec,
    task_returns,
    train_control,
    training_seeds,
    validation_seeds,
)

METHODS = {
    "PSO": {"method": "pso"},
    "NG-PSO": {"method": "pso", "estimator": "enac"},
    "CMA-ES": {"method": "cma_es"},
    "OpenAI-ES": {"method": "open_es"},
    # The baseline: an open-loop sine a joint (one O-neuron, and a mapping without
    # sensors: no feedback), its amplitudes, frequency, phases and biases tuned by the
    # same PSO on the same budget.
    "sine": {"method": "pso"},
}
OPEN_LOOP = ("sine",)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["hopper-stand"],
                        choices=suite.TASKS)  # fmt: skip
    parser.add_argument("--methods", nargs="*", default=list(METHODS),
                        choices=list(METHODS))  # fmt: skip
    parser.add_argument(
        "--throughput",
        nargs="*",
        type=int,
        default=[],
        metavar="BATCH",
        help="batch sizes of the cost measurement",
    )
    parser.add_argument("--steps", type=int, default=100,
                        help="control steps a throughput measurement")  # fmt: skip
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--particles", type=int, default=32)
    parser.add_argument("--starts", type=int, default=8)
    parser.add_argument("--horizon", type=int, default=300)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--sensors", choices=("torso", "state"), default="state")
    parser.add_argument("--max-frequency", type=float, default=3.0,
                        help="highest neuron frequency (Hz)")  # fmt: skip
    parser.add_argument("--engine", choices=("cpu", "mjx"), default="cpu",
                        help="training's physics: the C engine or MJX")  # fmt: skip
    parser.add_argument("--swarm", choices=("uniform", "rhythmic"),
                        default="uniform", help="PSO's first positions")  # fmt: skip
    parser.add_argument("--neighbours", type=int, default=0,
                        help="PSO's ring, a side (0: the whole swarm)")  # fmt: skip
    parser.add_argument("--family", type=float, default=None,
                        help="PSO's share of the budget in the gait family "
                        "(default ControlConfig's)")  # fmt: skip
    parser.add_argument("--choose-on", choices=("validation", "training"),
                        default="validation",
                        help="PSO's choice of the controller returned "
                        "(ControlConfig.choose_on)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--name", default="control", help="results/NAME_<backend>_<device>.json"
    )
    args = parser.parse_args(argv)

    rows, rates = [], []
    path = None
    for name in args.tasks:
        mapping = suite.suite_mapping(name, sensors=args.sensors)
        model = suite.suite_model(name)
        robot = make_robot(model, mapping)
        task = suite.suite_task(name, model)

        def draw(iteration, name=name):
            seeds = training_seeds(args.seed, args.starts, iteration)
            return suite.suite_starts(name, seeds)

        starts = draw(0)
        # Every method chooses its controller on these (ControlConfig's count).
        validation = suite.suite_starts(
            name, validation_seeds(args.seed, ControlConfig().validation)
        )
        for batch in args.throughput:
            rates.append(
                throughput(name, robot, task, batch, args.steps, args.seed, args.engine)
            )
            print(rates[-1], flush=True)
            path = write_result(args.name, {"config": vars(args), "rows": rows,
                                            "throughput": rates})  # fmt: skip
        for label in args.methods:
            pso = METHODS[label]["method"] == "pso"
            config = ControlConfig(
                num_particles=args.particles, minutes=args.minutes,
                starts=args.starts, horizon=args.horizon, engine=args.engine,
                **METHODS[label],
                **({"swarm": args.swarm, "neighbours": args.neighbours,
                    "family": args.family, "choose_on": args.choose_on}
                   if pso else {}),
            )  # fmt: skip
            used = {**mapping, "sensors": []} if label in OPEN_LOOP else mapping
            robot = make_robot(model, used)
            spec = robot_spec(
                robot, 1 if label == "sine" else 2, max_frequency=args.max_frequency
            )
            dims = control_box(spec, robot.map.num_sensors, config).lower.shape[0]
            began = time.perf_counter()
            res = train_control(
                jax.random.key(args.seed), robot, spec, task, starts, config,
                draw=draw, validation=validation,
            )  # fmt: skip
            wall = time.perf_counter() - began
            per_iteration = config.num_particles * args.starts
            if config.estimator == "enac":
                per_iteration *= 1 + config.num_episodes
            held_out = suite.evaluate(
                spec, res.params, res.gains, task=name, episodes=args.episodes,
                seed=args.seed, mapping=used,
            ).summary()  # fmt: skip
            row = {
                "task": name,
                "method": label,
                "parameters": dims,
                "iterations": res.iterations,
                "restarts": res.restarts,
                # with the candidates' scores on the validation starts
                "rollouts": per_iteration * res.iterations
                + config.validation * res.validations,
                "chosen_on": config.choose_on,
                "horizon_steps": args.horizon,
                "engine": args.engine,
                "training_starts": args.starts,
                # fresh each iteration or one set; rows without it had one set.
                "fresh_starts": config.fresh_starts,
                # PSO's ring (0: the whole swarm); rows without it predate the ring.
                "neighbours": config.neighbours if pso else None,
                # PSO's first positions; PSO rows without it drew them uniformly.
                "swarm": config.swarm if pso else None,
                # PSO's share in the gait family; PSO rows without it had none.
                "family": config.family_share if pso else None,
                "wall_s": wall,
                "train_return": res.train_return,
                "held_out": held_out,
            }
            rows.append(row)
            print(row, flush=True)
            path = write_result(args.name, {"config": vars(args), "rows": rows,
                                            "throughput": rates})  # fmt: skip
    print(f"wrote {path}")


def _best_of(fn, repeats: int = 3) -> float:
    """The least wall time of ``repeats`` calls (s): the machine's noise only adds."""
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        fn()
        times.append(time.perf_counter() - began)
    return min(times)


def throughput(
    name, robot, task, batch: int, steps: int, seed: int, engine: str = "cpu"
) -> dict:
    """Physics steps/s of ``batch`` closed-loop rollouts with the task's reward, and of
    ``mujoco.rollout`` alone on the same model, batch, start and physics steps
    (random controls), on the host's threads; with ``engine="mjx"`` also the closed
    loop on MJX (on the default device), its first call (compile and run) apart."""
    spec = robot_spec(robot)
    k_params, k_gains = jax.random.split(jax.random.key(seed))
    params = oj.init_params(k_params, spec, (batch,))
    zeros = FeedbackGains.zeros(spec, (batch,), num_sensors=robot.map.num_sensors)
    gains = FeedbackGains(*(  # the feedback's four arrays; no get-up mode
        0.1 * jax.random.normal(k, g.shape)
        for k, g in zip(jax.random.split(k_gains, 4), zeros[:4], strict=True)
    ))  # fmt: skip
    starts = suite.suite_starts(name, np.arange(1))  # one start, every rollout's
    task_returns(robot, spec, params, gains, task, starts, 2)  # compile
    loop = _best_of(
        lambda: task_returns(robot, spec, params, gains, task, starts, steps)
    )
    model = robot.model
    substeps = robot.map.substeps
    full = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = starts.qpos[0], starts.qvel[0]
    mujoco.mj_forward(model, data)
    state = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, data, state, full)
    state = np.tile(state, (batch, 1))
    rng = np.random.default_rng(seed)
    lo, hi = model.actuator_ctrlrange.T
    ctrl = rng.uniform(lo, hi, (batch, steps * substeps, model.nu))
    threads = [mujoco.MjData(model) for _ in range(min(batch, os.cpu_count() or 1))]
    raw = _best_of(lambda: mj_rollout.rollout(model, threads, state, ctrl))
    physics = batch * steps * substeps
    mjx = {}
    if engine == "mjx":
        began = time.perf_counter()
        jax.block_until_ready(
            task_returns(robot, spec, params, gains, task, starts, steps, "mjx")
        )
        first = time.perf_counter() - began
        run = _best_of(
            lambda: jax.block_until_ready(
                task_returns(robot, spec, params, gains, task, starts, steps, "mjx")
            )
        )
        mjx = {
            "mjx_device": jax.devices()[0].device_kind,
            "mjx_first_call_s": first,
            "mjx_closed_loop_steps_per_s": physics / run,
            "mjx_of_closed_loop": loop / run,  # MJX's rate over the C engine loop's
        }
    return {
        "task": name,
        "batch": batch,
        "control_steps": steps,
        "physics_steps": physics,
        "threads": len(threads),
        "closed_loop_steps_per_s": physics / loop,
        "mujoco_rollout_steps_per_s": physics / raw,
        "of_mujoco_rollout": raw / loop,  # the closed loop's rate over the raw rate
        **mjx,
    }


if __name__ == "__main__":
    main()
