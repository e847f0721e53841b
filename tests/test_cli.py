"""The onn-jax command line: --help, and simulate writing a real PNG."""

import subprocess
import sys

import numpy as np
import pytest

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
    stages = (("bias", 20), ("neurons", 300), ("coupling", 20))
    bar = cli.TrainProgress(stages, quiet=False)
    bar.timer.cancel()  # no "compiling" line: the calls below are instant
    bar("bias", 20, 0.1)
    for k in range(1, 8):  # the neurons stage stalls after 140 of its 300
        bar("neurons", 20 + 20 * k, 0.05)
    assert (bar.bar.n, bar.bar.total) == (160, 340)
    bar("coupling", 170, 0.04)  # its unused 160 are passed over, then 10 of 20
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


def test_train_options_are_written_once_from_the_config_fields():
    # Each TrainConfig field with a flag is an option of train with the field's help,
    # default and choices; the parsed options build the same TrainConfig.
    import dataclasses

    from onn_jax._src.cli.commands import train_config
    from onn_jax._src.cli.options import build_parser
    from onn_jax._src.training.config import TrainConfig, config_options

    parser = build_parser()
    train = parser._subparsers._group_actions[0].choices["train"]
    by_dest = {a.dest: a for a in train._actions}
    for flag, field in config_options():
        action = by_dest[field.name]
        assert flag in action.option_strings
        assert action.help.startswith(field.metadata["help"])
        if field.metadata["choices"]:
            assert tuple(action.choices) == field.metadata["choices"]
    args = parser.parse_args(
        ["train", "--particles", "7", "--estimator", "enac", "--target", "0.01"]
    )
    config = train_config(args)
    want = TrainConfig(num_particles=7, estimator="enac", target_rmse=0.01)
    assert config == want
    assert dataclasses.asdict(train_config(parser.parse_args(["train"]))) == (
        dataclasses.asdict(TrainConfig())
    )
    with pytest.raises(SystemExit):  # a field's range is the option's
        parser.parse_args(["train", "--sigma", "0"])
