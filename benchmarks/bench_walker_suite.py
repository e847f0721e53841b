"""An ONN controller for the control suite's walker: training time and dm_control's
own evaluation.

1. Imitation: NG-PSO fits the network (biped preset, 25 ms step, the suite's control
   step) to the NAO-sized walking gait (:func:`onn_jax.sim.walking_gait`, or
   another plan of it: ``--step-length``, ``--step-period``, ``--com-height``),
   angles that the walker's joints take with their signs turned
   (:func:`onn_jax.sim.suite.walker_mapping`); ``--gains-from`` then takes an earlier
   controller's feedback gains.
2. The swarm in the loop (:func:`onn_jax.sim.learn.train_walking`) on the task's
   return computed inside the rollout (:class:`onn_jax.sim.suite.WalkerTask`), from
   the walker's standing pose, ``--horizon`` control steps a rollout; ``--engine
   cpu`` (MuJoCo's C engine, the CPU machine) or ``mjx``. ``--estimator enac`` adds
   NG-PSO's natural-gradient term (eNAC from ``--ng-episodes`` perturbed rollouts a
   particle, ``M + 1`` times the rollouts); the default ``none`` is plain PSO.
3. :func:`onn_jax.sim.suite.evaluate`: ``--episodes`` episodes in
   ``dm_control.suite.load("walker", task)``, its physics and reward, for both
   protocols (the upright start with noise, and the suite's own random starts).

Writes ``benchmarks/results/suite_walker_<task>_<backend>_<device>.json``, and the
trained controller where ``--controller`` says.

For a machine without ``dm-control`` (the GPU machine): ``--export-model FILE.xml``
writes the walker's MJCF and its included files where dm_control is installed;
``--model FILE.xml --skip-evaluation --controller C.npz`` trains from it there;
``--evaluate RESULT.json --controller C.npz`` runs step 3 back where dm_control is,
into that JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import time

import jax
import mujoco

sys.path.insert(0, os.path.dirname(__file__))
from _timing import environment, write_result

import onn_jax as oj
from onn_jax import suite
from onn_jax.gaits import teaching_signal
from onn_jax.sim import (
    ENGINES,
    WalkTrainConfig,
    load_controller,
    make_robot,
    save_controller,
    train_walking,
    walking_gait,
)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=("stand", "walk", "run"), default="walk")
    parser.add_argument("--imitation-iterations", type=int, default=300)
    parser.add_argument(
        "--gait-scale", type=float, default=1.0,
        help="imitate the walking gait's angles times this (small: a stance)",
    )  # fmt: skip
    parser.add_argument(
        "--step-length", type=float, default=None,
        help="the imitated gait's step (m, NAO-sized; default walking_gait's 0.05)",
    )  # fmt: skip
    parser.add_argument(
        "--step-period", type=float, default=None, help="its step's duration (s; 0.5)"
    )
    parser.add_argument(
        "--com-height", type=float, default=None,
        help="its CoM height (m; 0.26): higher straightens the knees",
    )  # fmt: skip
    parser.add_argument(
        "--gains-from", default=None,
        help="after the imitation, the feedback gains of this controller .npz",
    )  # fmt: skip
    parser.add_argument("--particles", type=int, default=16)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--horizon", type=int, default=400, help="control steps")
    parser.add_argument("--init-spread", type=float, default=0.5)
    parser.add_argument("--kp", type=float, default=2.0, help="PD, control units/rad")
    parser.add_argument("--kd", type=float, default=0.1)
    parser.add_argument(
        "--fall-height", type=float, default=None,
        help="training only: the return stops once the torso is below this (m)",
    )  # fmt: skip
    parser.add_argument(
        "--reflex-range", type=float, default=0.0,
        help="half-width of the set-point reflex's box (0: no reflex)",
    )  # fmt: skip
    parser.add_argument(
        "--starts", type=int, default=0,
        help="also score each particle from this many noisy standing starts",
    )  # fmt: skip
    parser.add_argument("--start-noise", type=float, default=0.01, help="+- rad, m/s")
    parser.add_argument(
        "--estimator", choices=("none", "enac"), default="none",
        help="enac: NG-PSO's natural-gradient term (none: plain PSO)",
    )  # fmt: skip
    parser.add_argument("--ng-episodes", type=int, default=8, help="eNAC's M")
    parser.add_argument(
        "--init", default=None,
        help="a controller .npz to start the swarm from (no imitation step)",
    )  # fmt: skip
    parser.add_argument(
        "--init-record", default=None,
        help="the JSON of the run that trained --init or --gains-from (default: "
        "beside it)",
    )  # fmt: skip
    parser.add_argument(
        "--solver-iterations", type=int, default=None,
        help="training physics: the constraint solver's iterations (the model's)",
    )  # fmt: skip
    parser.add_argument(
        "--ls-iterations", type=int, default=None,
        help="training physics: line-search iterations (the model's)",
    )  # fmt: skip
    parser.add_argument(
        "--impl", choices=("jax", "warp"), default="jax",
        help="MJX's implementation for --engine mjx (warp: the warp extra)",
    )  # fmt: skip
    parser.add_argument("--model", default=None, help="the walker's MJCF file")
    parser.add_argument(
        "--export-model", default=None, help="FILE.xml (and its includes) to write"
    )
    parser.add_argument("--skip-evaluation", action="store_true")
    parser.add_argument("--evaluate", default=None, help="a result JSON to evaluate")
    parser.add_argument("--engine", choices=ENGINES, default="cpu")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=None, help="s of the swarm")
    parser.add_argument("--controller", default=None, help=".npz to write")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    if args.estimator == "enac" and args.ng_episodes < 2:
        parser.error("--ng-episodes must be >= 2 with --estimator enac")
    if args.impl == "warp" and args.engine != "mjx":
        parser.error("--impl warp goes with --engine mjx")
    if args.init and args.gains_from:
        parser.error("--gains-from goes with an imitation, not with --init")
    for name in ("solver_iterations", "ls_iterations"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")

    spec = suite.walker_spec()
    if args.export_model:
        export_model(args.export_model)
        return
    if args.evaluate:
        with open(args.evaluate) as f:
            info = json.load(f)
        params, gains = load_controller(args.controller)
        pd = info["walking"]["kp"], info["walking"]["kd"]
        info["evaluation"] = evaluations(spec, params, gains, info["task"], args, pd)
        info["evaluation_environment"] = environment()
        with open(args.evaluate, "w") as f:
            json.dump(info, f, indent=2)
        print(f"wrote {args.evaluate}")
        return
    try:
        walk = WalkTrainConfig(
            num_particles=args.particles, iterations=args.iterations,
            horizon=args.horizon * spec.dt, init_spread=args.init_spread,
            engine=args.engine, reflex_range=args.reflex_range, starts=args.starts,
            start_noise=args.start_noise, estimator=args.estimator,
            num_episodes=args.ng_episodes,
        )  # fmt: skip
    except ValueError as err:  # a negative --starts, say
        parser.error(str(err))
    plan = {"step_length": args.step_length, "step_period": args.step_period,
            "com_height": args.com_height}  # fmt: skip
    plan = {k: v for k, v in plan.items() if v is not None}
    try:
        gait = walking_gait(**plan)
    except ValueError as err:  # a step period off the gait's sample time, say
        parser.error(f"the gait's plan: {err}")
    gait = dataclasses.replace(gait, joints=args.gait_scale * gait.joints)
    signal = teaching_signal(spec.dt, gait=gait)
    if args.init:
        params, gains = load_controller(args.init)
        earlier = read_record(args.init, args.init_record)
        imitation_s = float(earlier.get("training_wall_s", 0.0))
        imitation = {
            "from": args.init,
            "from_sha256": sha256(args.init),
            "earlier_training_wall_s": imitation_s,
            "earlier_command": earlier.get("environment", {}).get("command"),
            "earlier_task": earlier.get("task"),
            "gait_scale": args.gait_scale,
            "gait": plan,
        }
    else:
        start = time.perf_counter()
        config = oj.TrainConfig(
            num_particles=64,
            stages=(("bias", 20), ("neurons", args.imitation_iterations)),
        )
        fit = oj.train(
            jax.random.key(args.seed), spec, signal.t, signal.y, config,
            period=signal.period,
        )  # fmt: skip
        imitation_s = time.perf_counter() - start
        params, gains = fit.params, None
        imitation = {"rmse_rad": float(fit.rmse), "wall_s": imitation_s,
                     "iterations": int(fit.iterations),
                     "gait_scale": args.gait_scale, "gait": plan}  # fmt: skip
        print(f"imitation: RMSE {fit.rmse:.4f} rad in {imitation_s:.0f} s")
        if args.gains_from:
            # The gains' own training counts in this run's time, from their record.
            _, gains = load_controller(args.gains_from)
            earlier = read_record(args.gains_from, args.init_record)
            earlier_s = float(earlier.get("training_wall_s", 0.0))
            imitation.update(gains_from=args.gains_from,
                             gains_from_sha256=sha256(args.gains_from),
                             gains_from_training_wall_s=earlier_s)  # fmt: skip
            imitation_s += earlier_s

    if args.model is None:
        model = suite.walker_model()
    else:
        model = mujoco.MjModel.from_xml_path(args.model)
    # A lower cap bounds the cost of MJX's batched solver loop; tests/test_suite.py
    # holds 10 (20 line-search) to dm_control's physics as it does the model's own.
    if args.solver_iterations is not None:
        model.opt.iterations = args.solver_iterations
    if args.ls_iterations is not None:
        model.opt.ls_iterations = args.ls_iterations
    mapping = suite.walker_mapping(args.kp, args.kd, args.fall_height)
    try:
        robot = make_robot(model, mapping, impl=args.impl)
    except ValueError as err:  # Warp absent
        parser.error(f"--impl {args.impl}: {err}")
    task = suite.WalkerTask.of(model, args.task)
    enac = walk.estimator == "enac"
    copies = f" and {walk.num_episodes} perturbed copies of each" if enac else ""
    if walk.iterations:
        print(f"{walk.method}: {walk.num_particles} controllers{copies}, each scored "
              f"over {1 + walk.starts} rollouts of {args.horizon} control steps on "
              f"{walk.engine}; the first iteration compiles", flush=True)  # fmt: skip
    began = time.perf_counter()

    def progress(iteration, best):
        elapsed = time.perf_counter() - began
        print(f"{walk.method} {iteration}/{walk.iterations}: return {-best:.1f}, "
              f"{elapsed:.0f} s", flush=True)  # fmt: skip
        return args.time_limit is not None and elapsed > args.time_limit

    res = train_walking(
        jax.random.key(args.seed + 1), robot, spec, params, signal.t, signal.y,
        walk, callback=progress, task=task, gains=gains,
    )  # fmt: skip
    evaluation = None
    if not args.skip_evaluation:
        pd = args.kp, args.kd
        evaluation = evaluations(spec, res.params, res.gains, args.task, args, pd)
    per_kind = robot.map.num_sensors * spec.num_joints
    kinds = ["k_a", "k_c"] + (
        ["k_q (the set-point reflex)"] if walk.reflex_range else []
    )
    gains = len(kinds) * per_kind
    info = {
        "task": args.task,
        "network": {
            "joints": spec.num_joints,
            "neurons": spec.neurons_per_joint,
            "dt_s": spec.dt,
            "v1_max": spec.v1_max,
        },
        "parameters": {
            "network": spec.num_params,
            "feedback_gains": gains,
            "total": spec.num_params + gains,
            "gains": f"{', '.join(kinds)} from {robot.map.num_sensors} signals to "
            f"each of {spec.num_joints} joints",
        },
        "imitation": imitation,
        "walking": {
            "config": dataclasses.asdict(walk),
            "kp": args.kp,
            "kd": args.kd,
            "fall_height_m": args.fall_height,
            "solver": {
                "impl": args.impl if args.engine == "mjx" else None,
                "iterations": int(model.opt.iterations),
                "ls_iterations": int(model.opt.ls_iterations),
            },
            "train_return": res.score,
            "history": (-res.history).tolist(),
            "iterations_run": len(res.history),
            "wall_s": res.wall_time,
        },
        "training_wall_s": imitation_s + res.wall_time,
        "evaluation": evaluation,
    }
    path = write_result(f"suite_walker_{args.task}", info, args.out)
    if args.controller:
        save_controller(args.controller, res.params, res.gains, info)
    print(f"wrote {path}")


def read_record(controller: str, record: str | None) -> dict:
    """The JSON of the run that trained ``controller``: ``record``, or the one
    written beside it; ``{}`` where there is none."""
    record = record or os.path.splitext(controller)[0] + ".json"
    if not os.path.exists(record):
        return {}
    with open(record) as f:
        return json.load(f)


def sha256(path: str) -> str:
    """The file's digest: names its version, where the path names a file that a later
    run may overwrite."""
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def export_model(path: str) -> None:
    """The walker's MJCF from dm_control at ``path``, its includes beside it."""
    from dm_control.suite import walker

    xml, assets = walker.get_model_and_assets()
    folder = os.path.dirname(os.path.abspath(path))
    for name, text in {os.path.basename(path): xml, **assets}.items():
        target = os.path.join(folder, name)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        with open(target, "wb") as f:
            f.write(text)
    print(f"wrote {path} and its {len(assets)} included files")


def evaluations(spec, params, gains, task, args, pd) -> list[dict]:
    """Step 3: both protocols' returns in dm_control, with their wall times; ``pd``
    the mapping's ``(kp, kd)``."""
    rows = []
    for protocol in ("upright", "suite"):
        t0 = time.perf_counter()
        r = suite.evaluate(spec, params, gains, task=task, protocol=protocol,
                           episodes=args.episodes, seed=1000 + args.seed,
                           mapping=suite.walker_mapping(*pd))  # fmt: skip
        rows.append({**r.summary(), "wall_s": time.perf_counter() - t0})
        print(rows[-1], flush=True)
    return rows


if __name__ == "__main__":
    main()
