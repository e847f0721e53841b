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
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "steps", 1) < 1:
        print("onn-jax: --steps must be a positive integer", file=sys.stderr)
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
