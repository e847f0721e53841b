"""Inputs, faults and misuse a user or an adversary tries, each against the command
line or the library: one line and a non-zero exit (or the library's ValueError), the
option or argument named, no traceback, and no output left behind, wrong or half
written. The classes are those that were once silent, obscure, hanging or crashing;
sizes too large for any machine are refused from an estimate before anything is
allocated."""

import gzip
import json
import os
import pickle
import subprocess
import sys

import jax
import numpy as np
import pytest

import onn_jax as oj
from onn_jax._src import cli
from onn_jax._src.host import host_free_bytes
from onn_jax._src.sim.model import biped_mapping, biped_xml
from onn_jax.gaits import (
    Trajectory,
    TrajectoryWarning,
    load_trajectory,
    save_trajectory,
)

JOINTS = oj.network.BIPED_JOINTS


def _record(t, y, path, units="rad", header=("time", *JOINTS)):
    rows = "\n".join(
        ",".join(f"{v:.6f}" for v in (tk, *yk)) for tk, yk in zip(t, y, strict=True)
    )
    path.write_text(f"# units={units}\n{','.join(header)}\n{rows}\n")
    return str(path)


def _files(tmp):
    """Every bad file of the table, by name."""
    t = np.arange(400) / 100
    y = np.stack([0.3 * np.sin(2 * np.pi * t + k) for k in range(6)], axis=1)
    files = {
        "ms": _record(1000 * t, y, tmp / "ms.csv"),
        "dup": _record(
            t, y, tmp / "dup.csv", header=("time", *JOINTS[:1] * 2, *JOINTS[2:])
        ),
        "const": _record(t, np.full_like(y, 0.1), tmp / "const.csv"),
    }
    gap = t.copy()
    gap[200:] += 0.5
    files["gap"] = _record(gap, y, tmp / "gap.csv")
    inf = y.copy()
    inf[5, 2] = np.inf
    files["inf"] = _record(t, inf, tmp / "inf.csv")
    (tmp / "gz.csv").write_bytes(gzip.compress(b"time,a\n0,1\n"))
    (tmp / "pickle.csv").write_bytes(pickle.dumps({"t": t}))
    np.save(tmp / "array.npy", y)
    os.replace(tmp / "array.npy", tmp / "array.npz")
    (tmp / "pickle.npz").write_bytes(pickle.dumps({"values": y}))
    (tmp / "noise.npz").write_bytes(os.urandom(512))
    names = np.array(JOINTS)
    np.savez(tmp / "complex.npz", t=t, values=y + 0j, joint_names=names, units="rad")
    os.mkfifo(tmp / "fifo.csv")
    os.symlink("/dev/zero", tmp / "zero.csv")
    for name in ("gz", "pickle"):
        files[name] = str(tmp / f"{name}.csv")
    for name in ("array", "pickle", "noise", "complex"):
        files[f"{name}.npz"] = str(tmp / f"{name}.npz")
    files["fifo"], files["zero"] = str(tmp / "fifo.csv"), str(tmp / "zero.csv")
    params = dict(w=np.full((6, 3), 0.1), v1=np.full((6, 3), 6.0), v2=np.zeros((6, 3)),
                  bias=np.zeros(6), d=np.zeros(3))  # fmt: skip
    gain = np.zeros((3, 6, 3))
    np.savez(tmp / "partial.npz", **params, gain_pa=gain)
    np.savez(tmp / "open.npz", **params)
    files["open"] = str(tmp / "open.npz")
    np.savez(
        tmp / "nan.npz", **params, gain_pa=gain + np.nan, gain_pb=gain, gain_pc=gain
    )
    files["partial"], files["nan"] = str(tmp / "partial.npz"), str(tmp / "nan.npz")
    g3 = dict(gain_pa=gain, gain_pb=gain, gain_pc=gain)
    np.savez(tmp / "mode.npz", **params, **g3, gain_recover=np.zeros((3, 6)))
    files["mode"] = str(tmp / "mode.npz")
    (tmp / "biped.xml").write_text(biped_xml())
    five = biped_mapping()
    five["outputs"] = five["outputs"][:5]
    (tmp / "five.json").write_text(json.dumps(five))
    files["xml"], files["five"] = str(tmp / "biped.xml"), str(tmp / "five.json")
    (tmp / "d.png").mkdir()
    os.mkfifo(tmp / "f.png")
    files["dir.png"], files["fifo.png"] = str(tmp / "d.png"), str(tmp / "f.png")
    return files


def _cases(f, out):
    """``(argv, a piece of the message)``, each exit 2; ``f`` the files, ``out``
    the output folder each may not write."""
    tr = ["train", "--out", out]
    sw = ["sweep", "--out", out]
    ro = ["rollout", "--out", out]
    co = ["control", "--suite", "hopper-stand", "--out", out]
    return [
        # Numbers outside the range where they mean something.
        ([*tr, "--c3", "1e10"], "--c3: must be <= 2"),
        ([*tr, "--c3", "1e39"], "--c3: must be <= 2"),
        ([*tr, "--sigma", "1e-30"], "--sigma: must be >= 1e-06"),
        ([*tr, "--sigma", "1e300"], "--sigma: must be <= 3.14"),
        ([*tr, "--particles", str(10**30)], "--particles: must be <= 2147483647"),
        ([*tr, "--stages", "bias:" + "9" * 20], "at most 2147483647 iterations"),
        ([*sw, "--inertia", "1e308"], "--inertia: must be <= 1"),
        ([*sw, "--inertia", "-1e30"], "--inertia: must be >= 0"),
        ([*sw, "--c1", "1e308"], "--c1: must be <= 4"),
        ([*sw, "--stages", "bias:0", "--seeds", "1"], "have no iterations"),
        (["compare", "--out", out, "--pcpg-eps", "1e308"], "RK4's stability bound"),
        (
            ["compare", "--out", out, "--swarm-epochs", "1"],
            "--swarm-epochs must be > 20",
        ),
        ([*ro, "--seconds", "1e9"], "--seconds must be at most"),
        ([*tr, "--neurons", "4"], "holds at most 3 neurons a joint"),
        (["train", "--out", ""], "--out is empty"),
        ([*co, "--neighbours", "-1"], "--neighbours: must be >= 0"),
        ([*co, "--neighbours", "2", "--method", "cma_es"], "neighbours is PSO's ring"),
        ([*co, "--training-starts", "fresh"], "training_starts='fresh' is for evosax"),
        ([*co, "--training-starts", "every"], "--training-starts: invalid choice"),
        (
            [*co, "--method", "cma_es", "--choose-on", "training"],
            "choose_on='training' needs fixed training starts",
        ),
        ([*co, "--choose-on", "best"], "--choose-on: invalid choice"),
        ([*co, "--method", "cma_es", "--validation", "0"], "--validation: must be"),
        # Files that are not what they say.
        ([*tr, "--trajectory", f["ms"]], "in milliseconds"),
        ([*tr, "--trajectory", f["dup"]], "appear more than once"),
        ([*tr, "--trajectory", f["gap"]], "has a gap of 0.51 s"),
        ([*tr, "--trajectory", f["inf"]], "NaN or inf (first at sample 5, column 2"),
        ([*tr, "--trajectory", f["const"]], "the signal is constant"),
        ([*tr, "--trajectory", f["gz"]], "not a text CSV: it holds gzip"),
        (
            [*tr, "--trajectory", f["pickle"]],
            "not a text CSV: it holds a Python pickle",
        ),
        ([*tr, "--trajectory", f["array.npz"]], "a single NumPy array (.npy)"),
        ([*tr, "--trajectory", f["pickle.npz"]], "not an .npz archive"),
        ([*tr, "--trajectory", f["noise.npz"]], "not an .npz archive"),
        ([*tr, "--trajectory", f["complex.npz"]], "values is complex"),
        ([*tr, "--trajectory", f["fifo"]], "not a regular file"),
        ([*tr, "--trajectory", f["zero"]], "not a regular file"),
        ([*ro, "--params", f["partial"]], "lacks ['gain_pb', 'gain_pc']"),
        ([*ro, "--params", f["nan"]], "gain_pa holds NaN or inf"),
        ([*ro, "--params", f["mode"]], "holds part of a get-up mode but lacks"),
        ([*ro, "--params", f["pickle.npz"]], "it holds a Python pickle"),
        ([*ro, "--params", f["array.npz"]], "it holds a single NumPy array (.npy)"),
        (
            [*ro, "--params", f["open"], "--robot", f["xml"], "--map", f["five"]],
            "6 joints, the mapping 5 outputs",
        ),
        (["simulate", "--out", f["dir.png"]], "is a directory"),
        (["simulate", "--out", f["fifo.png"]], "not a regular file"),
        # Sizes no machine holds: refused from an estimate, before allocating.
        ([*sw, "--seeds", "1000000000"], "needs at least"),
        ([*ro, "--rollouts", "1000000000", "--engine", "cpu"], "needs at least"),
        (
            ["simulate", "--out", f"{out}.png", "--steps", "2147483647"],
            "needs at least",
        ),
        (["gait", "--out", f"{out}.csv", "--dt", "1e-9"], "needs at least"),
        (["gait", "--out", f"{out}.csv", "--cycles", "1000000000"], "needs at least"),
        ([*tr, "--cycles", "1000000000"], "needs at least"),
        ([*tr, "--neurons", "auto", "--max-neurons", "1000000"], "at most 49"),
        ([*tr, "--particles", "100000000", "--stages", "bias:1"], "XLA's plan"),
    ]


def test_every_case_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    files = _files(tmp_path)
    out = str(tmp_path / "out")
    free = host_free_bytes() or 0
    assert free < 1e12, "this machine holds some of the sizes refused here"
    for argv, piece in _cases(files, out):
        code = cli.main(argv)
        captured = capsys.readouterr()
        lines = [line for line in captured.err.splitlines() if line.strip()]
        # XLA's plan is read once it compiles, which takes long enough to be said.
        lines = [line for line in lines if not line.startswith("compiling the")]
        assert code == 2, (argv, code, captured.err)
        assert piece in captured.err, (argv, captured.err)
        assert len(lines) == 1 and "Traceback" not in captured.err, (argv, lines)
        assert "allow_pickle" not in captured.err, argv  # an unsafe hint, never given
        left = os.listdir(out) if os.path.isdir(out) else []
        assert left == [], (argv, left)
        assert not any(os.path.exists(f"{out}.{ext}") for ext in ("png", "csv"))


def test_the_history_of_budgets_no_machine_holds_is_refused_unallocated(capsys):
    stages = "bias:2000000000,neurons:2000000000,coupling:2000000000"
    need = 6e9 * 8 * 7  # rows of 6 float32 RMSEs and a stage, on device and host
    if (host_free_bytes() or 0) > need:
        pytest.skip("this machine holds the history")
    assert cli.main(["train", "--out", "/nonexistent/never", "--stages", stages]) == 2
    assert (
        "a history of 6000000020 iterations needs at least" in capsys.readouterr().err
    )


def test_the_library_refuses_what_the_command_line_does():
    spec = oj.NetworkSpec.biped()
    t = np.arange(400) / 100
    y = np.stack([0.3 * np.sin(2 * np.pi * t + k) for k in range(6)], axis=1)
    config = oj.TrainConfig(num_particles=4, stages=(("bias", 1),))
    key = jax.random.key(0)
    cases = [
        (lambda: oj.train(key, spec, t[::-1], y, config, period=1.0), "increase"),
        (lambda: oj.train(key, spec, 0 * t, y, config, period=1.0), "increase"),
        (
            lambda: oj.train(
                key,
                spec,
                t,
                y,
                config,
                period=1.0,
                hp=oj.PSOHyperparams(c1=float("nan")),
            ),
            "hp.c1",
        ),
        (lambda: oj.train(key, spec, t, 0 * y, config, period=1.0), "constant"),
        (lambda: oj.TrainConfig(num_particles=2.5), "positive integer, got 2.5"),
        (lambda: oj.TrainConfig(sigma=1e-30), "sigma must be in [1e-06, 3.14159]"),
        (lambda: oj.gaits.nao_walk(dt=1e-9), "needs at least"),
    ]
    for call, piece in cases:
        with pytest.raises(ValueError, match=None) as err:
            call()
        assert piece in str(err.value), (piece, err.value)


def test_radians_past_a_leg_joints_range_warn_of_degrees(tmp_path):
    """Degrees peaking at 3, labelled radians: not refused (a robot's joint may turn
    that far) but named."""
    t = np.arange(400) / 100
    y = np.stack([3.0 * np.sin(2 * np.pi * t + k) for k in range(6)], axis=1)
    path = tmp_path / "deg.csv"
    save_trajectory(path, Trajectory(t, y))
    with pytest.warns(TrajectoryWarning, match="if the file holds degrees"):
        load_trajectory(path)


def test_a_link_planted_in_the_output_folder_is_replaced_not_followed(tmp_path, capsys):
    target = tmp_path / "precious.txt"
    target.write_text("keep")
    out = tmp_path / "run"
    out.mkdir()
    os.symlink(target, out / "metrics.json")
    argv = ["train", "--out", str(out), "--quiet", "--particles", "4", "--stages",
            "bias:1", "--estimator", "none"]  # fmt: skip
    assert cli.main(argv) == 0, capsys.readouterr().err
    assert target.read_text() == "keep"
    assert not os.path.islink(out / "metrics.json")
    json.loads((out / "metrics.json").read_text())
    assert [p for p in os.listdir(out) if ".tmp" in p] == []


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    from onn_jax._src.atomic import replacing

    path = tmp_path / "metrics.json"
    path.write_text("old")
    with pytest.raises(OSError, match="disk full"), replacing(path) as tmp:
        with open(tmp, "w") as f:
            f.write("half")
        raise OSError("disk full")
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["metrics.json"]


def test_a_closed_stderr_still_writes_the_outputs(tmp_path):
    """Started with stderr closed, the progress bar's first write once ended the run
    (AttributeError) and no output was written."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "onn_jax.cli", "train", "--out", str(out),
           "--particles", "4", "--stages", "bias:1"]  # fmt: skip
    shell = ["sh", "-c", 'exec "$0" "$@" 2>&-', *cmd]  # started with fd 2 closed
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    done = subprocess.run(shell, env=env, timeout=300, stdout=subprocess.DEVNULL)
    assert done.returncode == 0
    json.loads((out / "metrics.json").read_text())
