"""A refactor's cost: the same benchmarks run on two checkouts, alternately, in one run.

``--before`` is a checkout of the code before the change (``git worktree add PATH
COMMIT``); the current tree is after. Each round runs every benchmark script of
``--cases`` once in each tree, in turn, each in a fresh process with that tree first on
``PYTHONPATH`` and the script from that tree, so both versions share the machine's
state of the moment; ``--rounds`` rounds take the median. The cases time the swarm
fitness and one NG-PSO generation (``bench_generation.py``), the time to target on the
built-in gait (``bench_time_to_target.py``, onn_jax's rows) and the MJX rollouts
(``bench_mjx.py``). Every figure is written with its ratio ``after / before``, each
round's figures and their spread (the largest over the smallest, the worse side), to
``benchmarks/results/before_after_<backend>_<device>.json``.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import statistics
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))
from _timing import write_result

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# name: (script, arguments, how to read (key, seconds) pairs from its JSON)
CASES = {
    "generation": (
        "bench_generation.py",
        ["--sizes", "256", "1024", "--samples", "--cycles", "2", "--repeats", "20"],
        lambda d: {
            f"{r['kernel']}_{r['particles']}": r["run_s_median"] for r in d["results"]
        },
    ),
    "time_to_target": (
        "bench_time_to_target.py",
        ["--sizes", "64", "256", "--seeds", "9", "--skip", "numpy_algorithm1",
         "pyswarms_gbest", "evosax_pso", "evosax_pso_device"],
        lambda d: {
            f"{r['method']}_{r['particles']}": r["seconds_to_target"]
            for r in d["results"]
            if r.get("seconds_to_target") is not None
        },
    ),
    "mjx": (
        "bench_mjx.py",
        ["--sizes", "16", "64", "--steps", "300", "--repeats", "3"],
        lambda d: {
            f"{r['backend_engine']}_{r['rollouts']}": min(r["run_s"])
            for r in d["results"]
        },
    ),
}  # fmt: skip


def run(tree: str, case: str) -> dict:
    script, args, read = CASES[case]
    with tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "PYTHONPATH": tree}
        cmd = [sys.executable, os.path.join(tree, "benchmarks", script), *args]
        subprocess.run([*cmd, "--out", out], cwd=tree, env=env, check=True)
        (path,) = glob.glob(os.path.join(out, "*.json"))
        with open(path) as f:
            return read(json.load(f))


def _commit(tree: str) -> str | None:
    """The checked-out commit of ``tree`` (None if it is not a git checkout)."""
    done = subprocess.run(
        ["git", "-C", tree, "rev-parse", "HEAD"], capture_output=True, text=True
    )
    return done.stdout.strip() or None


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="checkout of the old code")
    parser.add_argument("--before-label", default="before")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    trees = {"before": os.path.abspath(args.before), "after": HERE}
    seen = {(case, side): [] for case in args.cases for side in trees}
    for r in range(args.rounds):
        for case in args.cases:
            # Alternate which side goes first, so neither always runs on a warm machine.
            for side in sorted(trees, reverse=bool(r % 2)):
                print(f"round {r + 1}/{args.rounds}: {case} {side}", flush=True)
                seen[case, side].append(run(trees[side], case))
    rows = []
    for case in args.cases:
        keys = set.intersection(
            *(set(x) for x in seen[case, "before"] + seen[case, "after"])
        )
        for key in sorted(keys):
            runs = {side: [x[key] for x in seen[case, side]] for side in trees}
            before = statistics.median(runs["before"])
            after = statistics.median(runs["after"])
            # The machine's own noise beside the ratio: each side's largest figure over
            # its smallest across rounds (a ratio inside it is not a measured change).
            spread = max(max(r) / min(r) for r in runs.values())
            rows.append(
                {"case": case, "figure": key, "before_s": before, "after_s": after,
                 "ratio": after / before, "spread": spread,
                 "before_rounds_s": runs["before"], "after_rounds_s": runs["after"]}
            )  # fmt: skip
            print(rows[-1], flush=True)
    commits = {side: _commit(tree) for side, tree in trees.items()}
    payload = {"before": args.before_label, "commits": commits, "rounds": args.rounds,
               "rows": rows}  # fmt: skip
    print(write_result("before_after", payload, args.out))


if __name__ == "__main__":
    main()
