"""The ``onn-jax`` options: one parser, with argparse types that check a value's range
(:mod:`cli.types`), so that a bad option ends in one line that names it (exit status
2)."""

from __future__ import annotations

import argparse
import re

from onn_jax._src.cli import commands, robots
from onn_jax._src.cli.types import (
    ACCELERATION,
    COUNT,
    INERTIA,
    NG_WEIGHT,
    NON_NEGATIVE,
    POSITIVE,
    POSITIVE_INT,
    SEED,
    neurons,
    number,
    stage_list,
)

PRESETS = ("biped", "biped_master", "single_joint")


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error: no usage block above it. A negative number in
    any notation (``-1e30``, ``-inf``) is a value, not an option, so that a list
    option says what is wrong with it."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.I
        )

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


def add_robot_arguments(parser) -> None:
    """``--robot`` and ``--map``: any MJCF robot with its mapping JSON."""
    parser.add_argument(
        "--robot",
        metavar="FILE.xml",
        help="an MJCF robot instead of the built-in biped (with --map)",
    )
    parser.add_argument(
        "--map",
        metavar="MAP.json",
        help="the robot's mapping: outputs, sensors, fall, forward (docs/robots.md)",
    )


def add_config_options(
    parser, names, *, cls=None, prefix="", lead="", more_help=None, **defaults
) -> None:
    """The options of the config dataclass ``cls``'s fields ``names`` (default
    :class:`onn_jax.TrainConfig`), written from the fields themselves: flag, help
    (after ``lead``), default (``defaults`` gives a command's own), and a type that
    checks the field's choices or range. Each lands in ``args`` under ``prefix`` and
    the field's name, so :func:`commands.config_from` reads them back by name."""
    from onn_jax._src import fields
    from onn_jax._src.training.config import TrainConfig

    more_help = more_help or {}
    for flag, field in fields.options(TrainConfig if cls is None else cls, names):
        meta = field.metadata
        default = defaults.get(field.name, field.default)
        kwargs = dict(meta["cli"])
        if meta["choices"]:
            kwargs["choices"] = meta["choices"]
        elif field.name == "stages":
            kwargs["type"] = stage_list
            if not isinstance(default, str):  # as typed, so --help shows it so
                default = ",".join(f"{name}:{n}" for name, n in default)
        else:
            kind = int if field.type.startswith("int") else float
            kwargs["type"] = number(
                kind, low=meta["low"], above=meta["above"], high=meta["high"]
            )
            kwargs.setdefault("metavar", flag[2:].upper().replace("-", "_"))
        help = lead + meta["help"] + more_help.get(field.name, "")
        parser.add_argument(
            flag, dest=prefix + field.name, default=default, help=help, **kwargs
        )


def add_training_arguments(
    parser, *, out: str, walking: bool = False, **defaults
) -> None:
    """The options `train` and `sweep` share: data, network, swarm and estimator;
    ``defaults``, by field name, where a command's differ from TrainConfig's."""
    parser.add_argument(
        "--trajectory",
        metavar="FILE",
        help="joint angles to learn, CSV or NPZ (see gaits.files); default: "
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
    add_config_options(
        parser,
        (
            "num_particles",
            "stages",
            "estimator",
            "sigma",
            "fisher_samples",
            "ng_kernel",
        ),
        **defaults,
        more_help={
            "estimator": "; the walking stage of --fitness mjx has eNAC with enac, "
            "else none"
        }
        if walking
        else {},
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
        type=neurons,
        default=3,
        metavar="N|auto",
        help="O-neurons a joint, or auto: the fewest whose bias + N harmonics fit "
        "meets --fit-tolerance on every joint (sizing)",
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
    add_config_options(parser, ("init",))


def build_parser() -> argparse.ArgumentParser:
    from onn_jax._src.experiments.methods import METHODS
    from onn_jax._src.training.config import ABLATIONS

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
    sim.set_defaults(func=commands.simulate)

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
    gait.set_defaults(func=commands.gait)

    tr = command(
        "train",
        help="train the network on the built-in gait or a trajectory file by NG-PSO",
        description="Train an oscillatory network by natural-gradient PSO "
        "(Algorithm 1) and write metrics.json, params.npz, history.csv, fit.png, "
        "learning_curve.png and checkpoint.npz to --out.",
    )
    add_training_arguments(tr, out="demo/train", walking=True)
    tr.add_argument(
        "--pso",
        choices=("constriction", "paper"),
        default="constriction",
        help="PSO preset: Clerc's constriction (w = 0.7298, c1 = c2 = 1.49618) or "
        "the paper's (w = 1, c1 = c2 = 2)",
    )
    tr.add_argument(
        "--c3",
        type=NG_WEIGHT,
        default=None,
        help="natural-gradient weight, in Gauss-Newton steps, in [0, 2] (default: 0.5 "
        "for exact, 0.25 for enac)",
    )
    add_config_options(tr, ("target_rmse", "patience"))
    tr.add_argument("--seed", type=SEED, default=0, help="PRNG seed of the run")
    tr.add_argument(
        "--ablation",
        choices=ABLATIONS,
        default="ng-pso",
        help="NG-PSO, plain PSO (c3 = 0), or the natural gradient alone (w = c1 = c2 "
        "= 0: each particle takes Gauss-Newton steps on its own)",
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
    from onn_jax._src.training.config import WalkTrainConfig

    add_config_options(
        tr, None, cls=WalkTrainConfig, prefix="walk_", lead="--fitness mjx: "
    )
    tr.add_argument(
        "--walk-fall-weight",
        type=NON_NEGATIVE,
        default=1.0,
        help="--fitness mjx: what a fall costs in the walking score (m)",
    )
    add_robot_arguments(tr)
    tr.set_defaults(func=commands.train)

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
    ro.add_argument(
        "--start-noise",
        type=NON_NEGATIVE,
        default=0.0,
        help="uniform noise on every joint coordinate and velocity at the start "
        "(+- rad or m, and /s; 0: the robot's pose at rest)",
    )
    ro.add_argument("--open-loop", action="store_true", help="feedback gains to zero")
    add_config_options(ro, ("engine",), cls=WalkTrainConfig, prefix="walk_")
    ro.add_argument(
        "--seed", type=SEED, default=0, help="PRNG seed of the pushes and starts"
    )
    ro.add_argument("--frames", action="store_true", help="write frames.png")
    ro.add_argument("--gif", action="store_true", help="write walk.gif")
    ro.add_argument("--quiet", action="store_true", help="no progress output")
    add_robot_arguments(ro)
    ro.set_defaults(func=robots.rollout)

    from onn_jax._src.training.config import SUITE_TASKS as TASKS

    co = command(
        "control",
        help="learn a controller from a task's own return (a suite task, or a "
        "robot whose mapping has a reward)",
        description="Search the whole network (frequencies, phases, amplitudes, "
        "biases, coupling) and its feedback by PSO or NG-PSO on the return of a "
        "DeepMind control suite task (--suite) over starts drawn from the suite's "
        "own episodes, or of the reward in a robot's mapping (--robot, --map) over "
        "noisy starts, within a time budget; then score it on held-out episodes "
        "(in dm_control for a suite task). Writes controller.npz and "
        "controller.json (--suite needs the control-suite extra).",
    )
    co.add_argument(
        "--suite", choices=TASKS, help="the suite's DOMAIN-TASK (or --robot, --map)"
    )
    add_robot_arguments(co)
    co.add_argument(
        "--start-noise",
        type=NON_NEGATIVE,
        default=None,
        help="with --robot: the starts' uniform noise on every joint coordinate and "
        "velocity (+- rad or m, and /s; default 0.1)",
    )
    co.add_argument(
        "--out", default="demo/control", metavar="DIR", help="output directory"
    )
    from onn_jax._src.training.config import ControlConfig

    add_config_options(co, None, cls=ControlConfig, prefix="control_")
    co.add_argument(
        "--init",
        metavar="CONTROLLER.npz",
        help="a warm start: a controller of this robot and network (an earlier "
        "control run's), the search's first particle or mean",
    )
    co.add_argument("--neurons", type=POSITIVE_INT, default=2, help="O-neurons a joint")
    co.add_argument(
        "--sensors",
        choices=("torso", "state"),
        default=None,
        help="with --suite, the feedback: the torso's pitch, pitch rate and speed, or "
        "every joint's coordinate and velocity (default; --robot: its mapping's)",
    )
    co.add_argument(
        "--protocol",
        choices=("suite", "upright"),
        default="suite",
        help="with --suite, the starts of training and of the held-out score: the "
        "suite's own episodes, or the standing pose with small noise",
    )
    co.add_argument(
        "--max-frequency",
        type=POSITIVE,
        default=3.0,
        help="highest neuron frequency (Hz); sets v1_max and T2 (Euler's bound)",
    )
    co.add_argument(
        "--episodes",
        type=POSITIVE_INT,
        default=20,
        help="held-out dm_control episodes of the final score",
    )
    co.add_argument("--seed", type=SEED, default=0, help="PRNG seed of the run")
    co.add_argument("--quiet", action="store_true", help="no progress output")
    co.set_defaults(func=robots.control)

    ev = command(
        "evaluate",
        help="score a controller in a control-suite task's own episodes",
        description="Run a controller in dm_control (its physics, reward and "
        "episodes) and write evaluation.json with the mean, std, min and max return "
        "and each episode's, in episode order.",
    )
    ev.add_argument("--suite", required=True, choices=TASKS, help="DOMAIN-TASK")
    ev.add_argument("--params", required=True, metavar="FILE", help="controller .npz")
    ev.add_argument(
        "--protocol",
        choices=("suite", "upright"),
        default="suite",
        help="the suite's own starts, or the standing pose with small noise",
    )
    ev.add_argument("--episodes", type=POSITIVE_INT, default=20, help="episodes")
    ev.add_argument("--seed", type=SEED, default=0, help="episode e is seeded seed + e")
    ev.add_argument(
        "--out", default="demo/evaluate", metavar="DIR", help="output directory"
    )
    ev.add_argument("--quiet", action="store_true", help="no progress output")
    ev.set_defaults(func=robots.evaluate)

    sw = command(
        "sweep",
        help="many NG-PSO runs (seeds x c1, c2, c3, inertia) in one compiled call",
        description="Run every combination of the given hyperparameters for each seed, "
        "all vmapped into one compiled call; print a summary and write sweep.csv and "
        "sweep.json with the final RMSE and the iterations to --target.",
    )
    add_training_arguments(
        sw, out="demo/sweep", num_particles=32, stages="bias:10,neurons:100"
    )
    sw.add_argument(
        "--seeds", type=POSITIVE_INT, default=2, help="seeds for each setting"
    )
    sw.add_argument("--seed", type=SEED, default=0, help="first seed")
    sw.add_argument(
        "--inertia",
        type=INERTIA,
        nargs="+",
        default=[0.7298],
        help="inertia w values, in [0, 1]",
    )
    sw.add_argument(
        "--c1",
        type=ACCELERATION,
        nargs="+",
        default=[1.49618],
        help="cognitive c1 values, in [0, 4]",
    )
    sw.add_argument(
        "--c2",
        type=ACCELERATION,
        nargs="+",
        default=[1.49618],
        help="social c2 values, in [0, 4]",
    )
    sw.add_argument(
        "--c3",
        type=NG_WEIGHT,
        nargs="+",
        default=[0.0, 0.5],
        help="natural-gradient weights, in Gauss-Newton steps, in [0, 2]",
    )
    sw.add_argument(
        "--target",
        type=NON_NEGATIVE,
        default=None,
        metavar="RAD",
        help="RMSE a run must reach to count its iterations (default: the "
        "least-squares fit of a bias and N harmonics of the period, the best N "
        "neurons can do; the harmonic start lies just above it)",
    )
    sw.add_argument("--quiet", action="store_true", help="no progress output")
    sw.set_defaults(func=commands.sweep)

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
        choices=METHODS,
        metavar="METHOD",
        help=f"a subset of the methods: {', '.join(METHODS)} (default: all)",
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
    cp.set_defaults(func=commands.compare, argv=None)
    return parser
