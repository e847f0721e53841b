"""The ``onn-jax`` command line: parse and check the options, call the library, report.

Every bad input ends in one line on stderr that names the option and what it takes,
and exit status 2; Ctrl-C ends a run with status 130 (``train`` saves its state
first). Long steps say what they are doing: XLA's compile, then a progress bar or a
timer.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.metadata
import itertools
import json
import math
import os
import sys
import time
import warnings
from typing import NamedTuple

PRESETS = ("biped", "biped_master", "single_joint")
# The largest seed: jax.random.key takes a 64-bit integer, and sweep adds the run.
MAX_SEED = 2**62 - 1


# -- parsing ----------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error: no usage block above it."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, unless it is a flag or has none
    (then the help says what leaving it out does)."""

    def _get_help_string(self, action):
        default = action.default
        if default is None or default is False or default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def _number(kind=float, *, low=None, high=None, above=None):
    """An argparse type: a finite ``kind`` within ``[low, high]`` (or ``> above``)."""

    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            name = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {name}, got {text!r}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if above is not None and not value > above:
            raise argparse.ArgumentTypeError(f"must be > {above}, got {text}")
        if low is not None and value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {text}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be <= {high}, got {text}")
        return value

    return parse


POSITIVE_INT = _number(int, low=1)
COUNT = _number(int, low=0)
SEED = _number(int, low=0, high=MAX_SEED)
POSITIVE = _number(float, above=0)
NON_NEGATIVE = _number(float, low=0)
FINITE = _number(float)


def stage_list(text: str) -> tuple[tuple[str, int], ...]:
    """``--stages NAME:ITERATIONS,...``."""
    stages = []
    for item in text.split(","):
        name, _, iters = item.partition(":")
        if not iters.strip().isdigit():
            raise argparse.ArgumentTypeError(
                f"items are NAME:ITERATIONS (bias, neurons, d or all), got {item!r}"
            )
        stages.append((name.strip(), int(iters)))
    return tuple(stages)


# -- what every long command shares -------------------------------------------------


@contextlib.contextmanager
def output_directory(path: str):
    """Create ``path`` and hold a lock on it for the run: a second run on the same
    directory is refused while the first holds it (the lock ends with the process)."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"--out {path} is a file, not a directory")
    os.makedirs(path, exist_ok=True)
    lock = os.path.join(path, ".onn-jax.lock")
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise ValueError(
                    f"--out {path} is in use by another onn-jax run; wait for it or "
                    "give another --out"
                ) from None
        yield path
    finally:
        os.close(fd)


@contextlib.contextmanager
def _step(text: str, quiet: bool):
    """Say what a long step without its own progress does, then how long it took.
    On a terminal the elapsed time counts up meanwhile."""
    if quiet:
        yield
        return
    start = time.perf_counter()
    if sys.stderr.isatty():
        from rich.console import Console

        with Console(stderr=True).status(f"{text} ...", spinner="line"):
            yield
    else:
        print(f"{text} ...", file=sys.stderr, flush=True)
        yield
    print(f"{text}: done in {time.perf_counter() - start:.1f} s", file=sys.stderr)


def _warnings_as_lines(command: str):
    """Show library warnings (a trajectory's unlikely units, say) as one line."""

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"onn-jax {command}: warning: {message}", file=sys.stderr)

    warnings.showwarning = show


def _compilation_cache() -> None:
    """Keep XLA's compiled programs on disk between runs (JAX's persistent
    compilation cache), so that a second run of the same settings starts in seconds
    instead of after the compile. ``JAX_COMPILATION_CACHE_DIR`` chooses the folder
    (default ``~/.cache/onn_jax/xla``, capped at 1 GB; a folder given there keeps
    JAX's own size setting); ``ONN_JAX_CACHE=0`` turns it off."""
    import jax

    if os.environ.get("ONN_JAX_CACHE", "1") == "0":
        return
    if jax.config.jax_compilation_cache_dir:
        # A folder of the user's: its size policy is theirs too. JAX's size cap
        # needs a time stamp beside every entry, which writers without the cap do
        # not leave, so capping a shared folder would fail on their entries.
        return
    base = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
    jax.config.update("jax_compilation_cache_dir", os.path.join(base, "onn_jax", "xla"))
    if jax.config.jax_compilation_cache_max_size == -1:
        jax.config.update("jax_compilation_cache_max_size", 2**30)


def _versions() -> dict:
    out = {}
    for name in ("jax", "jaxlib", "numpy", "optax", "mujoco", "mujoco-mjx"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def _strict(value):
    """``value`` with every non-finite float as None: JSON has no NaN."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


def _write_json(path: str, payload) -> None:
    import numpy as np

    def plain(x):
        if hasattr(x, "__array__"):  # NumPy and JAX scalars and arrays
            return np.asarray(x).tolist()
        raise TypeError(f"not JSON: {type(x).__name__}")

    text = json.dumps(payload, indent=2, default=plain)
    with open(path, "w") as f:
        json.dump(_strict(json.loads(text)), f, indent=2, allow_nan=False)


def _table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """A plain-text table: ``columns`` are ``(key, heading, format)``."""
    cells = [[format(r[k], f) if r[k] is not None else "-" for k, _, f in columns]
             for r in rows]  # fmt: skip
    widths = [
        max(len(h), *(len(c[i]) for c in cells)) for i, (_, h, _) in enumerate(columns)
    ]
    line = "  ".join(h.rjust(w) for (_, h, _), w in zip(columns, widths, strict=True))
    body = [
        "  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells
    ]
    return "\n".join([line, *body])


# -- simulate, gait -------------------------------------------------------------------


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
        raise ValueError(f"--out must end in .csv or .npz, got {args.out!r}")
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


# -- train --------------------------------------------------------------------------


class _Signal(NamedTuple):
    """The teaching signal of `train` and `sweep`, and where its period came from."""

    t: object  # (T,) s
    y: object  # (T, J) rad
    period: float  # s
    source: str  # the file, or the built-in gait
    period_source: str  # "detected", "given" or "built-in gait"
    confidence: float | None  # of a detected period
    data_period: float  # s: detected on the file's samples, or the built-in gait's


def _neurons(text: str):
    """``--neurons``: a positive integer or ``auto``."""
    if text == "auto":
        return text
    return POSITIVE_INT(text)


def _network_and_signal(args):
    """The network of ``--preset`` and ``--neurons`` and the teaching signal on its
    time step: ``(spec, signal, needed)``, ``needed (J,)`` the neurons each joint
    needs with ``--neurons auto`` (else None)."""
    from onn_jax.network import NetworkSpec

    make = getattr(NetworkSpec, args.preset)
    if args.neurons != "auto":
        spec = make(neurons_per_joint=args.neurons)
        return spec, load_teaching_signal(args, spec), None
    from onn_jax.sizing import sized_spec

    spec = make()
    signal = load_teaching_signal(args, spec)
    sized, needed = sized_spec(
        spec, signal.t, signal.y, signal.period, tolerance=args.fit_tolerance,
        max_neurons=args.max_neurons,
    )  # fmt: skip
    if sized.dt != spec.dt:  # a finer Euler step: the signal on its grid
        signal = load_teaching_signal(args, sized)
    return sized, signal, needed


def _say_network(spec, needed) -> str:
    text = f"network: {spec.neurons_per_joint} O-neurons a joint"
    if needed is not None:
        text += (
            f" (--neurons auto: the joints need {', '.join(map(str, needed))}; "
            f"v1 up to {spec.v1_max:.3g} rad/s, dt {spec.dt:.4g} s)"
        )
    return text


def load_teaching_signal(args, spec) -> _Signal:
    """--trajectory (its period detected on its own samples, before resampling, or
    --period) or the built-in gait."""
    import numpy as np

    from onn_jax.gaits import (
        ensemble_cycle,
        load_trajectory,
        nao_walk,
        resample,
        steady_cycles,
        trim_cycles,
    )

    given = getattr(args, "period", None)
    if args.trajectory:
        if os.path.isdir(args.trajectory):
            raise ValueError(f"--trajectory {args.trajectory} is a directory")
        if not os.path.exists(args.trajectory):
            raise ValueError(f"--trajectory: no such file {args.trajectory}")
        traj = load_trajectory(args.trajectory)  # its period, on its own samples
        source = args.trajectory
        ensemble = getattr(args, "ensemble", False)
        if ensemble or getattr(args, "whole_cycles", False):  # the mean's are whole
            cut = ensemble_cycle if ensemble else trim_cycles
            traj = cut(traj, getattr(args, "period", None))
            what = "the mean of its whole cycles" if ensemble else "whole cycles"
            source = f"{source} ({what})"
        fine = resample(traj, spec.dt)
        signal = _Signal(
            fine.t,
            fine.values,
            traj.period,
            source,
            "detected",
            traj.period_confidence,
            traj.period,
        )
    else:
        if getattr(args, "fitness", "rmse") == "mjx":
            from onn_jax.sim.walker import walking_gait

            gait = walking_gait(num_cycles=max(args.cycles, 1))
            source = "built-in NAO gait for the simulated biped (walking_gait)"
        else:
            gait = nao_walk(dt=spec.dt, num_cycles=max(args.cycles, 1))
            source = "built-in NAO gait (nao_walk)"
        t, y = steady_cycles(gait, args.cycles)
        signal = _Signal(
            np.asarray(t),
            np.asarray(y),
            gait.period,
            source,
            "built-in gait",
            None,
            gait.period,
        )
    if given is not None:
        span = float(signal.t[-1] - signal.t[0] + np.median(np.diff(signal.t)))
        if given > span / 2 * (1 + 1e-9):
            raise ValueError(
                f"--period {given:g} s is longer than half the record ({span:.3g} s): "
                "training needs at least two cycles"
            )
        signal = signal._replace(period=given, period_source="given", confidence=None)
    return signal


def say_period(signal: _Signal) -> str:
    if signal.period_source == "detected":
        how = f"detected on the file's samples, confidence {signal.confidence:.2f}"
    elif signal.period_source == "given":
        how = f"given by --period; the data's own is {signal.data_period:.4f} s"
    else:
        how = "of the built-in gait"
    return f"period {signal.period:.4f} s ({how})"


def _train_config(args, **more):
    """The :class:`onn_jax.TrainConfig` of the options `train` and `sweep` share."""
    from onn_jax.training import TrainConfig

    return TrainConfig(
        num_particles=args.particles,
        stages=args.stages,
        estimator=args.estimator,
        sigma=args.sigma,
        fisher_samples=args.fisher_samples,
        ng_kernel=args.ng_kernel,
        init=args.init,
        **more,
    )


class TrainProgress:
    """``train``'s callback on the console: a "compiling" line if the first chunk
    has not returned within a second (checks that fail fail sooner, so a bad input
    stays one line), then a bar whose total is the iterations still planned (a stage
    that stops early gives its unused budget back), ending at 100%."""

    def __init__(self, stages, quiet: bool):
        import threading

        self.stages = [(n, b) for n, b in stages if b > 0]
        self.quiet = quiet
        self.bar = None
        self.stage = 0  # index into self.stages
        self.spent = 0  # iterations of the current stage
        self.start = time.perf_counter()
        self.said = threading.Event()
        self.timer = threading.Timer(1.0, self._compiling)
        if not quiet:
            self.timer.start()

    def _compiling(self):
        self.said.set()
        print(
            "compiling the training step (XLA; about 15 s on a 2-core CPU) ...",
            file=sys.stderr,
            flush=True,
        )

    def __call__(self, name: str, iteration: int, rmse: float):
        if self.quiet:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.timer.cancel()
            if self.said.is_set():
                print(
                    f"compiled and ran the first chunk in "
                    f"{time.perf_counter() - self.start:.1f} s",
                    file=sys.stderr,
                )
            total = sum(b for _, b in self.stages)
            self.bar = tqdm(total=total, desc="NG-PSO", unit="it", file=sys.stderr)
            # A resumed run starts part way: the stages before this one count as
            # spent, and this one's share of the iterations so far as its own.
            names = [n for n, _ in self.stages]
            self.stage = names.index(name) if name in names else 0
            before = sum(b for _, b in self.stages[: self.stage])
            self.spent = max(iteration - before, 0)
            self.bar.set_postfix_str(f"{name}: best RMSE {rmse:.4f} rad")
            self.bar.update(iteration)
            return
        done = iteration - self.bar.n
        # Move on to this chunk's stage; stages left early give back their budget.
        while self.stage < len(self.stages) - 1 and (
            self.stages[self.stage][0] != name
            or self.spent >= self.stages[self.stage][1]
        ):
            self.bar.total -= self.stages[self.stage][1] - self.spent
            self.stage, self.spent = self.stage + 1, 0
        self.spent += done
        self.bar.set_postfix_str(f"{name}: best RMSE {rmse:.4f} rad")
        self.bar.update(done)

    def close(self):
        self.timer.cancel()
        if self.bar is not None:
            self.bar.total = self.bar.n  # the stages that stopped early
            self.bar.refresh()
            self.bar.close()
            self.bar = None


def _train(args: argparse.Namespace) -> int:
    import jax
    import numpy as np

    from onn_jax.figures import plot_fit, plot_learning_curve
    from onn_jax.fitness import harmonic_fit, harmonic_spectrum, overall_rmse
    from onn_jax.network import closed_form
    from onn_jax.pso import PSOHyperparams
    from onn_jax.training import DEFAULT_C3, CheckpointError, train, validate_inputs

    with output_directory(args.out) as out:
        spec, signal, needed = _network_and_signal(args)
        t, y, period, source = signal.t, signal.y, signal.period, signal.source
        config = _train_config(
            args,
            target_rmse=args.target,
            fitness="closed_form" if args.fitness in ("rmse", "mjx") else args.fitness,
        )
        c3 = DEFAULT_C3[args.estimator] if args.c3 is None else args.c3
        make = (
            PSOHyperparams.paper if args.pso == "paper" else PSOHyperparams.constriction
        )
        hp = make(c3=c3)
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
        checkpoint = os.path.join(out, "checkpoint.npz")
        if args.resume and not os.path.exists(checkpoint):
            print(
                f"onn-jax train: --resume: no checkpoint at {checkpoint}; starting a "
                "fresh run",
                file=sys.stderr,
            )
        elif not args.resume and os.path.exists(checkpoint) and not args.quiet:
            print(
                f"onn-jax train: {checkpoint} is replaced by this fresh run (pass "
                "--resume to continue it instead)",
                file=sys.stderr,
            )
        validate_inputs(spec, t, y, config, period)  # before the "compiling" line
        if not args.quiet:
            print(f"teaching signal: {source}, {len(t)} samples, {say_period(signal)}")
            print(_say_network(spec, needed))
        progress = TrainProgress(config.stages, args.quiet)
        began = time.time()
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
            progress.close()
            saved = os.path.exists(checkpoint) and os.path.getmtime(checkpoint) >= began
            print(
                f"\ninterrupted: state saved to {checkpoint}; rerun the same command "
                "with --resume to continue"
                if saved
                else "\ninterrupted before the first iteration: nothing to resume",
                file=sys.stderr,
            )
            return 130
        except CheckpointError as err:
            raise ValueError(f"--resume: {err}, or run without --resume") from None
        finally:
            progress.close()
        outputs = np.asarray(closed_form(spec, result.params, t))
        n = spec.neurons_per_joint
        # The yardstick is the better of the fits at the period in use and at the
        # data's own, so that a wrong --period cannot make a wrong fit look optimal.
        fits = {p: harmonic_fit(t, y, p, n)[1] for p in {period, signal.data_period}}
        yard_period = min(fits, key=lambda p: float(overall_rmse(fits[p])))
        yard = fits[yard_period]
        yard_all = float(overall_rmse(yard))
        names = spec.joint_names or tuple(f"joint_{j}" for j in range(spec.num_joints))
        device = jax.devices()[0]
        ratio = result.rmse / yard_all if yard_all > 0 else None
        spectrum = harmonic_spectrum(t, y, period, 8)  # (J, 8)
        per_joint = {
            name: {
                "rmse_rad": float(result.rmse_per_joint[j]),
                "yardstick_rmse_rad": float(yard[j]),
                "ratio": float(result.rmse_per_joint[j] / yard[j]) if yard[j] else None,
                "variance_in_harmonics_1_to_8": [float(x) for x in spectrum[j]],
                f"variance_beyond_{n}_harmonics": float(1 - spectrum[j, :n].sum()),
            }
            for j, name in enumerate(names)
        }
        metrics = {
            "rmse_rad": result.rmse,
            "rmse_per_joint_rad": dict(
                zip(names, map(float, result.rmse_per_joint), strict=True)
            ),
            "yardstick_rmse_rad": yard_all,
            "yardstick": f"least squares of a bias + {n} harmonics of the period "
            f"{yard_period:.4f} s, per joint",
            "yardstick_period_s": yard_period,
            "yardstick_at_period_in_use_rad": float(overall_rmse(fits[period])),
            "ratio_to_yardstick": ratio,
            "period_s": period,
            "period_source": signal.period_source,
            "period_confidence": signal.confidence,
            "per_joint": per_joint,
            "iterations": result.iterations,
            "wall_time_s": result.wall_time,
            "device": f"{device.platform}: {device.device_kind}",
            "versions": _versions(),
            "config": {
                "preset": args.preset,
                "neurons_per_joint": spec.neurons_per_joint,
                "neurons_needed": None if needed is None else needed.tolist(),
                "fit_tolerance_rad": args.fit_tolerance,
                "v1_max": spec.v1_max,
                "dt": spec.dt,
                "init": args.init,
                "trajectory": source,
                "samples": len(t),
                "period_s": period,
                "seed": args.seed,
                "particles": args.particles,
                "stages": args.stages,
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
        _write_json(os.path.join(out, "metrics.json"), metrics)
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
        times = f"{result.iterations} iterations in {result.wall_time:.1f} s"
        print(f"RMSE {result.rmse:.4f} rad, all joints together, after {times}")
        if ratio is not None:
            print(
                f"  {ratio:.2f} x the yardstick: a least-squares bias + {n} harmonics "
                f"of the {yard_period:.3f} s period reaches {yard_all:.4f} rad"
            )
        if yard_period != period:
            print(
                f"  the period in use, {period:.4f} s, is not the data's: its best fit "
                f"reaches only {float(overall_rmse(fits[period])):.4f} rad"
            )
        beyond = {k: v[f"variance_beyond_{n}_harmonics"] for k, v in per_joint.items()}
        worst = max(beyond, key=beyond.get)
        if beyond[worst] > 0.01:
            print(
                f"  {100 * beyond[worst]:.1f}% of {worst}'s variance is not in "
                f"harmonics 1-{n} of the period (higher harmonics, noise or drift), "
                f"out of reach of {n} neurons a joint (metrics.json: per_joint)"
            )
        print(
            "wrote metrics.json, params.npz, history.csv, fit.png, learning_curve.png "
            f"and checkpoint.npz to {out}"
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
    if not args.quiet:
        print(
            f"walking NG-PSO: {config.num_particles} controllers a generation, "
            f"{config.horizon:g} s rollouts on {config.backend} (the first "
            "generation compiles; about a minute on a 2-core CPU)",
            file=sys.stderr,
        )

    def progress(iteration, best):
        if not args.quiet:
            print(
                f"walking NG-PSO {iteration}/{config.iterations}: best fitness "
                f"{best:.4f} (walking score minus imitation error; higher is better)",
                file=sys.stderr,
            )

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
    save_controller(path, res.params, res.gains)
    _write_json(os.path.splitext(path)[0] + ".json", info)
    print(
        f"walking score {res.score:.3f} (higher is better; see onn-jax rollout) "
        f"after {config.iterations} iterations"
    )
    print(
        f"wrote {path} and controller.json (evaluate: onn-jax rollout --params {path})"
    )
    return 0


# -- rollout ------------------------------------------------------------------------

# What ``rollout`` prints and writes: unit, meaning.
ROLLOUT_FIELDS = {
    "rollouts": ("", "controllers rolled out (one controller, repeated)"),
    "seconds": ("s", "simulated time of each rollout"),
    "push_max_n": ("N", "largest random push on the torso (0: none)"),
    "backend": ("", "physics engine: MJX or MuJoCo's C engine"),
    "open_loop": ("", "feedback gains set to zero"),
    "share_walking": ("", "share of rollouts that never fell and moved forward"),
    "mean_speed_m_s": ("m/s", "forward travel over the simulated time"),
    "mean_distance": ("m", "torso forward travel while upright"),
    "mean_time_alive": ("s", "time before the first fall (the whole rollout if none)"),
    "mean_fell": ("", "share of rollouts that fell"),
    "mean_tracking_rmse": ("rad", "joint angles against the network's set points"),
    "mean_effort": ("J", "mechanical work of the servos, sum |torque x speed| dt"),
    "mean_cost_of_transport": ("", "effort / (weight x distance); lower is better"),
    "mean_score": ("", "walking score: distance, staying up, tracking, effort"),
}


def _rollout(args: argparse.Namespace) -> int:
    """``onn-jax rollout``: walking metrics of a controller, frames and a GIF."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from onn_jax.network import NetworkSpec, closed_form
    from onn_jax.sim import Push, make_biped, rollout
    from onn_jax.sim.walker import load_controller, walker_params

    if not args.params:
        params, gains = walker_params()
    elif os.path.isdir(args.params):
        raise ValueError(f"--params {args.params} is a directory, not an .npz file")
    elif not os.path.exists(args.params):
        raise ValueError(f"--params: no such file {args.params}")
    else:
        params, gains = load_controller(args.params)
    spec = NetworkSpec.biped(neurons_per_joint=params.w.shape[-1])
    if params.w.shape[0] != spec.num_joints:
        raise ValueError(
            f"--params: the biped has {spec.num_joints} joints, the controller "
            f"{params.w.shape[0]}"
        )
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
    with output_directory(args.out) as out:
        biped = make_biped(np.asarray(closed_form(spec, params, jnp.zeros(1)))[0])
        text = f"{n} rollout{'s' * (n > 1)} of {args.seconds:g} s on {args.backend}"
        if args.backend == "cpu":
            from onn_jax.sim.cpu import rollout_cpu

            with _step(f"running {text}", args.quiet):
                metrics = rollout_cpu(biped, spec, batch[0], steps, batch[1], push)
        else:
            with _step(f"compiling and running {text}", args.quiet):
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
        payload = {
            **summary,
            "units": {k: u for k, (u, _) in ROLLOUT_FIELDS.items()},
            "meanings": {k: m for k, (_, m) in ROLLOUT_FIELDS.items()},
        }
        _write_json(os.path.join(out, "rollout.json"), payload)
        width = max(len(k) for k in summary)
        for k, v in summary.items():
            unit, meaning = ROLLOUT_FIELDS[k]
            value = f"{v:.4g}" if isinstance(v, float) else str(v)
            print(f"{k:{width}s}  {value:>9s} {unit:4s} {meaning}")
        if args.gif or args.frames:
            from onn_jax.sim.cpu import rollout_cpu
            from onn_jax.sim.render import render_frames, save_gif, save_strip

            one = jax.tree.map(lambda x: x[:1], batch)
            with _step("rendering the first rollout on the C engine", args.quiet):
                _, qpos = rollout_cpu(biped, spec, one[0], steps, one[1], record=True)
                every = 4
                frames = render_frames(biped.model, qpos[0], every=every)
            times = np.arange(len(frames)) * every * spec.dt
            if args.frames:
                save_strip(os.path.join(out, "frames.png"), frames, times=times)
                print(f"wrote {os.path.join(out, 'frames.png')}")
            if args.gif:
                save_gif(os.path.join(out, "walk.gif"), frames, fps=25.0)
                print(f"wrote {os.path.join(out, 'walk.gif')}")
        print(f"wrote {os.path.join(out, 'rollout.json')}")
    return 0


# -- sweep --------------------------------------------------------------------------


def _sweep(args: argparse.Namespace) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from onn_jax.pso import PSOHyperparams
    from onn_jax.training import sweep

    if args.seed + args.seeds > MAX_SEED:
        raise ValueError(f"--seed + --seeds must be at most {MAX_SEED}")
    with output_directory(args.out) as out:
        spec, signal, needed = _network_and_signal(args)
        t, y, period, source = signal.t, signal.y, signal.period, signal.source
        config = _train_config(args)
        if not args.quiet:
            print(f"teaching signal: {source}, {len(t)} samples, {say_period(signal)}")
            print(_say_network(spec, needed))
        grid = list(itertools.product(args.inertia, args.c1, args.c2, args.c3))
        rows = [(seed, *g) for g in grid for seed in range(args.seeds)]
        keys = jnp.stack([jax.random.key(args.seed + r[0]) for r in rows])
        cols = np.asarray([r[1:] for r in rows], np.float32)
        hps = PSOHyperparams(
            inertia=cols[:, 0], c1=cols[:, 1], c2=cols[:, 2], c3=cols[:, 3], v_max=0.2
        )
        budget = sum(n for _, n in config.stages)
        text = (
            f"compiling and running {len(rows)} runs of {budget} iterations in one call"
        )
        with _step(text, args.quiet):
            result = sweep(
                keys, spec, t, y, hps, config, target_rmse=args.target, period=period
            )
        table = []
        for k, (seed, inertia, c1, c2, c3) in enumerate(rows):
            reached = int(result.iterations_to_target[k])
            table.append(
                dict(
                    seed=args.seed + seed,
                    inertia=float(inertia),
                    c1=float(c1),
                    c2=float(c2),
                    c3=float(c3),
                    rmse=float(result.rmse[k]),
                    iterations_to_target=reached if reached > 0 else None,
                )
            )
        _write_json(
            os.path.join(out, "sweep.json"),
            {
                "trajectory": source,
                "period_s": period,
                "period_source": signal.period_source,
                "target_rmse": args.target,
                "estimator": args.estimator,
                "sigma": args.sigma,
                "particles": args.particles,
                "stages": config.stages,
                "runs": table,
            },
        )
        with open(os.path.join(out, "sweep.csv"), "w") as f:
            f.write("seed,inertia,c1,c2,c3,rmse,iterations_to_target\n")
            for r in table:
                reached = r["iterations_to_target"]
                reached = "" if reached is None else reached
                f.write(
                    f"{r['seed']},{r['inertia']:g},{r['c1']:g},{r['c2']:g},"
                    f"{r['c3']:g},{r['rmse']:.6g},{reached}\n"
                )
        summary = []
        for g in grid:
            mine = [r for r in table if (r["inertia"], r["c1"], r["c2"], r["c3"]) == g]
            rmse = np.asarray([r["rmse"] for r in mine])
            hits = [r["iterations_to_target"] for r in mine]
            hits = [h for h in hits if h is not None]
            summary.append(
                dict(
                    inertia=g[0],
                    c1=g[1],
                    c2=g[2],
                    c3=g[3],
                    median=float(np.median(rmse)),
                    best=float(rmse.min()),
                    worst=float(rmse.max()),
                    reached=f"{len(hits)}/{len(mine)}",
                    iterations=float(np.median(hits)) if hits else None,
                )
            )
        print(
            f"final RMSE (rad, all joints) over {args.seeds} seeds a setting; "
            f"'reached': runs that got below --target {args.target:g} rad, "
            "'iterations': their median iterations to it"
        )
        print(
            _table(
                summary,
                [
                    ("inertia", "inertia", "g"),
                    ("c1", "c1", "g"),
                    ("c2", "c2", "g"),
                    ("c3", "c3", "g"),
                    ("median", "median", ".4f"),
                    ("best", "best", ".4f"),
                    ("worst", "worst", ".4f"),
                    ("reached", "reached", "s"),
                    ("iterations", "iterations", ".0f"),
                ],
            )
        )
        print(f"wrote sweep.csv and sweep.json ({len(rows)} runs) to {out}")
    return 0


# -- compare ------------------------------------------------------------------------


def _compare(args: argparse.Namespace) -> int:
    """``onn-jax compare``: Table II and Fig. 14 on the pattern suite."""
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
    with output_directory(args.out) as out:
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


# -- the parser ----------------------------------------------------------------------


def _add_training_arguments(parser, *, out: str, particles: int, stages: str) -> None:
    """The options `train` and `sweep` share: data, network, swarm and estimator."""
    parser.add_argument(
        "--trajectory",
        metavar="FILE",
        help="joint angles to learn, CSV or NPZ (see onn_jax.gaits.files); default: "
        "the built-in NAO gait",
    )
    parser.add_argument("--out", default=out, metavar="DIR", help="output directory")
    parser.add_argument(
        "--preset",
        choices=("biped", "biped_master"),
        default="biped",
        help="network: 6 joints x 3 O-neurons, legs coupled hip-hip, knee-knee, "
        "ankle-ankle (biped) or all to the left hip (biped_master)",
    )
    parser.add_argument(
        "--particles",
        type=POSITIVE_INT,
        default=particles,
        help="particles in each joint's swarm",
    )
    parser.add_argument(
        "--stages",
        type=stage_list,
        default=stages,
        metavar="NAME:ITERS,...",
        help="training stages in order, each with its iteration budget (bias, "
        "neurons, d or all)",
    )
    parser.add_argument(
        "--estimator",
        choices=("exact", "enac", "none"),
        default="exact",
        help="natural-gradient term: exact, sampled eNAC, or none (plain PSO)",
    )
    parser.add_argument(
        "--sigma",
        type=POSITIVE,
        default=0.1,
        help="exploration standard deviation of the Gaussian policy (rad)",
    )
    parser.add_argument(
        "--fisher-samples",
        type=POSITIVE_INT,
        default=None,
        metavar="K",
        help="form the exact estimator from K stratified time steps a generation "
        "(about T / K times cheaper; default: every step)",
    )
    parser.add_argument(
        "--ng-kernel",
        choices=("auto", "xla", "fused"),
        default="auto",
        help="exact estimator through XLA or, on a GPU, the fused Pallas kernel "
        "(auto: the kernel on a GPU)",
    )
    parser.add_argument(
        "--period",
        type=POSITIVE,
        default=None,
        metavar="S",
        help="the trajectory's period (s), for the search bands and the yardstick "
        "(default: detected on the file's samples, or the built-in gait's)",
    )
    parser.add_argument(
        "--cycles",
        type=POSITIVE_INT,
        default=2,
        help="cycles of the built-in gait to train on",
    )
    parser.add_argument(
        "--whole-cycles",
        action="store_true",
        help="drop the --trajectory's partial first and last cycles, cut where "
        "the largest fundamental passes phase zero (onn_jax.gaits.trim_cycles)",
    )
    parser.add_argument(
        "--ensemble",
        action="store_true",
        help="train on the mean of the --trajectory's whole cycles, repeated twice "
        "(onn_jax.gaits.ensemble_cycle; implies --whole-cycles)",
    )
    parser.add_argument(
        "--neurons",
        type=_neurons,
        default=3,
        metavar="N|auto",
        help="O-neurons a joint, or auto: the fewest whose bias + N harmonics fit "
        "meets --fit-tolerance on every joint (onn_jax.sizing)",
    )
    parser.add_argument(
        "--fit-tolerance",
        type=POSITIVE,
        default=0.02,
        metavar="RAD",
        help="with --neurons auto: the harmonic fit's RMSE a joint must reach (rad)",
    )
    parser.add_argument(
        "--max-neurons",
        type=POSITIVE_INT,
        default=8,
        help="with --neurons auto: the most neurons a joint",
    )
    parser.add_argument(
        "--init",
        choices=("harmonic", "random"),
        default="harmonic",
        help="swarm start: one particle a joint at the least-squares harmonic fit "
        "(harmonic), or all uniform in the box (random, as in the paper)",
    )


def build_parser() -> argparse.ArgumentParser:
    from onn_jax.experiments.compare import LEARNERS

    parser = _Parser(
        prog="onn-jax",
        description="Oscillatory neural networks of O-neurons in JAX, trained by "
        "natural-gradient PSO.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, **kwargs):
        return sub.add_parser(name, formatter_class=_Help, **kwargs)

    sim = command(
        "simulate",
        help="plot a network's outputs and an O-neuron's response to pulses (Fig. 2)",
        description="Simulate a network with random parameters and write a PNG of its "
        "outputs and of one O-neuron's response to Pa, Pb and Pc pulses (Fig. 2).",
    )
    sim.add_argument("--out", default="demo/onn_simulate.png", help="PNG path to write")
    sim.add_argument(
        "--preset", choices=PRESETS, default="biped", help="network preset"
    )
    sim.add_argument("--seed", type=SEED, default=0, help="PRNG seed of the parameters")
    sim.add_argument(
        "--steps", type=POSITIVE_INT, default=400, help="Euler steps to simulate"
    )
    sim.set_defaults(func=_simulate)

    gait = command(
        "gait",
        help="write the built-in NAO walking gait (CSV or NPZ) and a PNG of it",
        description="Generate the NAO-sized ZMP preview-control walk and write its "
        "joint angles (steady-state cycles unless --full) and, beside it, a PNG of "
        "the joint angles, CoM, ZMP and support polygon.",
    )
    gait.add_argument("--out", default="demo/nao_gait.csv", help=".csv or .npz path")
    gait.add_argument(
        "--units", choices=("rad", "deg"), default="rad", help="angle unit in the file"
    )
    gait.add_argument("--full", action="store_true", help="include start and stop")
    gait.add_argument(
        "--step-length", type=POSITIVE, default=0.04, help="step length (m)"
    )
    gait.add_argument(
        "--step-period", type=POSITIVE, default=0.5, help="time a step (s)"
    )
    gait.add_argument(
        "--com-height", type=POSITIVE, default=0.26, help="centre-of-mass height (m)"
    )
    gait.add_argument(
        "--step-height", type=NON_NEGATIVE, default=0.015, help="swing foot lift (m)"
    )
    gait.add_argument("--dt", type=POSITIVE, default=0.01, help="sample interval (s)")
    gait.add_argument(
        "--cycles", type=POSITIVE_INT, default=4, help="steady gait cycles"
    )
    gait.set_defaults(func=_gait)

    tr = command(
        "train",
        help="train the network on the built-in gait or a trajectory file by NG-PSO",
        description="Train an oscillatory network by natural-gradient PSO "
        "(Algorithm 1) and write metrics.json, params.npz, history.csv, fit.png, "
        "learning_curve.png and checkpoint.npz to --out.",
    )
    _add_training_arguments(
        tr, out="demo/train", particles=64, stages="bias:20,neurons:300,d:20"
    )
    tr.add_argument(
        "--pso",
        choices=("constriction", "paper"),
        default="constriction",
        help="PSO preset: Clerc's constriction (w = 0.7298, c1 = c2 = 1.49618) or "
        "the paper's (w = 1, c1 = c2 = 2)",
    )
    tr.add_argument(
        "--c3",
        type=NON_NEGATIVE,
        default=None,
        help="natural-gradient weight, in Gauss-Newton steps (default: 0.5 for exact, "
        "0.25 for enac)",
    )
    tr.add_argument(
        "--target",
        type=NON_NEGATIVE,
        default=0.0,
        help="stop a stage once every joint's RMSE is at most this (rad; 0: never)",
    )
    tr.add_argument("--seed", type=SEED, default=0, help="PRNG seed of the run")
    tr.add_argument(
        "--ablation",
        choices=("ng-pso", "pso", "ng-only"),
        default="ng-pso",
        help="NG-PSO, plain PSO (c3 = 0), or natural gradient only (one particle)",
    )
    tr.add_argument(
        "--checkpoint-every",
        type=COUNT,
        default=100,
        metavar="N",
        help="save DIR/checkpoint.npz every N iterations (0: at the end and on "
        "Ctrl-C only)",
    )
    tr.add_argument(
        "--resume",
        action="store_true",
        help="continue from DIR/checkpoint.npz bit for bit (a fresh run if there is "
        "none)",
    )
    tr.add_argument("--quiet", action="store_true", help="no progress output")
    tr.add_argument(
        "--fitness",
        choices=("rmse", "simulate", "fused", "mjx"),
        default="rmse",
        help="RMSE of the closed form, of the simulated network (fused: through the "
        "Pallas kernel on a GPU), or (mjx) RMSE first and then the walking score of "
        "MJX rollouts (writes controller.npz)",
    )
    tr.add_argument(
        "--walk-particles",
        type=POSITIVE_INT,
        default=16,
        help="--fitness mjx: controllers a walking generation",
    )
    tr.add_argument(
        "--walk-iterations",
        type=COUNT,
        default=20,
        help="--fitness mjx: walking generations",
    )
    tr.add_argument(
        "--walk-horizon",
        type=POSITIVE,
        default=10.0,
        help="--fitness mjx: simulated time of each rollout (s)",
    )
    tr.add_argument(
        "--walk-pushes",
        type=COUNT,
        default=0,
        help="--fitness mjx: pushed rollouts a controller",
    )
    tr.add_argument(
        "--walk-push-force",
        type=NON_NEGATIVE,
        default=10.0,
        help="--fitness mjx: largest push on the torso (N)",
    )
    tr.add_argument(
        "--backend",
        choices=("mjx", "cpu"),
        default="mjx",
        help="--fitness mjx: physics engine, MJX or MuJoCo's C engine",
    )
    tr.set_defaults(func=_train)

    ro = command(
        "rollout",
        help="walk the simulated biped with a controller: metrics, frames, GIF",
        description="Roll out a controller (controller.npz of train --fitness mjx, "
        "params.npz of train, or the built-in walker) on the simulated biped and "
        "write rollout.json; optionally random pushes, frames.png and walk.gif.",
    )
    ro.add_argument(
        "--params",
        metavar="FILE",
        help="controller or params .npz (default: the built-in walker)",
    )
    ro.add_argument(
        "--out", default="demo/rollout", metavar="DIR", help="output directory"
    )
    ro.add_argument("--seconds", type=POSITIVE, default=20.0, help="simulated time (s)")
    ro.add_argument(
        "--rollouts",
        type=POSITIVE_INT,
        default=1,
        help="rollouts of the controller (each with its own push)",
    )
    ro.add_argument(
        "--push",
        type=NON_NEGATIVE,
        default=0.0,
        help="largest random push on the torso, 0.1 s long (N; 0: none)",
    )
    ro.add_argument("--open-loop", action="store_true", help="feedback gains to zero")
    ro.add_argument(
        "--backend",
        choices=("mjx", "cpu"),
        default="mjx",
        help="physics engine: MJX or MuJoCo's C engine",
    )
    ro.add_argument("--seed", type=SEED, default=0, help="PRNG seed of the pushes")
    ro.add_argument("--frames", action="store_true", help="write frames.png")
    ro.add_argument("--gif", action="store_true", help="write walk.gif")
    ro.add_argument("--quiet", action="store_true", help="no progress output")
    ro.set_defaults(func=_rollout)

    sw = command(
        "sweep",
        help="many NG-PSO runs (seeds x c1, c2, c3, inertia) in one compiled call",
        description="Run every combination of the given hyperparameters for each seed, "
        "all vmapped into one compiled call; print a summary and write sweep.csv and "
        "sweep.json with the final RMSE and the iterations to --target.",
    )
    _add_training_arguments(
        sw, out="demo/sweep", particles=32, stages="bias:10,neurons:100"
    )
    sw.add_argument(
        "--seeds", type=POSITIVE_INT, default=2, help="seeds for each setting"
    )
    sw.add_argument("--seed", type=SEED, default=0, help="first seed")
    sw.add_argument(
        "--inertia", type=FINITE, nargs="+", default=[0.7298], help="inertia w values"
    )
    sw.add_argument(
        "--c1", type=NON_NEGATIVE, nargs="+", default=[1.49618], help="cognitive c1"
    )
    sw.add_argument(
        "--c2", type=NON_NEGATIVE, nargs="+", default=[1.49618], help="social c2"
    )
    sw.add_argument(
        "--c3",
        type=NON_NEGATIVE,
        nargs="+",
        default=[0.0, 0.5],
        help="natural-gradient weights, in Gauss-Newton steps",
    )
    sw.add_argument(
        "--target", type=NON_NEGATIVE, default=0.05, help="RMSE target (rad)"
    )
    sw.add_argument("--quiet", action="store_true", help="no progress output")
    sw.set_defaults(func=_sweep)

    cp = command(
        "compare",
        help="Table II: ONN by NG-PSO against PCPG, CDS-ODS and the ablations",
        description="Learn every pattern of the suite (30 walking joints, 70 random "
        "periodic signals) with each method from several seeds; write table.md and "
        "table.json (the four criteria of Table II with error bars), curves.png "
        "(Fig. 14) and per_pattern.csv.",
    )
    cp.add_argument(
        "--out", default="demo/compare", metavar="DIR", help="output directory"
    )
    cp.add_argument("--quick", action="store_true", help="a small suite and budgets")
    cp.add_argument(
        "--seed", type=SEED, default=0, help="PRNG seed of the suite and the starts"
    )
    cp.add_argument(
        "--seeds",
        type=POSITIVE_INT,
        default=None,
        help="initialisations a pattern (default: 5, or 2 with --quick)",
    )
    cp.add_argument(
        "--methods",
        nargs="+",
        default=None,
        choices=tuple(LEARNERS),
        metavar="METHOD",
        help=f"a subset of the methods: {', '.join(LEARNERS)} (default: all)",
    )
    cp.add_argument(
        "--online-epochs",
        type=POSITIVE_INT,
        default=None,
        help="periods presented to PCPG and CDS-ODS (default: the comparison's)",
    )
    cp.add_argument(
        "--swarm-epochs",
        type=POSITIVE_INT,
        default=None,
        help="swarm iterations (default: the comparison's)",
    )
    cp.add_argument(
        "--particles",
        type=POSITIVE_INT,
        default=None,
        help="swarm size (default: the comparison's)",
    )
    cp.add_argument(
        "--pcpg-eps", type=POSITIVE, default=None, help="PCPG eps (default: tuned, 6)"
    )
    cp.add_argument(
        "--pcpg-eta", type=POSITIVE, default=None, help="PCPG eta (default: tuned, 2)"
    )
    cp.add_argument(
        "--cds-coupling",
        type=POSITIVE,
        default=None,
        help="CDS-ODS coupling K (default: tuned, 5)",
    )
    cp.add_argument("--quiet", action="store_true", help="no progress bar")
    cp.set_defaults(func=_compare, argv=None)
    return parser


# -- entry points ---------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """Run one ``onn-jax`` command; returns the exit status (2: bad input, 130:
    interrupted, 1: an unexpected error, said in one line)."""
    _compilation_cache()  # before anything compiles: JAX decides at the first compile
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help (0), or a bad option, said in one line (2)
        return done.code
    if args.command == "compare":
        # Recorded in the outputs as the command that made them.
        args.argv = list(sys.argv[1:] if argv is None else argv)
    _warnings_as_lines(args.command)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"\nonn-jax {args.command}: interrupted", file=sys.stderr)
        return 130
    except ValueError as err:  # bad settings or data: say why, no traceback
        print(f"onn-jax {args.command}: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a path that cannot be read or written
        what = err.strerror or str(err)
        where = f": {err.filename}" if err.filename else ""
        print(f"onn-jax {args.command}: {what}{where}", file=sys.stderr)
        return 2
    except Exception as err:
        if os.environ.get("ONN_JAX_TRACEBACK"):
            raise
        print(
            f"onn-jax {args.command}: unexpected error ({type(err).__name__}: {err}); "
            "set ONN_JAX_TRACEBACK=1 to see where",
            file=sys.stderr,
        )
        return 1


def run() -> None:
    """The console script: :func:`main`, then exit. After Ctrl-C it leaves at once
    (``os._exit``): XLA may still be compiling on its own threads, and tearing the
    interpreter down under them crashed the process (exit 139)."""
    code = main()
    if code == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    sys.exit(code)


if __name__ == "__main__":
    run()
