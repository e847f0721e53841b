"""The Table II harness on a tiny suite: all criteria present, reproducible by seed."""

import dataclasses
import json
import os

import jax
import numpy as np
import pytest

from onn_jax import cli
from onn_jax._src.experiments.compare import METHODS, CompareConfig, LearnerRun, compare
from onn_jax.experiments import criteria, summary
from onn_jax.gaits import pattern_suite

# One worker runs the whole module, so its module fixture is computed once.
pytestmark = pytest.mark.xdist_group("compare")

TINY = CompareConfig(
    seeds=2,
    online_epochs=12,
    steps_per_period=100,
    swarm_epochs=12,
    bias_epochs=2,
    num_particles=8,
    samples_per_period=32,
    test_cycles=2,
)


@pytest.fixture(scope="module")
def patterns():
    return pattern_suite(3, walking_settings=(), num_random=3)


@pytest.fixture(scope="module")
def result(patterns):
    return compare(jax.random.key(0), patterns, TINY)


def test_every_method_reports_curves_and_test_errors(result, patterns):
    assert set(result.runs) == set(METHODS)
    for method, runs in result.runs.items():
        assert len(runs) == TINY.seeds
        for run in runs:
            epochs = TINY.online_epochs if method in ("pcpg", "cds_ods") else 12
            assert run.curve.shape == (len(patterns), epochs), method
            assert run.test_error.shape == (len(patterns),)
            assert np.all(np.isfinite(run.curve)) and np.all(run.test_error >= 0)
    # A swarm's curve is its global best: it never gets worse.
    assert np.all(np.diff(result.runs["onn_ngpso"][0].curve, axis=1) <= 1e-6)


def test_same_seed_same_table(result, patterns):
    again = compare(jax.random.key(0), patterns, TINY)
    for method in METHODS:
        for a, b in zip(result.runs[method], again.runs[method], strict=True):
            np.testing.assert_array_equal(a.curve, b.curve, err_msg=method)
            np.testing.assert_array_equal(a.test_error, b.test_error)
    pcpg_only = dataclasses.replace(TINY, methods=("pcpg",))
    other = compare(jax.random.key(1), patterns, pcpg_only)
    assert not np.array_equal(other.runs["pcpg"][0].curve, result.runs["pcpg"][0].curve)


def test_criteria_by_hand():
    run = LearnerRun(
        curve=np.array([[1.0, 0.5, 0.05, 0.04], [1.0, 0.9, 0.8, 0.7]]),
        test_error=np.array([0.05, 0.6]),
        wall_time=1.0,
    )
    c = criteria(run, amplitude=np.array([1.0, 1.0]), rel_threshold=0.1)
    assert c["convergence_rate"] == 0.5
    assert c["convergence_time"] == 3.0  # the first epoch at or below 0.1
    assert c["training_error"] == pytest.approx(np.mean(run.curve))
    assert c["testing_error"] == pytest.approx(0.325)
    assert c["test_pass_rate"] == 0.5


def test_summary_has_every_criterion_with_error_bars(result):
    rows = summary(result)
    for row in rows.values():
        for name in ("convergence_rate", "training_error", "testing_error"):
            assert row[name]["mean"] is not None
            assert len(row[name]["per_seed"]) == TINY.seeds
            assert row[name]["std"] >= 0


def test_compare_cli_writes_the_table(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = [
        "compare",
        "--quick",
        "--methods",
        "pcpg",
        "cds_ods",
        "--seeds",
        "1",
        "--online-epochs",
        "5",
        "--out",
        str(out),
        "--quiet",
    ]
    assert cli.main(argv) == 0
    for name in ("table.md", "table.json", "per_pattern.csv", "curves.png"):
        assert os.path.getsize(out / name) > 0
    table = json.loads((out / "table.json").read_text())
    assert table["command"] == "onn-jax " + " ".join(argv)
    assert set(table["results"]) == {"pcpg", "cds_ods"}
    assert "Table II" in (out / "table.md").read_text()
    rows = (out / "per_pattern.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 2 * table["num_patterns"]
    assert cli.main(["compare", "--methods", "nope", "--out", str(out)]) == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err


def test_harmonic_reach_marks_patterns_beyond_three_harmonics():
    from onn_jax._src.experiments.compare import pattern_batch
    from onn_jax.experiments import harmonic_reach
    from onn_jax.gaits import Pattern

    t = np.arange(0, 2.0, 0.01)
    w = 2 * np.pi
    three = Pattern("three", "random", t, np.sin(w * t) + 0.5 * np.sin(3 * w * t), 1.0)
    four = Pattern("four", "random", t, np.sin(w * t) + 0.8 * np.sin(4 * w * t), 1.0)
    batch = pattern_batch([three, four])
    np.testing.assert_array_equal(harmonic_reach(batch, 3, 0.1), [True, False])
    np.testing.assert_array_equal(harmonic_reach(batch, 4, 0.1), [True, True])


def test_each_row_states_its_parameters_and_the_auto_row_its_size(result, patterns):
    """Parameters a pattern: 3 N + 1 for the ONNs and evosax (w, v1, v2 a neuron and
    the bias), 3 N for PCPG, 2 N + 1 + kernels for CDS-ODS; the auto-sized network
    has as many neurons as the patterns' harmonics need (the suite's random patterns
    have up to 4)."""
    from onn_jax._src.experiments.compare import pattern_batch, sized_neurons

    rows = summary(result)
    n = TINY.num_oscillators
    assert rows["onn_ngpso"]["parameters"] == rows["evosax_pso"]["parameters"]
    assert rows["onn_ngpso"]["parameters"] == 3 * n + 1
    assert rows["pcpg"]["parameters"] == 3 * n
    assert rows["cds_ods"]["parameters"] == 2 * n + 1 + TINY.cds_ods.num_kernels
    auto = sized_neurons(pattern_batch(patterns), TINY)
    assert 1 <= auto <= 4
    assert rows["onn_ngpso_auto"]["parameters"] == 3 * auto + 1
