"""The ``onn-jax`` command line."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import os
import sys

PRESETS = ("biped", "biped_master", "single_joint")


def _simulate(args: argparse.Namespace) -> int:
    import jax

    from onn_jax.figures import plot_simulation
    from onn_jax.network import NetworkSpec, init_params

    spec = getattr(NetworkSpec, args.preset)()
    params = init_params(jax.random.key(args.seed), spec)
    directory = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(directory, exist_ok=True)
    title = f"{args.preset} network, random parameters (seed {args.seed})"
    plot_simulation(spec, params, args.steps, args.out, title=title)
    print(f"wrote {args.out}")
    return 0


def _gait(args: argparse.Namespace) -> int:
    from onn_jax.figures import plot_gait
    from onn_jax.gaits import nao_walk, steady_cycles
    from onn_jax.gaits.files import Trajectory, save_trajectory

    if not args.out.endswith((".csv", ".npz")):
        print("onn-jax gait: --out must end in .csv or .npz", file=sys.stderr)
        return 2
    gait = nao_walk(
        step_length=args.step_length,
        step_period=args.step_period,
        com_height=args.com_height,
        step_height=args.step_height,
        dt=args.dt,
        num_cycles=args.cycles,
    )
    if args.full:
        trajectory = Trajectory(gait.t, gait.joints)
    else:
        trajectory = Trajectory(*steady_cycles(gait))
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    save_trajectory(args.out, trajectory, units=args.units)
    png = os.path.splitext(args.out)[0] + ".png"
    plot_gait(gait, png)
    print(f"wrote {args.out} ({len(trajectory.t)} samples) and {png}")
    return 0


def _parse_stages(text: str) -> tuple[tuple[str, int], ...]:
    stages = []
    for item in text.split(","):
        name, _, iters = item.partition(":")
        if not iters.strip().isdigit():
            raise ValueError(f"--stages items are NAME:ITERATIONS, got {item!r}")
        stages.append((name.strip(), int(iters)))
    return tuple(stages)


def _load_teaching_signal(args, spec):
    """(t, y, period, source) from --trajectory or the built-in gait."""
    import numpy as np

    from onn_jax.gaits import load_trajectory, nao_walk, resample, steady_cycles
    from onn_jax.gaits.files import detect_period

    if args.trajectory:
        traj = resample(load_trajectory(args.trajectory), spec.dt)
        period, _ = detect_period(traj.t, traj.values)
        return traj.t, traj.values, period, args.trajectory
    if getattr(args, "fitness", "rmse") == "mjx":
        from onn_jax.sim.walker import walking_gait

        gait = walking_gait(num_cycles=max(args.cycles, 1))
        source = "built-in NAO gait for the simulated biped (walking_gait)"
    else:
        gait = nao_walk(dt=spec.dt, num_cycles=max(args.cycles, 1))
        source = "built-in NAO gait (nao_walk)"
    t, y = steady_cycles(gait, args.cycles)
    return np.asarray(t), np.asarray(y), gait.period, source


def _train(args: argparse.Namespace) -> int:
    import json

    import jax
    import numpy as np
    from tqdm import tqdm

    from onn_jax.figures import plot_fit, plot_learning_curve
    from onn_jax.fitness import harmonic_fit, overall_rmse
    from onn_jax.network import NetworkSpec, closed_form
    from onn_jax.pso import PSOHyperparams
    from onn_jax.training import DEFAULT_C3, TrainConfig, train

    if args.particles < 1 or args.cycles < 1:
        raise ValueError("--particles and --cycles must be positive")
    spec = getattr(NetworkSpec, args.preset)()
    t, y, period, source = _load_teaching_signal(args, spec)
    stages = _parse_stages(args.stages)
    config = TrainConfig(
        num_particles=args.particles,
        stages=stages,
        target_rmse=args.target,
        estimator=args.estimator,
        sigma=args.sigma,
        fitness="closed_form" if args.fitness in ("rmse", "mjx") else args.fitness,
        fisher_samples=args.fisher_samples,
        ng_kernel=args.ng_kernel,
    )
    c3 = DEFAULT_C3[args.estimator] if args.c3 is None else args.c3
    hp = PSOHyperparams.paper(c3=c3) if args.pso == "paper" else None
    hp = hp or PSOHyperparams.constriction(c3=c3)
    if args.ablation == "pso":  # plain PSO: no natural-gradient term
        config = dataclasses.replace(
            config, estimator="none", fisher_samples=None, ng_kernel="xla"
        )
        hp = hp._replace(c3=0.0)
    elif args.ablation == "ng-only":  # one particle, natural-gradient steps only
        if args.estimator == "none":
            raise ValueError("--ablation ng-only needs --estimator exact or enac")
        config = dataclasses.replace(config, num_particles=1)
        hp = PSOHyperparams(
            inertia=0.0, c1=0.0, c2=0.0, c3=1.0 if args.c3 is None else c3
        )
    total = sum(n for _, n in stages)
    with tqdm(total=total, desc="NG-PSO", unit="it", disable=args.quiet) as bar:

        def progress(stage, iteration, rmse):
            bar.set_postfix_str(f"{stage}: best RMSE {rmse:.4f} rad")
            bar.update(iteration - bar.n)

        checkpoint = os.path.join(args.out, "checkpoint.npz")
        os.makedirs(args.out, exist_ok=True)
        try:
            result = train(
                jax.random.key(args.seed),
                spec,
                t,
                y,
                config,
                hp,
                period=period,
                callback=progress,
                checkpoint=checkpoint,
                checkpoint_every=args.checkpoint_every,
                resume=args.resume,
            )
        except KeyboardInterrupt:
            print(
                f"\ninterrupted: state saved to {checkpoint}; rerun the same command "
                "with --resume to continue",
                file=sys.stderr,
            )
            return 130
    out = args.out
    os.makedirs(out, exist_ok=True)
    outputs = np.asarray(closed_form(spec, result.params, t))
    _, yard = harmonic_fit(t, y, period, spec.neurons_per_joint)
    yard_all = float(overall_rmse(yard))
    names = spec.joint_names or tuple(f"joint_{j}" for j in range(spec.num_joints))
    device = jax.devices()[0]
    versions = {}
    for name in ("jax", "jaxlib", "numpy", "optax"):
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    metrics = {
        "rmse_rad": result.rmse,
        "rmse_per_joint_rad": dict(
            zip(names, map(float, result.rmse_per_joint), strict=True)
        ),
        "yardstick_rmse_rad": yard_all,
        "yardstick": f"least squares of a bias + {spec.neurons_per_joint} harmonics of "
        f"the period {period:.4f} s, per joint",
        "ratio_to_yardstick": result.rmse / yard_all if yard_all > 0 else None,
        "iterations": result.iterations,
        "wall_time_s": result.wall_time,
        "device": f"{device.platform}: {device.device_kind}",
        "versions": versions,
        "config": {
            "preset": args.preset,
            "trajectory": source,
            "samples": len(t),
            "period_s": period,
            "seed": args.seed,
            "particles": args.particles,
            "stages": stages,
            "target_rmse": args.target,
            "estimator": args.estimator,
            "fisher_samples": args.fisher_samples,
            "ng_kernel": args.ng_kernel,
            "sigma": args.sigma,
            "pso": args.pso,
            "ablation": args.ablation,
            "hyperparameters": hp._asdict(),
        },
    }
    with open(os.path.join(out, "metrics.json"), "w") as f:
        json.dump(metrics, f, indent=2, default=float)
    np.savez(
        os.path.join(out, "params.npz"),
        **{k: np.asarray(v) for k, v in result.params._asdict().items()},
    )
    with open(os.path.join(out, "history.csv"), "w") as f:
        f.write(",".join(["iteration", "stage", "rmse", *names]) + "\n")
        for k, row in enumerate(result.history):
            total_k = float(np.sqrt(np.mean(row**2)))
            cells = [str(k + 1), result.history_stage[k], f"{total_k:.6g}"]
            f.write(",".join(cells + [f"{x:.6g}" for x in row]) + "\n")
    plot_fit(
        t,
        y,
        outputs,
        names,
        os.path.join(out, "fit.png"),
        title=f"NG-PSO fit, RMSE {result.rmse:.4f} rad (yardstick {yard_all:.4f})",
    )
    plot_learning_curve(
        result.history,
        result.history_stage,
        names,
        os.path.join(out, "learning_curve.png"),
    )
    print(
        f"RMSE {result.rmse:.4f} rad ({result.rmse / yard_all:.2f} x the "
        f"{yard_all:.4f} "
        f"yardstick) after {result.iterations} iterations in {result.wall_time:.1f} s"
    )
    print(
        "wrote metrics.json, params.npz, history.csv, fit.png and learning_curve.png "
        f"to {out}"
    )
    if args.fitness == "mjx":
        return _train_walking(args, spec, result.params, t, y)
    return 0


def _train_walking(args, spec, params, t, y) -> int:
    """Second phase of ``train --fitness mjx``: NG-PSO on the walking score."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from onn_jax.network import closed_form
    from onn_jax.sim import make_biped
    from onn_jax.sim.learn import WalkTrainConfig, train_walking
    from onn_jax.sim.walker import save_controller

    if args.preset != "biped":
        raise ValueError("--fitness mjx needs --preset biped")
    config = WalkTrainConfig(
        num_particles=args.walk_particles,
        iterations=args.walk_iterations,
        horizon=args.walk_horizon,
        estimator="enac" if args.estimator == "enac" else "none",
        backend=args.backend,
        pushes=args.walk_pushes,
        push_force=args.walk_push_force,
    )
    biped = make_biped(np.asarray(closed_form(spec, params, jnp.zeros(1)))[0])

    def progress(iteration, best):
        if not args.quiet:
            print(f"walking NG-PSO {iteration}/{config.iterations}: fitness {best:.4f}")

    res = train_walking(
        jax.random.key(args.seed + 1),
        biped,
        spec,
        params,
        y,
        t,
        config,
        callback=progress,
    )
    info = {
        "score": res.score,
        "history": res.history.tolist(),
        "wall_time_s": res.wall_time,
        "config": dataclasses.asdict(config),
    }
    path = os.path.join(args.out, "controller.npz")
    save_controller(path, res.params, res.gains, info)
    print(f"walking score {res.score:.3f} after {config.iterations} iterations; wrote")
    print(f"{path} and controller.json (evaluate: onn-jax rollout --params {path})")
    return 0


def _rollout(args: argparse.Namespace) -> int:
    """``onn-jax rollout``: walking metrics of a controller, frames and a GIF."""
    import json

    import jax
    import jax.numpy as jnp
    import numpy as np

    from onn_jax.network import NetworkSpec, closed_form
    from onn_jax.sim import Push, make_biped, rollout
    from onn_jax.sim.walker import load_controller, walker_params

    if args.seconds <= 0 or args.rollouts < 1 or args.push < 0:
        raise ValueError("--seconds and --rollouts must be positive, --push >= 0")
    if not args.params:
        params, gains = walker_params()
    elif not os.path.exists(args.params):
        raise ValueError(f"--params: no such file {args.params}")
    else:
        params, gains = load_controller(args.params)
    spec = NetworkSpec.biped(neurons_per_joint=params.w.shape[-1])
    if args.open_loop:
        gains = jax.tree.map(jnp.zeros_like, gains)
    steps = round(args.seconds / spec.dt)
    n = args.rollouts
    batch = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), (params, gains))
    push = (
        Push.random(jax.random.key(args.seed), n, args.push, args.seconds)
        if args.push > 0
        else None
    )
    biped = make_biped(np.asarray(closed_form(spec, params, jnp.zeros(1)))[0])
    if args.backend == "cpu":
        from onn_jax.sim.cpu import rollout_cpu

        metrics = rollout_cpu(biped, spec, batch[0], steps, batch[1], push)
    else:
        metrics = rollout(biped, spec, batch[0], steps, batch[1], push)
    table = {k: np.asarray(v, np.float64) for k, v in metrics._asdict().items()}
    walking = (~table["fell"].astype(bool)) & (table["distance"] > 0)
    summary = {
        "rollouts": n,
        "seconds": args.seconds,
        "push_max_n": args.push,
        "backend": args.backend,
        "open_loop": bool(args.open_loop),
        "share_walking": float(np.mean(walking)),
        "mean_speed_m_s": float(np.mean(table["distance"] / args.seconds)),
        **{f"mean_{k}": float(np.mean(v)) for k, v in table.items()},
    }
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "rollout.json"), "w") as f:
        json.dump(summary, f, indent=2)
    width = max(len(k) for k in summary)
    for k, v in summary.items():
        print(
            f"{k:{width}s}  {v:.4g}" if isinstance(v, float) else f"{k:{width}s}  {v}"
        )
    if args.gif or args.frames:
        from onn_jax.sim.cpu import rollout_cpu
        from onn_jax.sim.render import render_frames, save_gif, save_strip

        one = jax.tree.map(lambda x: x[:1], batch)
        _, qpos = rollout_cpu(biped, spec, one[0], steps, one[1], record=True)
        frames = render_frames(biped.model, qpos[0], every=4)
        if args.frames:
            save_strip(os.path.join(args.out, "frames.png"), frames)
            print(f"wrote {os.path.join(args.out, 'frames.png')}")
        if args.gif:
            save_gif(os.path.join(args.out, "walk.gif"), frames, fps=25.0)
            print(f"wrote {os.path.join(args.out, 'walk.gif')}")
    print(f"wrote {os.path.join(args.out, 'rollout.json')}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    import itertools
    import json

    import jax
    import jax.numpy as jnp
    import numpy as np

    from onn_jax.network import NetworkSpec
    from onn_jax.pso import PSOHyperparams
    from onn_jax.training import TrainConfig, sweep

    if args.seeds < 1 or args.particles < 1:
        raise ValueError("--seeds and --particles must be positive")
    spec = getattr(NetworkSpec, args.preset)()
    t, y, period, source = _load_teaching_signal(args, spec)
    config = TrainConfig(
        num_particles=args.particles,
        stages=_parse_stages(args.stages),
        estimator=args.estimator,
        sigma=args.sigma,
        fisher_samples=args.fisher_samples,
        ng_kernel=args.ng_kernel,
    )
    grid = list(itertools.product(args.inertia, args.c1, args.c2, args.c3))
    rows = [(seed, *g) for g in grid for seed in range(args.seeds)]
    keys = jnp.stack([jax.random.key(args.seed + r[0]) for r in rows])
    cols = np.asarray([r[1:] for r in rows], np.float32)
    hps = PSOHyperparams(
        inertia=cols[:, 0], c1=cols[:, 1], c2=cols[:, 2], c3=cols[:, 3], v_max=0.2
    )
    result = sweep(
        keys, spec, t, y, hps, config, target_rmse=args.target, period=period
    )
    os.makedirs(args.out, exist_ok=True)
    table = []
    for k, (seed, inertia, c1, c2, c3) in enumerate(rows):
        reached = int(result.iterations_to_target[k])
        table.append(
            dict(
                seed=args.seed + seed,
                inertia=inertia,
                c1=c1,
                c2=c2,
                c3=c3,
                rmse=float(result.rmse[k]),
                iterations_to_target=reached if reached > 0 else None,
            )
        )
    with open(os.path.join(args.out, "sweep.json"), "w") as f:
        json.dump(
            {
                "trajectory": source,
                "target_rmse": args.target,
                "estimator": args.estimator,
                "sigma": args.sigma,
                "particles": args.particles,
                "stages": config.stages,
                "runs": table,
            },
            f,
            indent=2,
        )
    with open(os.path.join(args.out, "sweep.csv"), "w") as f:
        f.write("seed,inertia,c1,c2,c3,rmse,iterations_to_target\n")
        for r in table:
            reached = (
                "" if r["iterations_to_target"] is None else r["iterations_to_target"]
            )
            f.write(
                f"{r['seed']},{r['inertia']:g},{r['c1']:g},{r['c2']:g},{r['c3']:g},"
                f"{r['rmse']:.6g},{reached}\n"
            )
    print(f"{len(rows)} runs in one compiled call; wrote sweep.csv, sweep.json")
    print(f"to {args.out}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    """``onn-jax compare``: Table II and Fig. 14 on the pattern suite."""
    import dataclasses
    import shlex

    import jax
    from tqdm import tqdm

    from onn_jax.experiments.compare import CompareConfig, compare, write_outputs
    from onn_jax.gaits import pattern_suite

    base = CompareConfig()
    if args.quick:  # a small suite and budgets, for a check in a minute or two
        base = dataclasses.replace(
            base,
            seeds=2,
            online_epochs=60,
            swarm_epochs=60,
            bias_epochs=10,
            num_particles=16,
            test_cycles=4,
        )
        patterns = pattern_suite(
            args.seed, walking_settings=((0.04, 0.5),), num_random=4
        )
    else:
        patterns = pattern_suite(args.seed)
    changes = {
        k: v
        for k, v in (
            ("seeds", args.seeds),
            ("online_epochs", args.online_epochs),
            ("swarm_epochs", args.swarm_epochs),
            ("num_particles", args.particles),
        )
        if v is not None
    }
    if args.methods:
        changes["methods"] = tuple(args.methods)
    # Flags left out keep the comparison's tuned settings.
    pcpg = {
        k: v
        for k, v in (("eps", args.pcpg_eps), ("eta", args.pcpg_eta))
        if v is not None
    }
    cds = {"coupling": args.cds_coupling} if args.cds_coupling is not None else {}
    config = dataclasses.replace(
        base,
        pcpg=dataclasses.replace(base.pcpg, **pcpg),
        cds_ods=dataclasses.replace(base.cds_ods, **cds),
        **changes,
    )
    total = len(config.methods) * config.seeds
    bar = tqdm(total=total, desc="compare", disable=args.quiet)

    def progress(method, s, run):
        bar.set_postfix_str(f"{method} seed {s}: {run.wall_time:.1f} s")
        bar.update()

    result = compare(jax.random.key(args.seed), patterns, config, progress=progress)
    bar.close()
    write_outputs(result, args.out, "onn-jax " + shlex.join(args.argv or ["compare"]))
    with open(os.path.join(args.out, "table.md")) as f:
        print(f.read())
    print(f"wrote table.md, table.json, per_pattern.csv, curves.png to {args.out}")
    return 0


def _add_training_arguments(parser, *, out: str, particles: int, stages: str) -> None:
    """The options `train` and `sweep` share: data, network, swarm and estimator."""
    parser.add_argument("--trajectory", help="CSV or NPZ file (default: built-in gait)")
    parser.add_argument("--out", default=out, help="output directory")
    parser.add_argument("--preset", choices=("biped", "biped_master"), default="biped")
    parser.add_argument(
        "--particles", type=int, default=particles, help="particles per joint"
    )
    parser.add_argument("--stages", default=stages, help="NAME:ITERS,... in order")
    parser.add_argument(
        "--estimator",
        choices=("exact", "enac", "none"),
        default="exact",
        help="natural gradient term: exact, sampled eNAC, or none (plain PSO)",
    )
    parser.add_argument("--sigma", type=float, default=0.1, help="policy std (rad)")
    parser.add_argument(
        "--fisher-samples",
        type=int,
        default=None,
        metavar="K",
        help="exact estimator from K stratified time steps a generation (about T / K "
        "times cheaper; default: every step)",
    )
    parser.add_argument(
        "--ng-kernel",
        choices=("auto", "xla", "fused"),
        default="auto",
        help="exact estimator through XLA or, on a GPU, the fused Pallas kernel "
        "(auto: the kernel on a GPU)",
    )
    parser.add_argument("--cycles", type=int, default=2, help="gait cycles to train on")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="onn-jax",
        description="Oscillatory neural networks of O-neurons in JAX.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser(
        "simulate",
        help="plot a network's outputs and an O-neuron's response to pulses (Fig. 2)",
        description="Simulate a network with random parameters and write a PNG of its "
        "outputs and of one O-neuron's response to Pa, Pb and Pc pulses (Fig. 2).",
    )
    sim.add_argument("--out", default="demo/onn_simulate.png", help="PNG path to write")
    sim.add_argument(
        "--preset", choices=PRESETS, default="biped", help="network preset"
    )
    sim.add_argument("--seed", type=int, default=0, help="PRNG seed of the parameters")
    sim.add_argument("--steps", type=int, default=400, help="Euler steps to simulate")
    sim.set_defaults(func=_simulate)
    gait = sub.add_parser(
        "gait",
        help="write the built-in NAO walking gait (CSV or NPZ) and a PNG of it",
        description="Generate the NAO-sized ZMP preview-control walk and write its "
        "joint angles (steady-state cycles unless --full) and, beside it, a PNG of "
        "the joint angles, CoM, ZMP and support polygon.",
    )
    gait.add_argument("--out", default="demo/nao_gait.csv", help=".csv or .npz path")
    gait.add_argument("--units", choices=("rad", "deg"), default="rad")
    gait.add_argument("--full", action="store_true", help="include start and stop")
    gait.add_argument("--step-length", type=float, default=0.04, help="m")
    gait.add_argument("--step-period", type=float, default=0.5, help="s")
    gait.add_argument("--com-height", type=float, default=0.26, help="m")
    gait.add_argument("--step-height", type=float, default=0.015, help="m")
    gait.add_argument("--dt", type=float, default=0.01, help="s")
    gait.add_argument("--cycles", type=int, default=4, help="steady gait cycles")
    gait.set_defaults(func=_gait)
    tr = sub.add_parser(
        "train",
        help="train the network on the built-in gait or a trajectory file by NG-PSO",
        description="Train an oscillatory network by natural-gradient PSO "
        "(Algorithm 1) and write metrics.json, params.npz, history.csv, fit.png and "
        "learning_curve.png.",
    )
    _add_training_arguments(
        tr, out="demo/train", particles=64, stages="bias:20,neurons:300,d:20"
    )
    tr.add_argument("--pso", choices=("constriction", "paper"), default="constriction")
    tr.add_argument("--c3", type=float, default=None, help="natural-gradient weight")
    tr.add_argument("--target", type=float, default=0.0, help="stop at this RMSE (rad)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument(
        "--ablation",
        choices=("ng-pso", "pso", "ng-only"),
        default="ng-pso",
        help="NG-PSO, plain PSO (c3 = 0), or natural gradient only (one particle)",
    )
    tr.add_argument(
        "--checkpoint-every",
        type=int,
        default=100,
        metavar="N",
        help="save DIR/checkpoint.npz every N iterations",
    )
    tr.add_argument(
        "--resume",
        action="store_true",
        help="continue from DIR/checkpoint.npz bit for bit",
    )
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.add_argument(
        "--fitness",
        choices=("rmse", "simulate", "fused", "mjx"),
        default="rmse",
        help="RMSE of the closed form, of the simulated network (fused: through the "
        "Pallas kernel on a GPU), or (mjx) RMSE first and then the walking score of "
        "MJX rollouts (writes controller.npz)",
    )
    tr.add_argument("--walk-particles", type=int, default=16)
    tr.add_argument("--walk-iterations", type=int, default=20)
    tr.add_argument("--walk-horizon", type=float, default=10.0, help="s")
    tr.add_argument(
        "--walk-pushes", type=int, default=0, help="pushed rollouts per particle"
    )
    tr.add_argument("--walk-push-force", type=float, default=10.0, help="N")
    tr.add_argument("--backend", choices=("mjx", "cpu"), default="mjx")
    tr.set_defaults(func=_train)
    ro = sub.add_parser(
        "rollout",
        help="walk the simulated biped with a controller: metrics, frames, GIF",
        description="Roll out a controller (controller.npz of train --fitness mjx, "
        "params.npz of train, or the built-in walker) on the MJX biped and write "
        "rollout.json; optionally random pushes, frames.png and walk.gif.",
    )
    ro.add_argument("--params", help="controller or params .npz (default: built-in)")
    ro.add_argument("--out", default="demo/rollout")
    ro.add_argument("--seconds", type=float, default=20.0)
    ro.add_argument("--rollouts", type=int, default=1)
    ro.add_argument("--push", type=float, default=0.0, help="largest push force (N)")
    ro.add_argument("--open-loop", action="store_true", help="feedback gains to zero")
    ro.add_argument("--backend", choices=("mjx", "cpu"), default="mjx")
    ro.add_argument("--seed", type=int, default=0)
    ro.add_argument("--frames", action="store_true", help="write frames.png")
    ro.add_argument("--gif", action="store_true", help="write walk.gif")
    ro.set_defaults(func=_rollout)
    sw = sub.add_parser(
        "sweep",
        help="many NG-PSO runs (seeds x c1, c2, c3, inertia) in one compiled call",
        description="Run every combination of the given hyperparameters for each seed, "
        "all vmapped into one compiled call, and write sweep.csv and sweep.json with "
        "the final RMSE and the iterations to --target.",
    )
    _add_training_arguments(
        sw, out="demo/sweep", particles=32, stages="bias:10,neurons:100"
    )
    sw.add_argument("--seeds", type=int, default=2, help="seeds per setting")
    sw.add_argument("--seed", type=int, default=0, help="first seed")
    sw.add_argument("--inertia", type=float, nargs="+", default=[0.7298])
    sw.add_argument("--c1", type=float, nargs="+", default=[1.49618])
    sw.add_argument("--c2", type=float, nargs="+", default=[1.49618])
    sw.add_argument("--c3", type=float, nargs="+", default=[0.0, 0.5])
    sw.add_argument("--target", type=float, default=0.05, help="RMSE target (rad)")
    sw.set_defaults(func=_sweep)
    cp = sub.add_parser(
        "compare",
        help="Table II: ONN by NG-PSO against PCPG, CDS-ODS and the ablations",
        description="Learn every pattern of the suite (30 walking joints, 70 random "
        "periodic signals) with each method from several seeds; write table.md and "
        "table.json (the four criteria of Table II with error bars), curves.png "
        "(Fig. 14) and per_pattern.csv.",
    )
    cp.add_argument("--out", default="demo/compare", help="output directory")
    cp.add_argument("--quick", action="store_true", help="a small suite and budgets")
    cp.add_argument("--seed", type=int, default=0, help="suite and initialisations")
    cp.add_argument("--seeds", type=int, default=None, help="initialisations a pattern")
    cp.add_argument("--methods", nargs="+", default=None, help="subset of the methods")
    cp.add_argument("--online-epochs", type=int, default=None, help="periods")
    cp.add_argument("--swarm-epochs", type=int, default=None, help="iterations")
    cp.add_argument("--particles", type=int, default=None, help="swarm size")
    cp.add_argument("--pcpg-eps", type=float, default=None, help="PCPG eps (6)")
    cp.add_argument("--pcpg-eta", type=float, default=None, help="PCPG eta (2)")
    cp.add_argument("--cds-coupling", type=float, default=None, help="CDS-ODS K (5)")
    cp.add_argument("--quiet", action="store_true", help="no progress bar")
    cp.set_defaults(func=_compare, argv=None)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "compare":
        # Recorded in the outputs as the command that made them.
        args.argv = list(sys.argv[1:] if argv is None else argv)
    if getattr(args, "steps", 1) < 1:
        print("onn-jax: --steps must be a positive integer", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except ValueError as err:  # bad settings: say why, no traceback
        print(f"onn-jax {args.command}: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
