"""The ``onn-jax`` command line."""

from __future__ import annotations

import argparse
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
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
