"""`onn-jax` against bad input, faults and misuse: one line, a non-zero exit, no
traceback, and nothing silently accepted. Every case fails before any compile."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from onn_jax._src import cli


@pytest.fixture(autouse=True)
def live_sigint():
    """SIGINT as an interactive shell leaves it (Python's KeyboardInterrupt), also
    where the suite itself runs as a background job, which starts with SIGINT
    ignored: these tests send it, and a child process inherits an ignored signal."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def _csv(path, text):
    path.write_text(text)
    return str(path)


def _cases(tmp):
    """``(argv, exit code, a piece of the message)``; ``tmp`` holds the files."""
    header = "time," + ",".join(
        ["left_hip_pitch", "left_knee_pitch", "left_ankle_pitch"]
        + ["right_hip_pitch", "right_knee_pitch", "right_ankle_pitch"]
    )
    t = np.arange(0, 2.0, 0.01)
    rows = "\n".join(
        ",".join(
            f"{x:.6f}" for x in [tk, *(30 * np.sin(6.28 * tk + j) for j in range(6))]
        )
        for tk in t
    )
    degrees_as_rad = _csv(tmp / "deg.csv", f"# units=rad\n{header}\n{rows}\n")
    sines = _csv(tmp / "sines.csv", f"# units=deg\n{header}\n{rows}\n")  # 2 cycles
    header_only = _csv(tmp / "header.csv", f"# units=rad\n{header}\n")
    one_row = _csv(tmp / "one.csv", f"# units=rad\n{header}\n0,0,0,0,0,0,0\n")
    no_time = ",".join(header.split(",")[1:])
    fast = _csv(
        tmp / "fast.csv", f"# units=rad sample_rate=fast\n{no_time}\n0,0,0,0,0,0\n"
    )
    np.savez(tmp / "keys.npz", values=np.zeros((10, 6)))
    batch = {k: np.zeros((4, 6, 3)) for k in ("w", "v1", "v2")}
    np.savez(tmp / "batch.npz", bias=np.zeros((4, 6)), d=np.zeros((4, 3)), **batch)
    (tmp / "afile").write_text("")
    out = str(tmp / "out")
    for name, data in (("trunc", None), ("empty", b""), ("noise", os.urandom(500))):
        d = tmp / f"ck_{name}"
        d.mkdir()
        if data is None:  # a real archive cut in half
            np.savez(d / "full.npz", a=np.zeros(1000))
            data = (d / "full.npz").read_bytes()[:300]
        (d / "checkpoint.npz").write_bytes(data)
    train = ["train", "--out", out]
    return [
        (
            ["train", "--trajectory", str(tmp / "nope.csv"), "--out", out],
            2,
            "no such file",
        ),
        (["train", "--trajectory", str(tmp), "--out", out], 2, "is a directory"),
        (
            ["train", "--trajectory", str(tmp / "keys.npz"), "--out", out],
            2,
            "lacks the arrays",
        ),
        (
            ["train", "--trajectory", degrees_as_rad, "--out", out],
            2,
            "likely holds degrees",
        ),
        (["train", "--trajectory", header_only, "--out", out], 2, "holds 0 samples"),
        (["train", "--trajectory", one_row, "--out", out], 2, "holds 1 sample"),
        (
            ["train", "--trajectory", fast, "--out", out],
            2,
            "sample_rate must be a number",
        ),
        (["train", "--out", str(tmp / "afile")], 2, "is a file, not a directory"),
        ([*train, "--seed", str(10**30)], 2, "--seed: must be <="),
        ([*train, "--seed", "-1"], 2, "--seed: must be >= 0"),
        ([*train, "--c3", "nan"], 2, "--c3: must be finite"),
        ([*train, "--target", "nan"], 2, "--target: must be finite"),
        ([*train, "--target", "-1"], 2, "--target: must be >= 0"),
        ([*train, "--checkpoint-every", "-5"], 2, "--checkpoint-every: must be >= 0"),
        ([*train, "--particles", "0"], 2, "--particles: must be >= 1"),
        ([*train, "--sigma", "fast"], 2, "--sigma: expected a number"),
        ([*train, "--stages", "neurons"], 2, "--stages: items are NAME:ITERATIONS"),
        ([*train, "--fisher-samples", "5"], 2, "fisher_samples = 5 needs"),
        ([*train, "--estimator", "sgd"], 2, "invalid choice: 'sgd'"),
        ([*train, "--neurons", "0"], 2, "--neurons: must be >= 1"),
        ([*train, "--neurons", "many"], 2, "--neurons: expected an integer"),
        ([*train, "--fit-tolerance", "0"], 2, "--fit-tolerance: must be > 0"),
        ([*train, "--init", "lsq"], 2, "invalid choice: 'lsq'"),
        (
            [*train, "--trajectory", sines, "--whole-cycles"],
            2,
            "training needs two; average the cycles instead (ensemble, --ensemble)",
        ),
        (["rollout", "--params", str(tmp), "--out", out], 2, "is a directory"),
        (
            ["rollout", "--params", degrees_as_rad, "--out", out],
            2,
            "not an .npz controller",
        ),
        (
            ["rollout", "--params", str(tmp / "batch.npz"), "--out", out],
            2,
            "index a batch",
        ),
        (["rollout", "--seconds", "-1"], 2, "--seconds: must be > 0"),
        (["rollout", "--rollouts", "0"], 2, "--rollouts: must be >= 1"),
        (["sweep", "--c1", "nan", "--out", out], 2, "--c1: must be finite"),
        (["sweep", "--seed", str(cli.MAX_SEED), "--out", out], 2, "--seed + --seeds"),
        (["compare", "--methods", "nope"], 2, "invalid choice: 'nope'"),
        (["gait", "--out", str(tmp / "g.txt")], 2, "must end in .csv or .npz"),
        (["simulate", "--steps", "0"], 2, "--steps: must be >= 1"),
        *(
            (["train", "--out", str(tmp / f"ck_{n}"), "--resume"], 2, "is unreadable")
            for n in ("trunc", "empty", "noise")
        ),
    ]


def test_bad_input_gives_one_line_and_a_nonzero_exit(tmp_path, capsys):
    for argv, code, piece in _cases(tmp_path):
        got = cli.main(argv)
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if line.strip()]
        assert got == code, (argv, got, err)
        assert piece in err, (argv, err)
        assert "Traceback" not in err and len(lines) == 1, (argv, err)
        assert "resume=False" not in err


def test_a_second_run_on_the_same_output_directory_is_refused(tmp_path, capsys):
    out = str(tmp_path / "busy")
    with cli.output_directory(out):
        assert cli.main(["train", "--out", out]) == 2
    assert "in use by another onn-jax run" in capsys.readouterr().err
    with cli.output_directory(out):  # released when the first run ends
        pass


def test_every_option_has_help_and_shows_its_default():
    parser = cli.build_parser()
    commands = parser._subparsers._group_actions[0].choices
    assert set(commands) == {
        "simulate",
        "gait",
        "train",
        "rollout",
        "sweep",
        "compare",
        "control",
        "evaluate",
    }
    for name, sub in commands.items():
        text = sub.format_help()
        for action in sub._actions:
            if action.dest == "help":
                continue
            assert action.help, (name, action.dest)
            if action.default not in (None, False) and action.dest != "argv":
                shown = str(action.default)
                if action.type is cli.stage_list:
                    shown = "bias:"
                assert f"(default: {shown}" in " ".join(text.split()), (
                    name,
                    action.dest,
                )
    methods = next(a for a in commands["compare"]._actions if a.dest == "methods")
    assert "onn_ngpso" in methods.help and "cds_ods" in methods.help


def _interrupted_train(
    out, wait_for: str, stages: str, signum=signal.SIGINT
) -> tuple[int, str]:
    """``onn-jax train`` in a subprocess, sent ``signum`` once its stderr says
    ``wait_for``: ``(exit status, what it wrote after the signal)``."""
    argv = [sys.executable, "-m", "onn_jax.cli", "train", "--out", str(out),
            "--particles", "4", "--stages", stages, "--checkpoint-every", "5",
            "--patience", "1000000"]  # fmt: skip
    # No compilation cache: the chunk's compile must really happen.
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env["ONN_JAX_CACHE"] = "0"
    with subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, env=env) as proc:
        seen = ""
        while wait_for not in seen:
            line = proc.stderr.readline()
            assert line, seen
            seen += line
        proc.send_signal(signum)
        rest = proc.stderr.read()
        return proc.wait(timeout=120), rest


@pytest.mark.slow
def test_ctrl_c_during_the_compile_or_the_run_exits_130(tmp_path):
    """SIGINT while XLA compiles the training step (the command says so a second
    after the start; the compile takes several): exit 130 and one line, not a crash
    of the interpreter's teardown under XLA's threads. SIGINT during the
    iterations: the state is saved and the exit is 130."""
    code, rest = _interrupted_train(
        tmp_path / "compile", "compiling the training step", "bias:5,neurons:40"
    )
    assert code == 130 and "Traceback" not in rest, rest
    # Nothing ran yet, unless a fast machine finished the compile within the signal's
    # flight: either way the command says which in one line.
    assert "nothing to resume" in rest or "state saved" in rest, rest
    # 100000 iterations with no stop on a plateau (--patience): minutes, so the
    # signal comes in the middle of them. (With the default patience the stage ended
    # after 145 iterations, a third of a second, and a signal that landed in JAX's
    # garbage-collector callback was dropped by Python: the command now remembers
    # it and stops at the next chunk.)
    out = tmp_path / "run"
    code, rest = _interrupted_train(
        out, "compiled and ran the first chunk", "bias:5,neurons:100000"
    )
    assert code == 130 and "Traceback" not in rest, rest
    assert "state saved" in rest, rest
    assert (out / "checkpoint.npz").stat().st_size > 0


@pytest.mark.slow
def test_sigterm_saves_the_run_and_exits_143(tmp_path):
    out = tmp_path / "run"
    code, rest = _interrupted_train(
        out, "compiled and ran the first chunk", "bias:5,neurons:100000",
        signal.SIGTERM,
    )  # fmt: skip
    assert code == 143 and "Traceback" not in rest, rest
    assert "terminated: state saved" in rest, rest
    assert (out / "checkpoint.npz").stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("delay", (0.2, 0.6, 1.5))
def test_ctrl_c_while_python_imports_is_one_line_and_130(tmp_path, delay):
    """In the first seconds the interpreter imports the command, then JAX: once a
    bare KeyboardInterrupt or an ImportError's traceback, or a signal lost in JAX's
    garbage-collector callback and the run finishing."""
    argv = [sys.executable, "-m", "onn_jax.cli", "train", "--out", str(tmp_path),
            "--particles", "4", "--stages", "bias:5,neurons:100000",
            "--patience", "1000000"]  # fmt: skip
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    with subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, env=env) as proc:
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        err = proc.stderr.read()
        code = proc.wait(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 130 and "Traceback" not in err, (code, err)
    # Progress lines may come first (the compile); the interruption is said once.
    assert "interrupted" in lines[-1], lines
    assert sum("interrupted" in line for line in lines) == 1, lines


@pytest.mark.parametrize("code", (0, 130))
def test_an_interrupt_is_said_once(code, monkeypatch, capsys):
    """A command that caught a Ctrl-C and said so (train saves its state and returns
    130) gets no second line from ``main``; one that finished although a Ctrl-C came
    (Python dropped it) is reported as interrupted, 130."""
    from onn_jax._src.cli import commands, console

    def gait(args):
        console.INTERRUPTED.set()
        if code:
            print("interrupted: state saved", file=sys.stderr)
        return code

    monkeypatch.setattr(commands, "gait", gait)
    try:
        assert cli.main(["gait", "--out", "unused"]) == 130
    finally:  # the flag outlives main; a later TrainProgress in this worker reads it
        console.INTERRUPTED.clear()
    err = capsys.readouterr().err
    assert err.count("interrupted") == 1, err


def test_a_ctrl_c_that_python_dropped_stops_training_at_the_next_chunk():
    from onn_jax._src.cli import console

    progress = console.TrainProgress([("bias", 5)], quiet=True)
    before = signal.getsignal(signal.SIGINT)
    with console.interrupts():
        try:  # the signal's KeyboardInterrupt, caught and dropped as a gc callback's
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
        except KeyboardInterrupt:
            pass
        with pytest.raises(KeyboardInterrupt):
            progress("bias", 5, 0.1)
    progress.close()
    assert signal.getsignal(signal.SIGINT) is before


class _DropsAnError:
    """An object whose finaliser raises: Python drops that error as unraisable, as it
    does one raised in JAX's garbage-collector callback."""

    def __init__(self, error):
        self.error = error

    def __del__(self):
        raise self.error


def test_a_dropped_ctrl_c_is_not_reported_and_other_dropped_errors_still_are(
    monkeypatch,
):
    """Python's report of a dropped exception is a traceback on stderr: for a Ctrl-C
    that the command remembers there is none; any other still goes to the hook."""
    from onn_jax._src.cli import console

    seen = []

    def report(info):
        seen.append(type(info.exc_value))

    monkeypatch.setattr(sys, "unraisablehook", report)
    with console.interrupts():
        _DropsAnError(KeyboardInterrupt())
        _DropsAnError(ValueError("a real bug"))
    assert seen == [ValueError]
    assert sys.unraisablehook is report


def test_an_ignored_signal_stays_ignored_inside_and_after_a_handler_block():
    """A background job's SIGINT (or one nohup ignores) is the caller's choice:
    a command's handler block neither takes it over nor leaves its own behind."""
    from onn_jax._src.interrupts import STOPS, sigint_handler

    before = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with sigint_handler(lambda *_: None, STOPS):
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, before)
