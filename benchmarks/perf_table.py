"""The results table of ``benchmarks/README.md``, made from the JSON in ``results/``.

Every row names the measure, the card, the sizes, the figure and its ratio to the peer
or target it is measured against, the date and the command of the run, and the JSON
file it came from. Rows whose JSON is missing (a GPU run not made yet) are left out.
``--write benchmarks/README.md`` replaces the text between the ``<!-- perf-table -->``
and ``<!-- /perf-table -->`` markers; without it the table is printed.
``tests/test_benchmarks.py`` checks that the file matches.

    python benchmarks/perf_table.py [--write benchmarks/README.md]
"""

from __future__ import annotations

import argparse
import glob
import itertools
import json
import os

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")
ENGINE = {"cpu": "MuJoCo C engine", "mjx": "MJX"}
START, END = "<!-- perf-table -->", "<!-- /perf-table -->"


# The script behind each kind of JSON, for runs that did not record their command.
SCRIPTS = {
    "simulate": "bench_simulate.py",
    "generation": "bench_generation.py",
    "time_to_target": "bench_time_to_target.py",
    "mjx": "bench_mjx.py",
    "mjx_walker": "bench_walker_mjx.py",
    "walker": "eval_walker.py",
    "real_gait": "bench_real_gait.py",
    "before_after": "bench_before_after.py",
    "suite": "bench_walker_suite.py",
    "control": "bench_control.py",
}


def _files(prefix):
    for path in sorted(glob.glob(os.path.join(RESULTS, f"{prefix}_*.json"))):
        with open(path) as f:
            data = json.load(f)
        env = data["environment"]
        card = env["device_kind"] if env["backend"] == "gpu" else "2-core CPU"
        yield card, os.path.relpath(path, os.path.dirname(HERE)), data


def _provenance(prefix, data) -> tuple[str, str]:
    """``(date, command)`` of a run: its recorded command, else its script."""
    env = data["environment"]
    date = env.get("date", "")[:10] or "not recorded"
    if env.get("command"):
        return date, f"`{env['command']}`"
    return date, f"`python benchmarks/{SCRIPTS[prefix]}` (options not recorded)"


def _find(rows, **match):
    for r in rows:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    return None


def _sci(x):
    return f"{x:.2g}" if x < 1e3 else f"{x:.2e}".replace("e+0", "e").replace("e+", "e")


def throughput_rows():
    out = []
    for card, path, data in _files("simulate"):
        ref = data.get("reference_naive_scan_neuron_steps_per_s", {})
        naive = ref.get("H100") if "gpu" in data["environment"]["backend"] else None
        naive = naive or ref.get("cpu (2 cores)")
        sizes = sorted({r["particles"] for r in data["results"]})
        bigs = [4096]  # the CPU target's size; on a GPU the target's, >= 262144
        if data["environment"]["backend"] != "cpu":
            bigs = [s for s in sizes if s >= 262144] or sizes[-1:]
        for big, (kernel, what) in itertools.product(
            bigs,
            (
                ("fitness", "swarm fitness (closed form, time minor)"),
                ("closed_form_rmse", "closed form + RMSE"),
                ("simulate_fitness", "simulate, error summed in the scan"),
                ("simulate_rmse", "simulate (Euler scan) + RMSE"),
                ("simulate_fitness_pallas_b128", "simulate, fused Pallas kernel"),
                ("simulate_fitness_pallas_b256", "simulate, fused Pallas kernel (256)"),
            ),
        ):
            r = _find(data["results"], kernel=kernel, particles=big)
            if r is None or "neuron_steps_per_s" not in r:
                continue
            rate = r["neuron_steps_per_s"]
            out.append(
                (
                    what,
                    card,
                    f"{big} particles x {data['steps']} steps",
                    f"{_sci(rate)} neuron-steps/s",
                    f"{rate / naive:.0f}x the naive scan ({_sci(naive)})",
                    *_provenance("simulate", data),
                    path,
                )
            )
    return out


def generation_rows():
    out = []
    for card, path, data in _files("generation"):
        largest = max(r["particles"] for r in data["results"])
        for r in data["results"]:
            gpu_large = data["environment"]["backend"] == "gpu" and (
                r["particles"] == largest
            )
            if r["kernel"] == "fitness" or not (r["particles"] == 4096 or gpu_large):
                continue
            label = f"NG-PSO generation, estimator `{r['kernel']}`"
            against = f"{r['ratio_to_fitness']:.1f}x one swarm fitness (target <= 3x)"
            if r["kernel"] == "evosax_pso":
                label = "evosax PSO generation (peer, the same networks)"
                against = f"{r['ratio_to_fitness']:.1f}x one swarm fitness"
                pso = _find(data["results"], kernel="none", particles=r["particles"])
                if pso:
                    ratio = r["generation_s"] / pso["generation_s"]
                    against += f", {ratio:.1f}x onn_jax's PSO generation"
            out.append(
                (
                    label,
                    card,
                    f"{r['particles']} particles x 6 joints, {data['steps']} steps",
                    f"{r['generation_s'] * 1e3:.3g} ms",
                    against,
                    *_provenance("generation", data),
                    path,
                )
            )
    return out


def time_to_target_rows():
    out = []
    names = {
        "onn_jax_pso": "onn_jax PSO",
        "onn_jax_ngpso": "onn_jax NG-PSO (exact, XLA path)",
        "onn_jax_ngpso_sampled": "onn_jax NG-PSO (32 sampled steps, XLA path)",
        "onn_jax_ngpso_fused": "onn_jax NG-PSO (exact, fused kernel)",
        "onn_jax_ngpso_sampled_fused": "onn_jax NG-PSO (32 sampled, fused)",
        "evosax_pso": "evosax PSO",
        "evosax_pso_device": "evosax PSO, one device while_loop",
        "pyswarms_gbest": "PySwarms GlobalBestPSO",
        "numpy_algorithm1": "NumPy Algorithm 1 (the paper's NG-PSO)",
    }
    shown = set()  # (card, method): an older run adds only the methods not yet shown
    runs = sorted(
        _files("time_to_target"),
        key=lambda run: run[2]["environment"].get("date", ""),
        reverse=True,
    )
    runs.sort(key=lambda run: run[0])  # by card; a stable sort keeps newest first
    for card, path, data in runs:
        rows = data["results"]
        sizes = sorted({r["particles"] for r in rows})
        size = 4096 if 4096 in sizes else sizes[-1]
        for method, label in names.items():
            r = _find(rows, method=method, particles=size)
            if r is None or (card, method) in shown:
                continue
            shown.add((card, method))
            # The NumPy Algorithm 1 is an NG-PSO: against onn_jax's exact NG-PSO.
            peer = "onn_jax_ngpso" if method == "numpy_algorithm1" else "onn_jax_pso"
            ref = _find(rows, method=peer, particles=size)
            secs = r["seconds_to_target"]
            if secs is not None:
                figure = f"{secs:.3g} s"
            elif r.get("stopped_after_s"):
                figure = f"not in {r['stopped_after_s']:g} s"
            else:
                figure = f"not in {data['max_iterations']} iterations"
            ratio = ""
            if secs is not None and ref and ref["seconds_to_target"]:
                ratio = f"{secs / ref['seconds_to_target']:.1f}x {names[peer]}"
            out.append(
                (
                    f"time to RMSE < 0.05 rad, {label}",
                    card,
                    f"{size} particles",
                    figure,
                    ratio,
                    *_provenance("time_to_target", data),
                    path,
                )
            )
    return out


def mjx_rows():
    out = []
    for card, path, data in _files("mjx"):
        if data["benchmark"] != "mjx":  # mjx_walker_*.json: mjx_walker_rows
            continue
        rows = [
            r
            for r in data["results"]
            if r["backend_engine"] == "mjx" and "error" not in r
        ]
        # A run that timed Warp beside JAX shows every size, as their ratio; others
        # the GPU sizes of the 2e7 goal.
        both = any(r.get("impl") == "warp" for r in rows)
        for r in rows:
            if not both and r["rollouts"] < 16384:
                continue
            rate = r["physics_steps_per_s"]
            impl = r.get("impl", "jax")  # files before --impl timed JAX only
            ratio = f"{rate / 2e7:.2f}x the 2e7 goal"
            if impl == "warp":
                peer, name = _find(rows, impl="jax", rollouts=r["rollouts"]), "JAX"
            else:  # MuJoCo's C engine, timed on CPU machines
                peer = _find(data["results"], backend_engine="mujoco_c",
                             rollouts=r["rollouts"])  # fmt: skip
                name = "the C engine"
            if peer is not None:
                same = f"{rate / peer['physics_steps_per_s']:.2f}x {name}, same run"
                # The goal is a GPU figure: GPU sizes keep it beside the peer's ratio.
                ratio = f"{same}; {ratio}" if r["rollouts"] >= 16384 else same
            out.append(
                (
                    f"MJX ({impl}) biped rollouts, closed loop",
                    card,
                    f"{r['rollouts']} rollouts",
                    f"{_sci(rate)} physics steps/s",
                    ratio,
                    *_provenance("mjx", data),
                    path,
                )
            )
    return out


# Each walker row's peer in the same run: (its implementation, its name).
WALKER_PEERS = {"jax": ("mujoco_c", "the C engine"), "warp": ("jax", "JAX")}


def mjx_walker_rows():
    """The control suite walker's rollouts on MJX: a swarm iteration's cost, each
    implementation and solver setting, Warp against JAX where both ran."""
    out = []
    for card, path, data in _files("mjx_walker"):
        rows = [r for r in data["results"] if "error" not in r]
        done = [r for r in rows if not r.get("unfinished")]
        for r in rows:
            solver = f"{r['solver_iterations']}/{r['ls_iterations']}"
            what = (f"MJX ({r['impl']}) control suite walker rollouts with the walk "
                    f"reward, solver {solver}")  # fmt: skip
            size = f"{r['rollouts']} rollouts of {r['control_steps']} steps"
            if r.get("unfinished"):
                out.append((what, card, size, "did not finish",
                            "cut by the run's time box",
                            *_provenance("mjx_walker", data), path))  # fmt: skip
                continue
            rate = r["physics_steps_per_s"]
            if r["impl"] == "mujoco_c":
                what = f"MuJoCo C engine control suite walker rollouts, solver {solver}"
                size = f"{size}, {r['threads']} threads (the controller jitted first)"
                out.append((what, card, size, f"{_sci(rate)} physics steps/s", "",
                            *_provenance("mjx_walker", data), path))  # fmt: skip
                continue
            other, name = WALKER_PEERS[r["impl"]]
            peer = _find(done, impl=other, rollouts=r["rollouts"],
                         solver_iterations=r["solver_iterations"],
                         ls_iterations=r["ls_iterations"])  # fmt: skip
            # The JAX rows' peer, the C engine, runs on CPU machines only.
            ratio = (
                "" if r["impl"] == "jax" else f"no {name} run at this size and solver"
            )
            if peer is not None:
                ratio = f"{rate / peer['physics_steps_per_s']:.2f}x {name}, same run"
            out.append(
                (
                    what,
                    card,
                    f"{size}; compile and first run "
                    f"{r['compile_plus_first_run_s']:.0f} s",
                    f"{_sci(rate)} physics steps/s",
                    ratio,
                    *_provenance("mjx_walker", data),
                    path,
                )
            )
    return out


def walker_rows():
    out = []
    for card, path, data in _files("walker"):
        # The built-in controller, or the one the run names (a push-trained one).
        name = os.path.basename(data["controller"])
        which = "" if name == "walker.npz" else f" ({name})"
        for r in data["results"]:
            if r["test"] != "push" or r["open_loop"]:
                continue
            out.append(
                (
                    f"pushes up to {r['max_force_n']:g} N, 0.1 s: rollouts walking"
                    + which,
                    f"{card}, {ENGINE[data['backend_engine']]}",
                    f"{r['rollouts']} rollouts of 20 s",
                    f"{100 * r['share_walking']:.1f}%",
                    "goal 90%",
                    *_provenance("walker", data),
                    path,
                )
            )
        largest = data.get("largest_push_90")  # files before --largest have none
        for loop, force in (largest or {}).items():
            tried = data["largest_tried_n"]
            said = f"{force:g} N" if force is not None else f"under {min(tried):g} N"
            out.append(
                (
                    f"largest fixed push 90% survive, 0.1 s, {loop.replace('_', ' ')}"
                    + which,
                    f"{card}, {ENGINE[data['backend_engine']]}",
                    f"tried {', '.join(f'{f:g}' for f in tried)} N",
                    said,
                    "",
                    *_provenance("walker", data),
                    path,
                )
            )
    return out


def suite_rows():
    """One row a protocol of the control suite's walker: dm_control's return over
    its episodes, with the training time and the controller's size."""
    out = []
    for card, path, data in _files("suite"):
        size = data["parameters"]["total"]
        train = data["training_wall_s"]
        date, command = _provenance("suite", data)
        # Trained with --skip-evaluation: the figures come from a later --evaluate.
        evaluated = data.get("evaluation_environment", {}).get("command")
        if evaluated:
            command += f", then `{evaluated}`"
        trained = f"trained {train / 60:.0f} min"
        earlier = data["imitation"].get("earlier_task")
        if data["walking"]["iterations_run"] == 0 and earlier:  # --iterations 0
            trained = f"the {earlier} controller ({trained}), untrained here"
        elif earlier:  # --init: the earlier stages ran elsewhere, maybe on a CPU
            trained += f", the last {data['walking']['wall_s'] / 60:.1f} min here"
        for r in data["evaluation"] or []:  # trained elsewhere, not evaluated yet
            name = r["task"] if "-" in r["task"] else f"walker-{r['task']}"
            out.append(
                (
                    f"control suite {name}, {r['protocol']} starts: "
                    "dm_control return, mean (min)",
                    card,
                    f"{r['episodes']} episodes; {size} parameters, {trained}",
                    f"{r['mean']:.1f} ({r['min']:.1f})",
                    "target 900" if name == "walker-walk" else "",  # set for walk alone
                    date,
                    command,
                    path,
                )
            )
    return out


def _swarm(row) -> str:
    """A control row's method, with PSO's neighbourhood: the whole swarm where the
    row does not say (it was measured before the ring existed), or the ring's; and
    its rhythmic first positions and its gait-family stage where it had them."""
    if row["method"] not in ("PSO", "NG-PSO", "sine"):
        return row["method"]
    k = row.get("neighbours") or 0
    # Rows without the field drew uniformly, but for those that record their engine:
    # the rhythmic start and the engine field came in one change, the swarm's later.
    drawn = row.get("swarm") or ("rhythmic" if "engine" in row else "uniform")
    swarm = {"rhythmic": ", rhythmic start", "uniform": ""}[drawn]
    share = row.get("family") or 0  # rows without it searched the whole box alone
    if share:
        swarm += f", gait family for {share:.0%} of the budget"
    return f"{row['method']} ({f'ring of {k} a side' if k else 'whole swarm'}{swarm})"


def control_rows():
    """One row a task and method of ``bench_control.py``: the held-out dm_control
    return after the same budget, parameters and starts."""
    out = []
    for card, path, data in _files("control"):
        date, command = _provenance("control", data)
        env = data["environment"]
        cores = f"{env['host_cpus']}-core CPU"  # the C engine's host
        if env.get("usable_cpus", env["host_cpus"]) < env["host_cpus"]:  # a taskset
            cores = f"{env['usable_cpus']} of a {cores}'s cores"
        for r in data.get("throughput", []):
            out.append(
                (
                    f"control step on the C engine, {r['task']}: physics, controller "
                    "and reward",
                    cores,
                    f"{r['batch']} rollouts x {r['control_steps']} control steps, "
                    f"{r['threads']} threads",
                    f"{r['closed_loop_steps_per_s']:.3g} physics steps/s",
                    f"{r['of_mujoco_rollout']:.2f}x mujoco.rollout alone "
                    f"({r['mujoco_rollout_steps_per_s']:.3g}), same run",
                    date,
                    command,
                    path,
                )
            )
            if "mjx_closed_loop_steps_per_s" in r:  # the same loop on MJX, same run
                out.append(
                    (
                        f"control step on MJX, {r['task']}: physics, controller and "
                        "reward",
                        r["mjx_device"],
                        f"{r['batch']} rollouts x {r['control_steps']} control "
                        f"steps; first call (compile and run) "
                        f"{r['mjx_first_call_s']:.0f} s",
                        f"{r['mjx_closed_loop_steps_per_s']:.3g} physics steps/s",
                        f"{r['mjx_of_closed_loop']:.2f}x the C engine's loop on the "
                        f"host's {r['threads']} threads, same run",
                        date,
                        command,
                        path,
                    )
                )
        band = data["config"].get("max_frequency", 3.0)  # older files: the default
        band = f", neurons up to {band:g} Hz" if band != 3.0 else ""
        for r in data["rows"]:
            h = r["held_out"]
            # MJX trained on the device; rows without the field used the C engine.
            engine = r.get("engine", "cpu")
            machine = cores if engine == "cpu" else f"{card}, {ENGINE[engine]}"
            out.append(
                (
                    f"control {r['task']}, {_swarm(r)}: held-out dm_control return, "
                    "mean +- std (min)",
                    machine,
                    f"{r['parameters']} parameters, {r['training_starts']} "
                    f"{'fresh ' if r.get('fresh_starts') else ''}training "
                    f"starts of {r['horizon_steps']} steps, "
                    f"{r['wall_s'] / 60:.0f} min, chosen on the "
                    f"{r.get('chosen_on', 'training')} starts, {h['episodes']} "
                    f"episodes{band}",
                    f"{h['mean']:.1f} +- {h['std']:.1f} ({h['min']:.1f})",
                    "",
                    date,
                    command,
                    path,
                )
            )
    return out


def real_gait_rows():
    """One row a method and group of signals (the recorded walks, the synthetic
    ones): the largest median and the worst run of the group's signals, and the
    worst joint of any run, each over the optimum."""
    out = []
    for card, path, data in _files("real_gait"):
        groups = {}
        for r in data["results"]:
            group = "synthetic" if r["signal"].startswith("synth") else "recorded"
            groups.setdefault((group, r["method"]), []).append(r)
        for (group, method), rows in groups.items():
            names = ", ".join(r["signal"] for r in rows)
            median = max(r["ratio_median"] for r in rows)
            worst = max(r["ratio_worst"] for r in rows)
            joint = max(r["worst_joint_ratio"] for r in rows)
            out.append(
                (
                    f"fit / bias + 3-harmonic optimum, {method}, {group} walks "
                    f"({names}): largest median (worst) of {data['seeds']} seeds",
                    card,
                    f"{data['particles']} particles, {data['generations']} iterations",
                    f"{median:.3f} ({worst:.3f})",
                    f"worst joint {joint:.3f} x its optimum",
                    *_provenance("real_gait", data),
                    path,
                )
            )
    return out


def before_after_rows():
    """One row a case of a refactor's before/after run: the range of its ratios
    against the machine's own spread between rounds."""
    out = []
    for card, path, data in _files("before_after"):
        cases = {}
        for r in data["rows"]:
            cases.setdefault(r["case"], []).append(r)
        for case, rows in cases.items():
            ratios = sorted(r["ratio"] for r in rows)
            spread = max(r.get("spread", float("nan")) for r in rows)
            out.append(
                (
                    f"after / before a refactor ({data['before']}): {case}",
                    card,
                    f"{len(rows)} figures, {data['rounds']} rounds",
                    f"{ratios[0]:.2f} to {ratios[-1]:.2f} "
                    f"(median {ratios[len(ratios) // 2]:.2f})",
                    f"rounds spread up to {spread:.2f}x",
                    *_provenance("before_after", data),
                    path,
                )
            )
    return out


def table() -> str:
    rows = (
        throughput_rows()
        + generation_rows()
        + real_gait_rows()
        + time_to_target_rows()
        + mjx_rows()
        + mjx_walker_rows()
        + walker_rows()
        + suite_rows()
        + control_rows()
        + before_after_rows()
    )
    lines = [
        "| measure | card | size | figure | against | date | command | JSON |",
        "|---|---|---|---:|---|---|---|---|",
    ]
    lines += ["| " + " | ".join(r[:7]) + f" | `{r[7]}` |" for r in rows]
    return "\n".join(lines)


def replace_between_markers(text: str, body: str) -> str:
    if START not in text or END not in text:
        raise ValueError(f"the file lacks the {START} ... {END} markers")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{body}\n{END}{tail}"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--write", default=None, help="a file with the markers (benchmarks/README.md)"
    )
    args = parser.parse_args(argv)
    body = table()
    if args.write is None:
        print(body)
        return
    with open(args.write) as f:
        text = f.read()
    with open(args.write, "w") as f:
        f.write(replace_between_markers(text, body))
    print(f"updated {args.write}")


if __name__ == "__main__":
    main()
