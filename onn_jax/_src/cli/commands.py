"""The ``onn-jax`` commands: each turns its options into library calls, says what it
does on the console (:mod:`cli.console`) and writes its files through
:mod:`cli.write`. Heavy imports wait inside each command, so that ``--help``
and a bad option answer at once."""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import sys
import time

from onn_jax._src.atomic import check_target
from onn_jax._src.cli import console, robots, write
from onn_jax._src.host import check_host

# The largest seed: jax.random.key takes a 64-bit integer, and sweep adds the run.
MAX_SEED = 2**62 - 1


def simulate(args: argparse.Namespace) -> int:
    import jax

    from onn_jax._src.figures import plot_simulation
    from onn_jax._src.network import NetworkSpec, init_params

    if not args.out.lower().endswith((".png", ".pdf", ".svg")):
        raise ValueError(f"--out must end in .png, .pdf or .svg, got {args.out!r}")
    check_target(args.out)  # before the work, not after it
    spec = getattr(NetworkSpec, args.preset)()
    # The outputs and the neurons' states, float64 on the host for the plot.
    row = 8 * spec.num_joints * (1 + 3 * spec.neurons_per_joint)
    check_host(args.steps * row, f"--steps {args.steps}", each=row, unit="steps")
    params = init_params(jax.random.key(args.seed), spec)
    write.parent_directory(args.out)
    title = f"{args.preset} network, random parameters (seed {args.seed})"
    plot_simulation(spec, params, args.steps, args.out, title=title)
    print(f"wrote {args.out}")
    return 0


def gait(args: argparse.Namespace) -> int:
    from onn_jax._src.figures import plot_gait
    from onn_jax._src.gaits.files import Trajectory, save_trajectory
    from onn_jax._src.gaits.walk import nao_walk, steady_cycles

    if not args.out.endswith((".csv", ".npz")):
        raise ValueError(f"--out must end in .csv or .npz, got {args.out!r}")
    walk = nao_walk(
        step_length=args.step_length, step_period=args.step_period,
        com_height=args.com_height, step_height=args.step_height, dt=args.dt,
        num_cycles=args.cycles,
    )  # fmt: skip
    if args.full:
        trajectory = Trajectory(walk.t, walk.joints)
    else:
        trajectory = Trajectory(*steady_cycles(walk))
    write.parent_directory(args.out)
    save_trajectory(args.out, trajectory, units=args.units)
    png = os.path.splitext(args.out)[0] + ".png"
    plot_gait(walk, png)
    print(f"wrote {args.out} ({len(trajectory.t)} samples) and {png}")
    return 0


# -- train and sweep ------------------------------------------------------------------


def load_teaching_signal(args, spec):
    """The :class:`onn_jax.gaits.TeachingSignal` of ``--trajectory`` (or the built-in
    gait, the simulated biped's with ``--fitness mjx``) on the network's step."""
    from onn_jax._src.gaits.signal import teaching_signal

    walk, source = None, None
    if not args.trajectory and getattr(args, "fitness", "rmse") == "mjx":
        from onn_jax._src.sim.controller import walking_gait

        walk = walking_gait(num_cycles=max(args.cycles, 1))
        source = "built-in NAO gait for the simulated biped (walking_gait)"
    try:
        signal = teaching_signal(
            spec.dt, args.trajectory or None, period=getattr(args, "period", None),
            cycles=getattr(args, "cycles", 2),
            whole_cycles=getattr(args, "whole_cycles", False),
            ensemble=getattr(args, "ensemble", False), gait=walk,
        )  # fmt: skip
    except ValueError as err:  # name the options, not the arguments
        text = str(err)
        for name in ("trajectory", "period"):
            if text.startswith(name):
                text = "--" + text
        raise ValueError(text) from None
    return signal if source is None else signal._replace(source=source)


def network_and_signal(args):
    """The network of ``--preset`` and ``--neurons`` and the teaching signal on its
    time step: ``(spec, signal, needed)``, ``needed (J,)`` the neurons each joint
    needs with ``--neurons auto`` (else None)."""
    from onn_jax._src.network import NetworkSpec

    make = getattr(NetworkSpec, args.preset)
    if args.neurons != "auto":
        spec = make(neurons_per_joint=args.neurons)
        return spec, load_teaching_signal(args, spec), None
    from onn_jax._src.sizing import sized_spec

    spec = make()
    signal = load_teaching_signal(args, spec)
    sized, needed = sized_spec(
        spec, signal.t, signal.y, signal.period, tolerance=args.fit_tolerance,
        max_neurons=args.max_neurons,
    )  # fmt: skip
    if sized.dt != spec.dt:  # a finer Euler step: the signal on its grid
        signal = load_teaching_signal(args, sized)
    return sized, signal, needed


def config_from(cls, args, prefix="", **more):
    """The config dataclass ``cls`` of a command's options: every field that the
    command offers (``options.add_config_options``, under ``prefix``), by name, and
    ``more``."""
    from onn_jax._src import fields

    offered = [f.name for _, f in fields.options(cls) if hasattr(args, prefix + f.name)]
    return cls(**{name: getattr(args, prefix + name) for name in offered}, **more)


def train_config(args, **more):
    """The :class:`onn_jax.TrainConfig` of a command's options (:func:`config_from`)."""
    from onn_jax._src.training.config import TrainConfig

    return config_from(TrainConfig, args, **more)


def say_signal(args, spec, signal, needed) -> None:
    from onn_jax._src.gaits.signal import say_period

    if not args.quiet:
        samples = f"{len(signal.t)} samples, {say_period(signal)}"
        print(f"teaching signal: {signal.source}, {samples}")
        print(console.say_network(spec, needed))


def train(args: argparse.Namespace) -> int:
    import jax

    from onn_jax._src import backend
    from onn_jax._src.pso import PSOHyperparams
    from onn_jax._src.report import fit_report, fit_summary
    from onn_jax._src.training.checkpoint import CheckpointError
    from onn_jax._src.training.config import DEFAULT_C3, ablation
    from onn_jax._src.training.driver import train as fit
    from onn_jax._src.training.problem import validate_inputs

    if args.robot is not None and args.fitness != "mjx":
        raise ValueError("--robot trains in simulation: give --fitness mjx too")
    with write.output_directory(args.out) as out:
        spec, signal, needed = network_and_signal(args)
        if args.fitness == "mjx":  # a bad robot or mapping fails before training
            robots.check_robot(args, spec)
        t, y, period = signal.t, signal.y, signal.period
        fitness = "closed_form" if args.fitness in ("rmse", "mjx") else args.fitness
        config = train_config(args, fitness=fitness)
        preset = (
            PSOHyperparams.paper if args.pso == "paper" else PSOHyperparams.constriction
        )
        c3 = DEFAULT_C3[args.estimator] if args.c3 is None else args.c3
        ng_c3 = 1.0 if args.c3 is None else args.c3
        config, hp = ablation(args.ablation, config, preset(c3=c3), ng_c3)
        checkpoint = os.path.join(out, "checkpoint.npz")
        if args.resume and not os.path.exists(checkpoint):
            print(
                f"onn-jax train: --resume: no checkpoint at {checkpoint}; starting a "
                "fresh run", file=sys.stderr,
            )  # fmt: skip
        elif not args.resume and os.path.exists(checkpoint) and not args.quiet:
            print(
                f"onn-jax train: {checkpoint} is replaced by this fresh run (pass "
                "--resume to continue it instead)", file=sys.stderr,
            )  # fmt: skip
        validate_inputs(spec, t, y, config, period)  # before "compiling"
        say_signal(args, spec, signal, needed)
        label = "PSO" if config.estimator == "none" else "NG-PSO"  # c3 = 0 or not
        progress = console.TrainProgress(config.stages, args.quiet, label)
        began = time.time()
        try:
            result = fit(
                jax.random.key(args.seed), spec, t, y, config, hp, period=period,
                callback=progress, checkpoint=checkpoint,
                checkpoint_every=args.checkpoint_every, resume=args.resume,
            )  # fmt: skip
            progress.close(finished=True)
        except KeyboardInterrupt:
            progress.close()
            saved = os.path.exists(checkpoint) and os.path.getmtime(checkpoint) >= began
            what = "terminated" if console.TERMINATED.is_set() else "interrupted"
            print(
                f"\n{what}: state saved to {checkpoint}; rerun the same command "
                "with --resume to continue"
                if saved
                else f"\n{what} before the first iteration: nothing to resume",
                file=sys.stderr,
            )
            return 143 if console.TERMINATED.is_set() else 130
        except CheckpointError as err:
            raise ValueError(f"--resume: {err}, or run without --resume") from None
        finally:
            progress.close()
        n = spec.neurons_per_joint
        names = spec.joint_names or tuple(f"joint_{j}" for j in range(spec.num_joints))
        report = fit_report(
            result.rmse_per_joint, t, y, period, signal.data_period, n, names
        )
        device = jax.devices()[0]
        metrics = {
            **report,
            "rmse_rad": result.rmse,
            "period_source": signal.period_source,
            "period_confidence": signal.confidence,
            "iterations": result.iterations,
            "wall_time_s": result.wall_time,
            "device": f"{device.platform}: {device.device_kind}",
            "versions": backend.library_versions(),
            "config": {
                "preset": args.preset,
                "neurons_per_joint": n,
                "neurons_needed": None if needed is None else needed.tolist(),
                "fit_tolerance_rad": args.fit_tolerance,
                "v1_max": spec.v1_max,
                "dt": spec.dt,
                "trajectory": signal.source,
                "samples": len(t),
                "period_s": period,
                "seed": args.seed,
                "pso": args.pso,
                "ablation": args.ablation,
                "hyperparameters": hp._asdict(),  # never None: ablation returns one
                "train_config": dataclasses.asdict(config),  # every field, as run
            },
        }
        write.write_training(out, spec, result, t, y, metrics, names)
        times = f"{result.iterations} iterations in {result.wall_time:.1f} s"
        print(f"RMSE {result.rmse:.4f} rad, all joints together, after {times}")
        for line in fit_summary(report, n):
            print(f"  {line}")
        print(
            "wrote metrics.json, params.npz, history.csv, fit.png, learning_curve.png "
            f"and checkpoint.npz to {out}"
        )
        if args.fitness == "mjx":
            return robots.train_walking(args, spec, result.params, t, y)
    return 0


SWEEP_CALL = 1024  # runs a compiled call of `sweep`


def sweep(args: argparse.Namespace) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np
    from tqdm import tqdm

    from onn_jax._src.pso import PSOHyperparams
    from onn_jax._src.training.driver import sweep, sweep_budget

    if args.seed + args.seeds > MAX_SEED:
        raise ValueError(f"--seed + --seeds must be at most {MAX_SEED}")
    with write.output_directory(args.out) as out:
        spec, signal, needed = network_and_signal(args)
        config = train_config(args)
        budget = sweep_budget(config)  # before the target's fit and the compile
        say_signal(args, spec, signal, needed)
        target = args.target
        if target is None:  # the yardstick: a start near it, training below it
            if signal.period is None:
                raise ValueError("--target: no period for the yardstick; give one")
            from onn_jax._src.fitness import overall_rmse
            from onn_jax._src.report import yardstick

            n = spec.neurons_per_joint
            fits, best = yardstick(
                signal.t, signal.y, signal.period, signal.data_period, n
            )
            target = float(overall_rmse(fits[best]))
            if not args.quiet:
                print(
                    f"target: {target:.4g} rad, the least-squares fit of a bias and "
                    f"{n} harmonics of the period"
                )
        settings = len(args.inertia) * len(args.c1) * len(args.c2) * len(args.c3)
        runs = settings * args.seeds
        # A run's swarms (position, velocity, best: float32) and its history.
        dims = spec.num_joints * (3 * spec.neurons_per_joint + 2)
        rows_kept = budget + config.chunk
        each = 12 * config.num_particles * dims + 4 * rows_kept * (spec.num_joints + 1)
        check_host(runs * each, f"a sweep of {runs} runs ({settings} settings x "
                   f"{args.seeds} seeds)", each=each, unit="runs")  # fmt: skip
        grid = list(itertools.product(args.inertia, args.c1, args.c2, args.c3))
        rows = [(seed, *g) for g in grid for seed in range(args.seeds)]
        keys = jnp.stack([jax.random.key(args.seed + r[0]) for r in rows])
        cols = np.asarray([r[1:] for r in rows], np.float32)
        # Calls of at most SWEEP_CALL runs (the last padded: one compile), so that a
        # large grid shows its progress and time left; the runs are independent.
        size = min(len(rows), SWEEP_CALL)
        calls = -(-len(rows) // size)
        text = f"compiling and running {len(rows)} runs of {budget} iterations"
        parts = []
        with console.step(text, args.quiet or calls > 1):
            for first in tqdm(range(0, len(rows), size), desc="sweep", unit="call",
                              disable=args.quiet or calls == 1):  # fmt: skip
                pick = np.minimum(np.arange(first, first + size), len(rows) - 1)
                hps = PSOHyperparams(*cols[pick].T, v_max=0.2)
                parts.append(sweep(
                    keys[pick], spec, signal.t, signal.y, hps, config,
                    target_rmse=target, period=signal.period,
                ))  # fmt: skip
        result = type(parts[0])(
            *(np.concatenate(f)[: len(rows)] for f in zip(*parts, strict=True))
        )
        runs = []
        for k, (seed, *g) in enumerate(rows):
            reached = int(result.iterations_to_target[k])
            runs.append(
                dict(
                    seed=args.seed + seed,
                    **dict(
                        zip(("inertia", "c1", "c2", "c3"), map(float, g), strict=True)
                    ),
                    rmse=float(result.rmse[k]),
                    iterations_to_target=reached if reached > 0 else None,
                )
            )
        meta = {
            "trajectory": signal.source, "period_s": signal.period,
            "period_source": signal.period_source, "target_rmse": target,
            "train_config": dataclasses.asdict(config),
        }  # fmt: skip
        write.write_sweep(out, meta, runs)
        summary = []
        for g in grid:
            mine = [r for r in runs if (r["inertia"], r["c1"], r["c2"], r["c3"]) == g]
            rmse = np.asarray([r["rmse"] for r in mine])
            hits = [r["iterations_to_target"] for r in mine]
            hits = [h for h in hits if h is not None]
            summary.append(
                dict(
                    inertia=g[0], c1=g[1], c2=g[2], c3=g[3],
                    median=float(np.median(rmse)), best=float(rmse.min()),
                    worst=float(rmse.max()), reached=f"{len(hits)}/{len(mine)}",
                    iterations=float(np.median(hits)) if hits else None,
                )
            )  # fmt: skip
        print(
            f"final RMSE (rad, all joints) over {args.seeds} seeds a setting; "
            f"'reached': runs that got below --target {target:.4g} rad, "
            "'iterations': their median iterations to it"
        )
        heads = ("inertia", "c1", "c2", "c3", "median", "best", "worst", "reached",
                 "iterations")  # fmt: skip
        formats = ("g", "g", "g", "g", ".4f", ".4f", ".4f", "s", ".0f")
        columns = [(h, h, f) for h, f in zip(heads, formats, strict=True)]
        print(console.table(summary, columns))
        print(f"wrote sweep.csv and sweep.json ({len(rows)} runs) to {out}")
    return 0


# -- compare ------------------------------------------------------------------------

RK4_BOUND = 2.785  # the classical Runge-Kutta step's stable interval on the real axis


def compare(args: argparse.Namespace) -> int:
    """``onn-jax compare``: Table II and Fig. 14 on the pattern suite."""
    import shlex

    import jax
    from tqdm import tqdm

    from onn_jax._src.experiments.compare import CompareConfig, compare
    from onn_jax._src.experiments.table import write_outputs
    from onn_jax._src.gaits.patterns import pattern_suite

    base = CompareConfig()
    if args.quick:  # a small suite and budgets, for a check in a minute or two
        base = dataclasses.replace(
            base, seeds=2, online_epochs=60, swarm_epochs=60, bias_epochs=10,
            num_particles=16, test_cycles=4,
        )  # fmt: skip
        patterns = pattern_suite(
            args.seed, walking_settings=((0.04, 0.5),), num_random=4
        )
    else:
        patterns = pattern_suite(args.seed)
    if args.swarm_epochs is not None and args.swarm_epochs <= base.bias_epochs:
        raise ValueError(
            f"--swarm-epochs must be > {base.bias_epochs}, the bias-only iterations "
            f"a swarm run begins with; got {args.swarm_epochs}"
        )
    given = {
        "seeds": args.seeds, "online_epochs": args.online_epochs,
        "swarm_epochs": args.swarm_epochs, "num_particles": args.particles,
    }  # fmt: skip
    changes = {k: v for k, v in given.items() if v is not None}
    if args.methods:
        changes["methods"] = tuple(args.methods)
    # Flags left out keep the comparison's tuned settings.
    pcpg = {k: v for k, v in (("eps", args.pcpg_eps), ("eta", args.pcpg_eta))
            if v is not None}  # fmt: skip
    cds = {"coupling": args.cds_coupling} if args.cds_coupling is not None else {}
    config = dataclasses.replace(
        base,
        pcpg=dataclasses.replace(base.pcpg, **pcpg),
        cds_ods=dataclasses.replace(base.cds_ods, **cds),
        **changes,
    )
    # RK4 is stable on the real axis while rate * h < 2.785; the online learners'
    # gains are rates (1/s) and h the longest pattern's period over its steps.
    h = max(p.period for p in patterns) / config.steps_per_period
    for flag, rate in (("--pcpg-eps", config.pcpg.eps), ("--pcpg-eta", config.pcpg.eta),
                       ("--cds-coupling", config.cds_ods.coupling)):  # fmt: skip
        if rate * h >= RK4_BOUND:
            raise ValueError(
                f"{flag} must be < {RK4_BOUND / h:.4g} (RK4's stability bound "
                f"2.785 / h for its step h = {h:.3g} s), got {rate:g}"
            )
    with write.output_directory(args.out) as out:
        total = len(config.methods) * config.seeds
        bar = tqdm(total=total, desc="compare", unit="run", disable=args.quiet)

        def progress(method, s, run):
            if run is None:  # starting; a method's first seed compiles
                state = "compiling and running" if s == 0 else "running"
                bar.set_postfix_str(f"{method} seed {s}: {state}")
                return
            bar.set_postfix_str(f"{method} seed {s}: {run.wall_time:.1f} s")
            bar.update()

        try:
            result = compare(
                jax.random.key(args.seed), patterns, config, progress=progress
            )
        finally:
            bar.close()
        write_outputs(result, out, "onn-jax " + shlex.join(args.argv or ["compare"]))
        with open(os.path.join(out, "table.md")) as f:
            print(f.read())
        print(f"wrote table.md, table.json, per_pattern.csv, curves.png to {out}")
    return 0
