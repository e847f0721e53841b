"""Throughput of the control suite walker's closed-loop rollouts on MJX: what one
swarm iteration of ``bench_walker_suite.py --engine mjx`` costs.

``B`` rollouts of the committed walk controller (``--controller``, with its run's PD
gains), ``--steps`` control steps of ten 2.5 ms physics steps, the task's reward
computed in the rollout (:class:`onn_jax.sim.suite.WalkerTask`, an ``mjx.forward``
after each control step), from the standing pose. A swarm of ``S`` controllers scored
over ``R`` rollouts each is one such batch of ``B = S R``. Each size runs under each
``--solvers`` setting (``ITERATIONS/LS_ITERATIONS`` of the constraint solver; the
model's own is 100/50) and each ``--impl`` (MJX's JAX and Warp implementations, the
latter with the ``warp`` extra), in the same process, so that their ratios are measured
on one machine. Physics steps per second = ``B * steps * 10 / run time``; the first call
(compile and one run) is timed apart from the later ones. The JSON is rewritten
before and after every row, so a time box that cuts the run keeps what it measured
and marks the row it cut (``"unfinished": true``).

On a CPU machine each JAX row up to ``--cpu-max`` rollouts has the C engine's beside
it (``mujoco.rollout`` on all host threads, the same solver setting), its peer.

``--model FILE.xml`` (from ``bench_walker_suite.py --export-model``) where
``dm-control`` is not installed. Writes
``benchmarks/results/mjx_walker_<backend>_<device>.json``.
"""

from __future__ import annotations

import argparse
import copy
import functools
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import mujoco

sys.path.insert(0, os.path.dirname(__file__))
from _timing import write_result

from onn_jax import suite
from onn_jax.sim import load_controller, make_robot, rollout

RESULTS = os.path.join(os.path.dirname(__file__), "results")


def solver_setting(text: str) -> tuple[int, int]:
    """``"10/20"`` -> ``(10, 20)``: solver and line-search iterations, each >= 1."""
    try:
        its, ls = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected ITERATIONS/LS_ITERATIONS such as 10/20, got {text!r}"
        ) from None
    if its < 1 or ls < 1:
        raise argparse.ArgumentTypeError(f"iterations must be >= 1, got {text!r}")
    return its, ls


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--steps", type=int, default=200, help="control steps")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument(
        "--cpu-max", type=int, default=64,
        help="on a CPU machine, also the C engine up to this many rollouts",
    )  # fmt: skip
    parser.add_argument(
        "--solvers", type=solver_setting, nargs="+", default=[(100, 50), (10, 20)],
        help="ITERATIONS/LS_ITERATIONS, each timed at every size",
    )  # fmt: skip
    parser.add_argument(
        "--impl", nargs="+", choices=("jax", "warp"), default=["jax"],
        help="MJX implementations, each timed at every setting and size",
    )  # fmt: skip
    parser.add_argument("--model", default=None, help="the walker's MJCF file")
    parser.add_argument(
        "--controller",
        default=os.path.join(RESULTS, "suite_walker_walk_controller.npz"),
    )
    parser.add_argument(
        "--record", default=None,
        help="the JSON of the run that trained --controller (default: the committed "
        "walk run's)",
    )  # fmt: skip
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    for name in ("sizes", "steps", "repeats"):
        values = getattr(args, name)
        if min(values if isinstance(values, list) else [values]) < 1:
            parser.error(f"--{name} must be >= 1")
    try:
        params, gains = load_controller(args.controller)
    except (OSError, ValueError) as err:
        parser.error(f"--controller: {err}")
    record = args.record or os.path.join(RESULTS, "suite_walker_walk_cpu_cpu.json")
    try:
        with open(record) as f:
            walking = json.load(f)["walking"]
        kp, kd = walking["kp"], walking["kd"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        parser.error(f"--record {record}: not a bench_walker_suite.py result ({err!r})")
    try:
        if args.model is None:
            base = suite.walker_model()
        else:
            base = mujoco.MjModel.from_xml_path(args.model)
    except ValueError as err:  # a missing or malformed MJCF
        parser.error(f"--model: {err}")
    spec = suite.walker_spec()
    about = {
        "model": "dm_control walker (planar, 9 dof), the walk task's reward",
        "controller": os.path.basename(args.controller),
        "substeps": suite.PHYSICS_STEPS,
    }

    def save(rows) -> str:
        return write_result("mjx_walker", {**about, "results": rows}, args.out)

    rows = []
    cases = [(impl, its, ls) for impl in args.impl for its, ls in args.solvers]
    for impl, its, ls in cases:
        model = copy.deepcopy(base)
        model.opt.iterations, model.opt.ls_iterations = its, ls
        mapping = suite.walker_mapping(kp, kd)
        try:
            robot = make_robot(model, mapping, impl=impl)
        except ValueError as err:  # Warp absent
            print(f"impl {impl}: {err}", flush=True)
            rows.append({"impl": impl, "error": str(err)})
            continue
        task = suite.WalkerTask.of(model, "walk")
        for size in args.sizes:
            batch_p, batch_g = jax.tree.map(
                lambda x, n=size: jnp.broadcast_to(x, (n,) + x.shape), (params, gains)
            )
            print(f"{impl}, solver {its}/{ls}, {size} rollouts: compiling", flush=True)
            case = {"impl": impl, "rollouts": size, "control_steps": args.steps,
                    "solver_iterations": its, "ls_iterations": ls}  # fmt: skip
            # Saved before it runs, so that a run cut by a time box says where.
            rows.append({**case, "unfinished": True})
            save(rows)

            run = functools.partial(
                rollout, robot, spec, batch_p, args.steps, batch_g, task=task
            )
            start = time.perf_counter()
            jax.block_until_ready(run())
            first = time.perf_counter() - start
            runs = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                metrics = jax.block_until_ready(run())
                runs.append(time.perf_counter() - start)
            run_s = min(runs)
            steps = size * args.steps * suite.PHYSICS_STEPS
            row = {
                **case,
                "physics_steps_per_s": steps / run_s,
                "compile_plus_first_run_s": first,
                "run_s": runs,
                "mean_return": float(jnp.mean(metrics.task_return)),
            }
            rows[-1] = row
            print(row, flush=True)
            save(rows)
            if jax.default_backend() == "cpu" and size <= args.cpu_max:
                rows.append(c_engine_row(robot, spec, batch_p, batch_g, task, case))
                print(rows[-1], flush=True)
                save(rows)
    print(f"wrote {save(rows)}")


def c_engine_row(robot, spec, params, gains, task, case) -> dict:
    """The same rollouts on MuJoCo's C engine (all host threads, the same solver
    setting), the peer of a CPU machine's MJX rows. Its controller step is jitted for
    the batch on the first call, so the second is timed."""
    run = functools.partial(
        rollout,
        robot,
        spec,
        params,
        case["control_steps"],
        gains,
        task=task,
        engine="cpu",
    )
    start = time.perf_counter()
    run()
    first = time.perf_counter() - start
    start = time.perf_counter()
    metrics = run()
    run_s = time.perf_counter() - start
    steps = case["rollouts"] * case["control_steps"] * suite.PHYSICS_STEPS
    return {
        **case,
        "impl": "mujoco_c",
        "physics_steps_per_s": steps / run_s,
        "compile_plus_first_run_s": first,
        "run_s": [run_s],
        "threads": os.cpu_count(),
        "mean_return": float(metrics.task_return.mean()),
    }


if __name__ == "__main__":
    main()
