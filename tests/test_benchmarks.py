"""The benchmark reporting tools: benchmarks/README.md's results table is the one
generated from the committed JSON, and the scaling plots draw from any results
directory."""

import importlib.util
import json
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load(name):
    path = os.path.join(ROOT, "benchmarks", f"{name}.py")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_results_table_is_generated_from_the_committed_json():
    perf = load("perf_table")
    with open(os.path.join(ROOT, "benchmarks", "README.md")) as f:
        readme = f.read()
    body = perf.table()
    assert body.count("\n") >= 10  # rows from every committed benchmark
    assert perf.replace_between_markers(readme, body) == readme, (
        "benchmarks/README.md's results table is stale: run "
        "python benchmarks/perf_table.py --write benchmarks/README.md"
    )
    for line in body.splitlines()[2:]:
        path = line.rsplit("`", 2)[-2]
        assert os.path.exists(os.path.join(ROOT, path)), path
    with pytest.raises(ValueError, match="markers"):
        perf.replace_between_markers("no markers here", body)


def test_scaling_plots_are_drawn_from_a_results_directory(tmp_path):
    plot = load("plot_scaling")
    env = {"backend": "cpu", "device_kind": "cpu"}
    rows = [
        {
            "sweep": "particles",
            "kernel": "fitness",
            "particles": p,
            "neuron_steps_per_s": 1e9,
            "temp_bytes": 4 * p * 6000,
        }
        for p in (64, 1024)
    ]
    rows += [
        {
            "sweep": "steps",
            "kernel": "fitness",
            "particles": 64,
            "steps": s,
            "run_s_median": s * 1e-6,
        }
        for s in (100, 200)
    ]
    rows += [
        {
            "sweep": "ng_params",
            "kernel": "ng_dense",
            "num_params": d,
            "us_per_particle": d**2,
        }
        for d in (27, 63)
    ]
    with open(tmp_path / "scaling_cpu_cpu.json", "w") as f:
        json.dump({"environment": env, "results": rows}, f)
    plot.main(["--results", str(tmp_path)])
    for name in ("particles", "steps", "neurons", "ng_params"):
        assert (tmp_path / f"scaling_{name}.png").stat().st_size > 1000
    with pytest.raises(SystemExit, match="no scaling"):
        plot.main(["--results", str(tmp_path / "empty")])


def test_multi_device_efficiencies_device_counts_and_plot(tmp_path):
    bench = load("bench_multi_device")
    assert bench.device_counts(1) == [1]
    assert bench.device_counts(8) == [1, 2, 4, 8]
    assert bench.device_counts(6) == [1, 2, 4, 6]
    rows = [
        {
            "workload": "ngpso",
            "scaling": s,
            "devices": n,
            "size": size,
            "run_s_median": t,
        }
        for s, n, size, t in (
            ("weak", 1, 64, 1.0),
            ("weak", 4, 256, 1.25),
            ("strong", 1, 256, 4.0),
            ("strong", 4, 256, 2.0),
        )
    ]
    got = {
        (r["scaling"], r["devices"]): r["efficiency"] for r in bench.efficiencies(rows)
    }
    # weak: t1 / tn; strong: t1 / (n tn)
    assert got == {
        ("weak", 1): 1.0,
        ("weak", 4): 0.8,
        ("strong", 1): 1.0,
        ("strong", 4): 0.5,
    }
    with pytest.raises(SystemExit):
        bench.parse(["--per-device", "0"])
    with pytest.raises(SystemExit):
        bench.parse(["--workloads", "nope"])
    path = tmp_path / "multi_device_sharded_cpu_cpu.json"
    data = {
        "environment": {"backend": "cpu", "device_kind": "cpu"},
        "mode": "sharded",
        "host_devices": 4,
        "results": rows,
    }
    path.write_text(json.dumps(data))
    png = load("plot_multi_device").plot(str(path))
    assert os.path.getsize(png) > 1000


def test_kernel_counts_counts_a_loop_bodys_launching_operations():
    import jax
    import jax.numpy as jnp

    counts = load("_timing").kernel_counts

    def program(body):
        scan = jax.jit(lambda x: jax.lax.scan(body, x, None, length=5))
        return scan.lower(jnp.ones(8)).compile().as_text()

    # The elementwise body fuses into one operation (plus the loop's own counter);
    # a sort cannot fuse, so the same body with one adds at least one launch.
    plain = counts(program(lambda c, _: (c * 2 + 1, None)))
    sorted_ = counts(program(lambda c, _: (jnp.sort(c) * 2 + 1, None)))
    assert len(plain["loop_bodies"]) == len(sorted_["loop_bodies"]) == 1
    assert 1 <= plain["loop_bodies"][0] < sorted_["loop_bodies"][0]
    assert plain["total"] >= plain["loop_bodies"][0]
    # A fusion is one launch: the operations of the computation it calls are not.
    hlo = """%fused (p: f32[8]) -> f32[8] {
  %p = f32[8]{0} parameter(0)
  %s = f32[8]{0} sine(%p)
  ROOT %m = f32[8]{0} multiply(%s, %s)
}

ENTRY %main (x: f32[8]) -> f32[8] {
  %x = f32[8]{0} parameter(0)
  ROOT %f = f32[8]{0} fusion(%x), kind=kLoop, calls=%fused
}
"""
    assert counts(hlo) == {"total": 1, "loop_bodies": []}


@pytest.mark.parametrize(
    "name",
    sorted(
        f[:-3]
        for f in os.listdir(os.path.join(ROOT, "benchmarks"))
        if f.endswith(".py")
    ),
)
def test_every_benchmark_script_imports(name):
    # A script that no longer imports (a helper renamed under it) fails here, not
    # on the next GPU call.
    load(name)


@pytest.mark.parametrize("name", ["bench_walker_suite", "train_walker"])
@pytest.mark.parametrize(
    "argv, says",
    [
        (["--estimator", "enac", "--ng-episodes", "1"], "--ng-episodes must be >= 2"),
        (["--estimator", "sgd"], "invalid choice: 'sgd'"),
    ],
)
def test_walking_benchmarks_refuse_a_bad_swarm_setting_in_one_line(
    name, argv, says, capsys
):
    if name == "bench_walker_suite":
        pytest.importorskip("dm_control")
    else:
        argv = [*argv, "--out", "unused"]
    with pytest.raises(SystemExit) as stop:
        load(name).main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and says in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--ls-iterations", "0"], "--ls-iterations must be >= 1"),
        (["--impl", "warp", "--engine", "cpu"], "--impl warp goes with --engine mjx"),
    ],
)
def test_the_walker_benchmark_refuses_a_bad_physics_setting(argv, says, capsys):
    pytest.importorskip("dm_control")
    with pytest.raises(SystemExit) as stop:
        load("bench_walker_suite").main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and says in err


def test_the_shared_gait_problem_runs_through_the_public_training_api():
    import jax
    import numpy as np

    problem = load("_problem")
    gait = problem.gait_problem(1)
    config = problem.run_to_target_config(8, max_iters=4)
    states = gait.init(config, 8, jax.random.key(0))
    fit = np.asarray(gait.fitness(config, states.position))
    # At the start each personal best is the particle itself.
    np.testing.assert_allclose(fit, np.asarray(states.pbest_fitness), rtol=1e-6)
    _, best = gait.chunk(config, 3, jax.random.key(1), states)
    best = np.asarray(best)
    assert best.shape == (3, gait.spec.num_joints)
    # A global best never gets worse.
    assert np.all(np.diff(best, axis=0) <= 0)
    assert np.all(best[0] <= np.asarray(states.gbest_fitness))


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--solvers", "10"], "expected ITERATIONS/LS_ITERATIONS"),
        (["--solvers", "0/4"], "must be >= 1"),
        (["--record", "no-such.json"], "--record no-such.json: not a"),
        (["--model", "no-such.xml"], "--model: "),
    ],
)
def test_the_walker_throughput_benchmark_refuses_a_bad_input_in_one_line(
    argv, says, capsys
):
    with pytest.raises(SystemExit) as stop:
        load("bench_walker_mjx").main([*argv, "--out", "unused"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and says in err and "Traceback" not in err


@pytest.mark.slow
def test_the_walker_throughput_benchmark_times_a_rollout_and_its_return(tmp_path):
    """Two rollouts of three control steps on MJX, and on a CPU machine the C engine's
    beside them: rates counted from the sizes, returns of at most one a step (the walk
    reward is in [0, 1])."""
    pytest.importorskip("dm_control")
    import jax

    load("bench_walker_mjx").main(
        ["--sizes", "2", "--steps", "3", "--solvers", "10/20", "--out", str(tmp_path)]
    )
    (path,) = tmp_path.glob("mjx_walker_*.json")
    rows = json.loads(path.read_text())["results"]
    on_cpu = jax.default_backend() == "cpu"
    assert [r["impl"] for r in rows] == (["jax", "mujoco_c"] if on_cpu else ["jax"])
    steps = 2 * 3 * 10  # ten physics steps a control step
    for row in rows:
        assert "unfinished" not in row and row["rollouts"] == 2
        assert row["physics_steps_per_s"] == pytest.approx(steps / min(row["run_s"]))
        assert 0.0 < row["mean_return"] <= 3.0


def test_the_walker_throughput_table_marks_a_cut_row_and_pairs_warp_with_jax(
    tmp_path, monkeypatch
):
    perf = load("perf_table")
    monkeypatch.setattr(perf, "RESULTS", str(tmp_path))
    case = {"control_steps": 10, "solver_iterations": 10, "ls_iterations": 20}
    done = {"compile_plus_first_run_s": 1.0, "run_s": [1.0], "mean_return": 5.0}
    results = [
        {**case, **done, "impl": "jax", "rollouts": 8, "physics_steps_per_s": 2e3},
        {**case, **done, "impl": "warp", "rollouts": 8, "physics_steps_per_s": 6e3},
        {**case, "impl": "jax", "rollouts": 64, "unfinished": True},
    ]
    env = {"backend": "gpu", "device_kind": "Card", "date": "2026-01-01"}
    data = {"benchmark": "mjx_walker", "environment": env, "results": results}
    (tmp_path / "mjx_walker_gpu_card.json").write_text(json.dumps(data))
    rows = perf.mjx_walker_rows()
    assert [r[3] for r in rows] == [
        "2.00e3 physics steps/s",
        "6.00e3 physics steps/s",
        "did not finish",
    ]
    assert rows[1][4] == "3.00x JAX, same run"
    assert perf.mjx_rows() == []  # the biped's table reads mjx_*.json of its own kind


def test_the_control_benchmarks_throughput_counts_the_physics_it_ran(tmp_path):
    """``bench_control.py --throughput``: the closed loop with the task's reward and
    ``mujoco.rollout`` alone on the same batch and steps, rates counted from the sizes
    (the hopper: four physics steps a 20 ms control step of 5 ms steps)."""
    pytest.importorskip("dm_control")
    bench = load("bench_control")
    name = "hopper-stand"
    from onn_jax import suite
    from onn_jax.sim import make_robot

    model = suite.suite_model(name)
    robot = make_robot(model, suite.suite_mapping(name, sensors="torso"))
    row = bench.throughput(name, robot, suite.suite_task(name, model), 3, 4, 0)
    assert row["physics_steps"] == 3 * 4 * robot.map.substeps
    assert row["closed_loop_steps_per_s"] > 0 and row["mujoco_rollout_steps_per_s"] > 0
    assert row["of_mujoco_rollout"] == pytest.approx(
        row["closed_loop_steps_per_s"] / row["mujoco_rollout_steps_per_s"]
    )
