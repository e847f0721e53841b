"""The onn-jax command line: --help, and simulate writing a real PNG."""

import subprocess
import sys

import numpy as np

from onn_jax._src import cli
from onn_jax.figures import pulse_response


def test_simulate_writes_png(tmp_path):
    out = tmp_path / "sub" / "sim.png"
    assert cli.main(["simulate", "--out", str(out), "--steps", "50"]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_help_lists_simulate():
    result = subprocess.run(
        [sys.executable, "-m", "onn_jax.cli", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "simulate" in result.stdout


def test_bad_arguments_exit_nonzero(capsys):
    assert cli.main(["simulate", "--preset", "nope"]) == 2
    assert cli.main(["simulate", "--steps", "0"]) == 2
    assert cli.main(["--help"]) == 0


def test_fig2_pulse_responses_show_the_papers_phenomena():
    pa, pb, pc = (pulse_response(w) for w in ("pa", "pb", "pc"))
    late = pa.t > 7.0
    assert pa.a.max() > 1.1 and abs(pa.a[-1] - 1) < 1e-4  # amplitude returns
    assert pb.b.max() > 7.0 and abs(pb.b[-1] - 2 * np.pi) < 1e-3  # frequency returns
    # Pa leaves the phase alone: the output rejoins the unperturbed one.
    np.testing.assert_allclose(pa.output[late], pa.unperturbed[late], atol=1e-3)
    # Pc moves the phase for good: +1 then -0.5 rad.
    np.testing.assert_allclose(pc.c[-1] - (2.0 + 2 * np.pi * pc.t[-1]), 0.5, atol=1e-4)
    assert np.abs(pc.output[late] - pc.unperturbed[late]).max() > 0.3


def test_the_progress_bar_keeps_its_total_and_ends_at_100_percent(capsys):
    stages = (("bias", 20), ("neurons", 300), ("d", 20))
    bar = cli.TrainProgress(stages, quiet=False)
    bar.timer.cancel()  # no "compiling" line: the calls below are instant
    bar("bias", 20, 0.1)
    for k in range(1, 8):  # the neurons stage stalls after 140 of its 300
        bar("neurons", 20 + 20 * k, 0.05)
    assert (bar.bar.n, bar.bar.total) == (160, 340)
    bar("d", 170, 0.04)  # its unused 160 are passed over, then 10 of d's 20
    assert (bar.bar.n, bar.bar.total) == (330, 340)
    assert "170 iterations" in str(bar.bar.postfix)
    bar.close(finished=True)  # d met the target: done
    last = capsys.readouterr().err.replace("\r", "\n").splitlines()[-1]
    assert "100%" in last and "340/340" in last


def test_an_interrupted_progress_bar_stays_where_it_was(capsys):
    bar = cli.TrainProgress((("bias", 20), ("neurons", 300)), quiet=False)
    bar.timer.cancel()
    bar("bias", 20, 0.1)
    bar("neurons", 50, 0.05)
    bar.close()
    last = capsys.readouterr().err.replace("\r", "\n").splitlines()[-1]
    assert "50/320" in last
