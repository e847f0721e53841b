"""The training driver and `onn-jax train`: built-in gait, reproducibility, errors."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import onn_jax as oj
from onn_jax import cli
from onn_jax._src.natural_gradient import stratified_steps
from onn_jax.fitness import closed_form_fitness, harmonic_fit
from onn_jax.gaits import nao_walk, steady_cycles
from onn_jax.training import TrainConfig, train

from compiles import count_compiles
from numerics import assert_solves


@pytest.fixture(scope="module")
def walk():
    gait = nao_walk()
    t, y = steady_cycles(gait, 2)
    return t, y, gait.period


# CI size: 6 swarms of 48 particles, at most 240 iterations, 2 gait cycles (T = 200).
CI_CONFIG = TrainConfig(
    num_particles=48,
    stages=(("bias", 10), ("neurons", 220), ("coupling", 10)),
    target_rmse=0.04,
)


def test_training_the_biped_on_the_built_in_gait_reaches_005_rad(walk):
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    result = train(jax.random.key(0), spec, t, y, CI_CONFIG, period=period)
    assert result.rmse < 0.05, result.rmse_per_joint
    # The reported RMSE is that of the assembled parameters, through the public path.
    outputs = oj.simulate(spec, result.params, len(t))
    direct = float(jnp.sqrt(jnp.mean((outputs - y) ** 2)))
    assert direct == pytest.approx(result.rmse, rel=1e-4)
    _, yard = harmonic_fit(t, y, period, 3)
    assert result.rmse > 0.9 * float(np.sqrt(np.mean(yard**2)))  # no better than LSQ
    assert result.history.shape == (result.iterations, 6)
    assert np.all(np.diff(result.history, axis=0) <= 0)  # bests never worsen


def test_same_seed_same_result_and_different_seed_differs(walk):
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    small = TrainConfig(
        num_particles=8, stages=(("bias", 5), ("neurons", 15)), chunk=10
    )
    a = train(jax.random.key(1), spec, t, y, small, period=period)
    b = train(jax.random.key(1), spec, t, y, small, period=period)
    c = train(jax.random.key(2), spec, t, y, small, period=period)
    for x, z in zip(a.params, b.params, strict=True):
        np.testing.assert_array_equal(x, z)
    np.testing.assert_array_equal(a.history, b.history)
    assert not np.array_equal(a.params.v1, c.params.v1)


def sum_of_sines():
    spec = oj.NetworkSpec.single_joint(3)
    true = oj.ONNParams(
        w=jnp.array([[0.6, 0.25, -0.15]]),
        v1=jnp.array([[2 * math.pi, 4 * math.pi, 6 * math.pi]]),
        v2=jnp.array([[0.3, 1.2, -0.7]]),
        bias=jnp.array([0.1]),
        d=jnp.zeros(0),
    )
    t = oj.network.time_grid(spec, 200)
    return spec, np.asarray(t), np.asarray(oj.closed_form(spec, true, t))


def test_natural_gradient_term_reaches_the_target_in_fewer_iterations():
    spec, t, y = sum_of_sines()
    budget = 200
    # From uniform starts: the harmonic fit of this sum of sines is within the O-
    # function's 2% of the target already, and the test is of the optimiser.
    config = dict(
        num_particles=32,
        stages=(("all", budget),),
        target_rmse=2e-3,
        chunk=10,
        patience=budget,
        init="random",
    )
    # "sampled": the exact estimator from 24 of the 200 steps (fisher_samples).
    fields = {
        "exact": {"estimator": "exact"},
        "sampled": {"estimator": "exact", "fisher_samples": 24},
        "none": {"estimator": "none"},
    }
    iters = {name: [] for name in fields}
    for seed in range(4):
        for name, extra in fields.items():
            r = train(
                jax.random.key(seed),
                spec,
                t,
                y,
                TrainConfig(**extra, **config),
                period=1.0,
            )
            iters[name].append(r.iterations if r.rmse <= 2e-3 else budget + 1)
    # Measured: NG-PSO about 60-90 iterations, plain PSO about 120-170 or never.
    for name in ("exact", "sampled"):
        assert np.median(iters[name]) < 0.8 * np.median(iters["none"]), iters
        assert max(iters[name]) <= budget, iters


def test_bad_training_input_raises(walk):
    t, y, _ = walk
    spec = oj.NetworkSpec.biped()
    with pytest.raises(ValueError, match=r"y_teach must have shape \(T, J\)"):
        train(jax.random.key(0), spec, t, y[:, :5])
    with pytest.raises(ValueError, match="finite"):
        train(jax.random.key(0), spec, t, np.where(y > 0.5, np.nan, y))
    chain = oj.NetworkSpec(
        num_joints=3, neurons_per_joint=2, inter_edges=((0, 1), (1, 2))
    )
    with pytest.raises(ValueError, match="deeper chain"):
        train(jax.random.key(0), chain, t, y[:, :3])
    with pytest.raises(ValueError, match="unknown stage"):
        TrainConfig(stages=(("weights", 3),))
    with pytest.raises(ValueError, match="estimator"):
        TrainConfig(estimator="adam")
    with pytest.raises(ValueError, match="frequency band"):
        train(jax.random.key(0), spec, t, y, period=0.05)
    with pytest.raises(ValueError, match="fitness must be"):
        TrainConfig(fitness="mujoco")
    with pytest.raises(ValueError, match=r"t_k = k \* spec.dt"):
        train(jax.random.key(0), spec, 2 * t, y, TrainConfig(fitness="simulate"))
    with pytest.raises(ValueError, match="fisher_samples must be a positive"):
        TrainConfig(fisher_samples=0)
    for bad in (TrainConfig(fisher_samples=8), TrainConfig(fisher_samples=len(t) + 1)):
        with pytest.raises(ValueError, match=r"11 <= fisher_samples <= T"):
            train(jax.random.key(0), spec, t, y, bad)
    with pytest.raises(ValueError, match="needs estimator='exact'"):
        train(
            jax.random.key(0),
            spec,
            t,
            y,
            TrainConfig(estimator="none", fisher_samples=20),
        )


def test_simulated_fitness_equals_the_closed_form_and_trains(walk):
    """Open loop the Euler path of Eq. 1-3 scores particles as Eq. 11 does, and
    training through it improves the network as the closed form does."""
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    # Uniform starts: from the harmonic fit there would be little left to improve.
    small = TrainConfig(
        num_particles=8, stages=(("bias", 5), ("neurons", 15)), chunk=10, init="random"
    )
    a = train(jax.random.key(3), spec, t, y, small, period=period)
    b = train(
        jax.random.key(3),
        spec,
        t,
        y,
        dataclasses.replace(small, fitness="simulate"),
        period=period,
    )
    # The two fitnesses differ only by rounding (tests/test_fitness.py checks them
    # on the same swarms), but a near-tie between two particles may then be decided
    # either way, so the runs are compared by what they reach, not step by step:
    # both improve, and the simulated run's network scores under the closed form as
    # it did under the scan (the open-loop tolerance of tests/test_fitness.py).
    for run in (a, b):
        assert run.history[-1].max() < 0.5 * run.history[0].max()
    closed = closed_form_fitness(spec, b.params, t, y)
    np.testing.assert_allclose(closed, b.rmse_per_joint, rtol=1e-3, atol=1e-5)


def _interpreted_on_a_gpu(monkeypatch, name):
    """Make training see a GPU and run the Pallas kernel ``onn_jax.fused.<name>``
    interpreted, as a GPU would run it compiled; returns the list its calls append
    to."""
    from onn_jax._src import backend, fused
    from onn_jax._src.training import step

    kernel, calls = getattr(fused, name), []

    def interpreted(*args, **kwargs):
        calls.append(1)
        return kernel(*args, interpret=True, **kwargs)

    monkeypatch.setattr(backend, "name", lambda: "gpu")
    monkeypatch.setattr(step, name, interpreted)
    return calls


@pytest.mark.slow
def test_fused_fitness_uses_the_pallas_kernel_on_a_gpu_and_the_scan_elsewhere(
    walk, monkeypatch
):
    from onn_jax._src.training.problem import (
        Problem,
        frequency_bands,
        joint_bounds,
    )
    from onn_jax._src.training.step import swarm_fitness

    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    config = TrainConfig(fitness="fused")
    bounds = joint_bounds(spec, y, frequency_bands(spec, config, t, y, period))
    keys = jax.random.split(jax.random.key(0), spec.num_joints)
    positions = jax.vmap(lambda k, b: oj.pso.draw(k, 4, b))(keys, bounds)
    has = jnp.asarray(np.asarray(spec.incoming_edge()) >= 0, jnp.float32)
    t32, y32 = jnp.asarray(t, jnp.float32), jnp.asarray(y, jnp.float32)
    problem = Problem(bounds, t32, y32, has, None, None, None)

    def fitness(name):
        settings = dataclasses.replace(config, fitness=name).settings()
        return swarm_fitness(spec, settings, problem, positions)

    want = fitness("simulate")  # (J, S), the scan
    np.testing.assert_array_equal(fitness("fused"), want)  # CPU: the scan itself
    calls = _interpreted_on_a_gpu(monkeypatch, "simulate_fitness_fused")
    got = fitness("fused")
    assert calls and got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_fused_natural_gradient_kernel_on_a_gpu_and_xla_elsewhere(walk, monkeypatch):
    """``ng_kernel="fused"`` and the default ``"auto"``: the XLA path itself on the
    CPU, the Pallas kernel (interpreted here) on a GPU, for the sampled-time
    estimator with its weight."""
    from onn_jax._src.training.problem import (
        frequency_bands,
        joint_bounds,
        stage_mask,
    )

    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    config = TrainConfig(ng_kernel="fused", fisher_samples=24)
    bounds = joint_bounds(spec, y, frequency_bands(spec, config, t, y, period))
    from onn_jax._src.training.step import direction

    joint = 3  # the right hip pitch: an edge into it, so its d moves too
    mask = stage_mask(spec, "all")[joint]
    box = jax.tree.map(lambda x: x[joint], bounds)
    positions = oj.pso.draw(jax.random.key(0), 6, box)
    t32, y32 = jnp.asarray(t, jnp.float32), jnp.asarray(y[:, joint], jnp.float32)
    span = box.upper - box.lower

    def term(name, traced=False):
        # Without the trust region: the estimator's own direction, the Gauss-Newton
        # step; times 2 sigma^2 (exact in float64) the natural gradient solved for.
        cfg = dataclasses.replace(config, ng_kernel=name, trust_region=None)
        step = direction(
            spec, cfg.settings(), t32, y32, jnp.asarray(mask), 1.0, span,
            jax.random.key(3), positions,
        )  # fmt: skip
        return step if traced else np.asarray(step, np.float64) * (2 * cfg.sigma**2)

    want = term("xla")
    for name in ("fused", "auto"):  # CPU: the XLA path itself
        np.testing.assert_array_equal(term(name), want)
    calls = _interpreted_on_a_gpu(monkeypatch, "joint_natural_gradient_fused")
    got = term("fused")
    assert calls and got.shape == want.shape
    before = len(calls)
    # The default, "auto": the kernel (traced only).
    jax.eval_shape(lambda: term("auto", traced=True))
    assert len(calls) == before + 1
    # Both paths are correct float32 solves of the same 24-step system: cond(F) is
    # about 2e7 here (24 rows for 11 coordinates, damping 1e-3), so their forward
    # errors may reach tens of percent, but each solves a system within rounding of
    # the exact one (tests/numerics.py): a backward-error bound of the numerics.
    num = len(t)
    steps = np.asarray(stratified_steps(jax.random.key(3), num, 24))
    for path in (got, want):
        assert_solves(
            spec, positions, path, y[steps, joint], t[steps], config.sigma,
            config.damping, mask, num / 24,
        )  # fmt: skip
    with pytest.raises(ValueError, match="ng_kernel='fused' needs"):
        TrainConfig(ng_kernel="fused", estimator="enac")
    with pytest.raises(ValueError, match="ng_kernel must be"):
        TrainConfig(ng_kernel="pallas")
    assert TrainConfig(estimator="enac").ng_kernel == "auto"  # no error: XLA
    # A sharded run keeps the XLA path under "auto": the kernel is never called.
    calls.clear()
    small = TrainConfig(num_particles=8, stages=(("neurons", 2),), fisher_samples=12)
    result = train(jax.random.key(0), spec, t, y, small, period=period, shard=True)
    assert not calls and np.isfinite(result.rmse)


@pytest.mark.slow
def test_fused_natural_gradient_kernel_in_a_sweep_batches_over_runs(walk, monkeypatch):
    """``sweep`` vmaps the fused natural-gradient kernel (``ng_kernel="auto"``, the
    default) over runs with batched hyperparameters (interpreted here, as on a GPU):
    each run of a two-run sweep is the one-run sweep of its key and hyperparameters.

    Not compared with the XLA path's sweep: with 12 steps for 11 coordinates the two
    float32 solves differ by tens of percent (tests/numerics.py), and a run's
    decisions then part. The kernel's own accuracy is checked in
    tests/test_natural_gradient.py; here the batching, which does the same arithmetic
    a run, must not change it."""
    from onn_jax import pso

    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    # Uniform starts, so that three iterations move the runs' bests apart.
    config = TrainConfig(
        num_particles=16, stages=(("neurons", 3),), fisher_samples=12, init="random"
    )
    keys = jnp.stack([jax.random.key(0), jax.random.key(1)])
    inertia, c3 = np.array([0.7, 0.5], np.float32), np.array([0.5, 1.0], np.float32)
    calls = _interpreted_on_a_gpu(monkeypatch, "joint_natural_gradient_fused")
    hps = pso.PSOHyperparams(inertia, 1.5, 1.5, c3)
    got = oj.sweep(keys, spec, t, y, hps, config, period=period)
    assert calls
    assert not np.array_equal(got.history[0], got.history[1])  # the runs differ
    assert np.all(np.diff(got.history, axis=1) <= 0) and np.all(np.isfinite(got.rmse))
    for k in range(2):
        one = pso.PSOHyperparams(inertia[k : k + 1], 1.5, 1.5, c3[k : k + 1])
        alone = oj.sweep(keys[k : k + 1], spec, t, y, one, config, period=period)
        np.testing.assert_allclose(alone.history[0], got.history[k], rtol=1e-6)
        np.testing.assert_allclose(
            alone.rmse_per_joint[0], got.rmse_per_joint[k], rtol=1e-6
        )


def test_changing_the_stopping_rules_does_not_recompile(walk):
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    # The configuration of the reproducibility test above: its loop is compiled.
    small = TrainConfig(
        num_particles=8, stages=(("bias", 5), ("neurons", 15)), chunk=10
    )
    train(jax.random.key(0), spec, t, y, small, period=period)
    other = dataclasses.replace(small, target_rmse=0.3, patience=7, stall_tol=1e-3)
    with count_compiles() as seen:
        result = train(jax.random.key(0), spec, t, y, other, period=period)
    assert not seen and result.iterations <= 20


def test_cli_train_writes_every_output(tmp_path):
    out = tmp_path / "run"
    argv = [
        "train",
        "--out",
        str(out),
        "--particles",
        "8",
        "--stages",
        "bias:4,neurons:12,coupling:4",
        "--quiet",
    ]
    assert cli.main(argv) == 0
    for name in (
        "metrics.json",
        "params.npz",
        "history.csv",
        "fit.png",
        "learning_curve.png",
    ):
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["rmse_per_joint_rad"]) == set(oj.network.BIPED_JOINTS)
    assert metrics["iterations"] == 20
    assert metrics["ratio_to_yardstick"] == pytest.approx(
        metrics["rmse_rad"] / metrics["yardstick_rmse_rad"]
    )
    with np.load(out / "params.npz") as params:
        assert params["w"].shape == (6, 3) and params["d"].shape == (3,)
    lines = (out / "history.csv").read_text().splitlines()
    assert len(lines) == 21 and lines[0].startswith("iteration,stage,rmse")
    assert (out / "checkpoint.npz").stat().st_size > 0
    # The seed is part of the run: its checkpoint is not resumed under another.
    assert cli.main([*argv, "--resume", "--seed", "7"]) == 2


def test_training_refuses_targets_beyond_the_output_clip(walk):
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    with pytest.raises(ValueError, match=r"beyond the network's output clip M1"):
        train(jax.random.key(0), spec, t, np.degrees(y), CI_CONFIG, period=period)


def test_cli_train_bad_input_exits_nonzero_without_traceback(tmp_path, capsys):
    # More cases in tests/test_cli_inputs.py.
    bad = tmp_path / "bad.csv"
    bad.write_text("# units=rad\ntime,left_hip_pitch\n0,1\n0.01,2\n")
    assert cli.main(["train", "--trajectory", str(bad), "--out", str(tmp_path)]) == 2
    assert "missing" in capsys.readouterr().err
    out = str(tmp_path)
    args = ["train", "--estimator", "enac", "--ng-kernel", "fused", "--out", out]
    assert cli.main(args) == 2
    assert "ng_kernel='fused' needs estimator='exact'" in capsys.readouterr().err


def test_resume_after_interrupt_equals_an_uninterrupted_run(walk, tmp_path):
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    config = TrainConfig(
        num_particles=8, stages=(("bias", 10), ("neurons", 30)), chunk=5
    )
    whole = train(jax.random.key(3), spec, t, y, config, period=period)
    path = str(tmp_path / "ckpt.npz")

    def interrupt(stage, iteration, rmse):
        if iteration == 25:  # Ctrl-C in the middle of the neurons stage
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(
            jax.random.key(3),
            spec,
            t,
            y,
            config,
            period=period,
            callback=interrupt,
            checkpoint=path,
            checkpoint_every=10,
        )
    resumed = train(
        jax.random.key(3),
        spec,
        t,
        y,
        config,
        period=period,
        checkpoint=path,
        resume=True,
    )
    assert resumed.iterations == whole.iterations == 40
    for a, b in zip(whole.params, resumed.params, strict=True):
        np.testing.assert_array_equal(a, b)  # bit for bit on the CPU
    np.testing.assert_array_equal(whole.history, resumed.history)
    assert resumed.history_stage == whole.history_stage
    other = TrainConfig(
        num_particles=8, stages=(("bias", 10), ("neurons", 31)), chunk=5
    )
    for key, cfg in ((jax.random.key(3), other), (jax.random.key(4), config)):
        with pytest.raises(oj.CheckpointError, match="another run"):
            train(key, spec, t, y, cfg, period=period, checkpoint=path, resume=True)


def test_a_ctrl_c_during_a_checkpoint_write_comes_after_it(walk, tmp_path, monkeypatch):
    # A SIGINT in the middle of np.savez used to cut the write short (the temporary
    # file removed, a half-made ZipFile left to print a traceback at teardown): the
    # write now finishes and the interrupt is raised after it.
    import signal

    from onn_jax._src.training.checkpoint import load_checkpoint, save_checkpoint

    t, y, period = walk
    first = str(tmp_path / "first.npz")
    config = TrainConfig(num_particles=4, stages=(("bias", 4),), chunk=2)
    train(jax.random.key(0), oj.NetworkSpec.biped(), t, y, config, period=period,
          callback=lambda *_: None, checkpoint=first)  # fmt: skip
    loop, elapsed = load_checkpoint(first)
    savez = np.savez

    def interrupted_savez(*args, **kwargs):
        signal.raise_signal(signal.SIGINT)  # lands inside the write
        return savez(*args, **kwargs)

    monkeypatch.setattr(np, "savez", interrupted_savez)
    second = tmp_path / "second.npz"
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            save_checkpoint(str(second), loop, "fp", elapsed)
    finally:
        signal.signal(signal.SIGINT, previous)
    again, _ = load_checkpoint(str(second), "fp")

    def plain(x):
        return x._replace(key=jax.random.key_data(x.key))

    for a, b in zip(
        jax.tree.leaves(plain(loop)), jax.tree.leaves(plain(again)), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert [p.name for p in tmp_path.iterdir() if ".tmp" in p.name] == []


def _resigned(arrays: dict) -> dict:
    """``arrays`` with a digest recomputed as an editor who read the format would:
    SHA-256 of every array's name, dtype, shape and bytes in name order."""
    import hashlib

    arrays = {k: v for k, v in arrays.items() if k != "digest"}
    digest = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        digest.update(a.tobytes())
    return {**arrays, "digest": np.array(digest.hexdigest())}


def test_an_edited_checkpoint_is_refused_field_by_field(walk, tmp_path):
    """Edited with the fingerprint left valid, a checkpoint once resumed as "after -2
    iterations" or crashed deep in JAX: its digest now covers the contents, and with
    a valid digest every field is checked against the run it would continue."""
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    config = TrainConfig(num_particles=4, stages=(("bias", 4), ("neurons", 4)), chunk=2)
    path = tmp_path / "ckpt.npz"

    def run(resume):
        return train(
            jax.random.key(0), spec, t, y, config, period=period,
            callback=lambda *_: None, checkpoint=str(path), resume=resume,
        )  # fmt: skip

    run(False)
    with np.load(path) as data:
        saved = {k: data[k] for k in data.files}

    def counters(*values):  # stage, done in it, iterations run, since improvement
        return {"counters": np.array(values, np.int64)}

    edits = [
        (counters(99, 0, 8, 0), False, "changed after it was written"),
        (counters(99, 0, 8, 0), True, "stage 99"),
        (counters(2, 0, -5, 0), True, "-5 iterations"),
        (counters(1, 50, 8, 0), True, "50 iterations done of stage 1's 4"),
        ({"state_position": saved["state_position"][:, :2]}, True, "states.position"),
        ({"history": saved["history"].astype(np.float64)}, True, "float64"),
        ({"elapsed": np.float64(np.nan)}, True, "elapsed time nan"),
        ({"key": saved["key"][:1]}, True, "lacks or mangles a field"),
    ]
    for change, sign, piece in edits:
        arrays = {**saved, **change}
        np.savez(path, **(_resigned(arrays) if sign else arrays))
        with pytest.raises(oj.CheckpointError, match=piece):
            run(True)
    np.savez(path, **saved)  # as written: resumes
    assert run(True).iterations == 8


def test_the_compiled_stage_loop_takes_the_host_loops_steps(walk):
    # Without a callback, train runs its stages as one compiled program; with one,
    # chunk by chunk from Python. A remainder chunk (6 = 4 + 2), an empty stage, the
    # stall rule and the target rule must give the same steps in both.
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    config = TrainConfig(
        num_particles=8,
        stages=(
            ("bias", 6),
            ("coupling", 0),
            ("neurons", 23),
            ("all", 9),
            ("neurons", 40),
        ),
        chunk=4,
        patience=4,
        stall_tol=2e-3,
        target_rmse=0.12,
        init="random",  # the harmonic start would meet the target at once
    )
    calls = []
    device = train(jax.random.key(5), spec, t, y, config, period=period)
    host = train(
        jax.random.key(5),
        spec,
        t,
        y,
        config,
        period=period,
        callback=lambda *args: calls.append(args),
    )
    assert calls and calls[-1][1] == host.iterations
    assert device.iterations == host.iterations < 6 + 23 + 9 + 40  # stages stopped
    assert device.history_stage == host.history_stage
    assert device.history_stage[:7] == ("bias",) * 6 + ("neurons",)
    np.testing.assert_array_equal(device.history, host.history)
    for a, b in zip(device.params, host.params, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_ablations_are_defined_once():
    from onn_jax.pso import PSOHyperparams
    from onn_jax.training import ABLATIONS, ablation

    config = TrainConfig(estimator="exact", fisher_samples=16)
    hp = PSOHyperparams.paper(c3=0.7)
    assert ablation("ng-pso", config, hp) == (config, hp)
    plain, plain_hp = ablation("pso", config, hp)
    assert plain.estimator == "none" and plain.fisher_samples is None
    assert plain_hp == hp._replace(c3=0.0)  # the swarm terms as given
    alone, alone_hp = ablation("ng-only", config, hp)
    assert alone == config  # the whole swarm, the same estimator
    assert alone_hp == PSOHyperparams(inertia=0.0, c1=0.0, c2=0.0, c3=1.0)
    assert ablation("ng-only", config, None, ng_c3=0.5)[1].c3 == 0.5
    with pytest.raises(ValueError, match="needs estimator"):
        ablation("ng-only", dataclasses.replace(config, estimator="none"))
    with pytest.raises(ValueError, match="ablation must be one of"):
        ablation("sgd", config)
    assert set(ABLATIONS) == {"ng-pso", "pso", "ng-only"}


def test_cli_ablation_natural_gradient_only(tmp_path):
    out = tmp_path / "ng"
    argv = [
        "train",
        "--out",
        str(out),
        "--ablation",
        "ng-only",
        "--stages",
        "bias:2,neurons:8",
        "--quiet",
    ]
    assert cli.main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["ablation"] == "ng-only"
    assert metrics["config"]["hyperparameters"]["c1"] == 0.0
    assert metrics["config"]["train_config"]["num_particles"] == 64  # as in compare
    assert (
        cli.main([*argv[:-1], "--estimator", "none"]) == 2
    )  # ng-only needs a gradient


def test_sweep_runs_many_swarms_in_one_call_and_matches_train(walk, tmp_path):
    from onn_jax.pso import PSOHyperparams
    from onn_jax.training import sweep

    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    config = TrainConfig(num_particles=8, stages=(("bias", 4), ("neurons", 16)))
    # Four runs of these stages: the CLI's sweep below is the same program.
    keys = jax.random.split(jax.random.key(5), 4)
    hps = PSOHyperparams(c3=jnp.array([0.0, 0.5, 0.5, 1.0]))
    result = sweep(keys, spec, t, y, hps, config, target_rmse=0.5, period=period)
    assert result.rmse.shape == (4,) and result.history.shape == (4, 20)
    assert np.all(result.iterations_to_target >= 1)  # 0.5 rad is reached at once
    # That a run of the sweep is train() of its key, step for step, is the next test.
    argv = [
        "sweep",
        "--out",
        str(tmp_path),
        "--particles",
        "8",
        "--stages",
        "bias:4,neurons:16",
        "--seeds",
        "2",
        "--c3",
        "0",
        "0.5",
    ]
    assert cli.main(argv) == 0
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and rows[0].startswith("seed,inertia,c1,c2,c3")


def test_a_large_sweep_runs_in_calls_with_the_one_calls_results(tmp_path, monkeypatch):
    """A grid past SWEEP_CALL runs goes through in calls (the last padded), with a
    progress bar; each run is the same vmapped program, so the results agree with
    one call's to float32 rounding of an RMSE (vmap may reorder a reduction)."""
    from onn_jax._src.cli import commands

    def rmse(out):
        rows = (out / "sweep.csv").read_text().splitlines()[1:]
        return np.array([float(r.split(",")[5]) for r in rows])

    argv = ["sweep", "--particles", "8", "--stages", "bias:2,neurons:6", "--seeds",
            "3", "--c3", "0", "0.5", "--quiet"]  # fmt: skip
    assert cli.main([*argv, "--out", str(tmp_path / "one")]) == 0
    monkeypatch.setattr(commands, "SWEEP_CALL", 4)  # 6 runs: a call of 4, then 2 + 2
    assert cli.main([*argv, "--out", str(tmp_path / "calls")]) == 0
    np.testing.assert_allclose(
        rmse(tmp_path / "calls"), rmse(tmp_path / "one"), rtol=1e-5
    )


def test_a_sweep_run_is_the_training_run_of_its_key(walk):
    # sweep is a vmap of train's stage loop with stopping rules that never fire: run k
    # takes the steps of train(keys[k]) with the same hyperparameters. vmap may
    # reorder a reduction, so the histories agree to float32 rounding of an RMSE.
    t, y, period = walk
    spec = oj.NetworkSpec.biped()
    config = TrainConfig(
        num_particles=8, stages=(("bias", 3), ("neurons", 12)), chunk=5,
        patience=10**9, init="random",
    )  # fmt: skip
    hp = oj.PSOHyperparams.constriction(c3=0.5)
    keys = jax.random.split(jax.random.key(4), 2)
    swept = oj.sweep(keys, spec, t, y, hp, config, period=period)
    for k in range(2):
        alone = train(keys[k], spec, t, y, config, hp, period=period)
        overall = np.sqrt(np.mean(alone.history**2, axis=1))
        np.testing.assert_allclose(swept.history[k], overall, rtol=1e-5)
        np.testing.assert_allclose(
            swept.rmse_per_joint[k], alone.history[-1], rtol=1e-5
        )
    assert not np.allclose(swept.history[0], swept.history[1])
