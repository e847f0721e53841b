"""Every notebook in notebooks/ runs top to bottom at small size, outputs stripped."""

import glob
import os

import numpy as np
import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOKS = sorted(glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))


def test_there_are_six_notebooks():
    names = [os.path.basename(p) for p in NOTEBOOKS]
    assert names == [
        "01_o_neuron.ipynb",
        "02_train_walking.ipynb",
        "03_compare_methods.ipynb",
        "04_mjx_walking.ipynb",
        "05_swarm_sweeps.ipynb",
        "06_control_suite_walker.ipynb",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_notebook_is_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None, path


# Code that draws: a cell holding any of these must be tagged "figure".
DRAWS = ("plt.", "plot_", "Image(", "imshow", "render_frames")


def _can_render() -> bool:
    import onn_jax.sim  # noqa: F401  (picks MuJoCo's GL backend)
    from onn_jax.sim import RenderUnavailable, biped_model, render_frames

    model = biped_model()
    try:
        render_frames(model, np.zeros((1, model.nq)), width=32, height=32)
    except RenderUnavailable:
        return False
    return True


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_notebook_runs_at_small_size_and_draws_its_figures(path, monkeypatch):
    """Every cell runs, and every cell tagged "figure" shows an image inline (a
    library that switched matplotlib's backend would leave them empty)."""
    monkeypatch.setenv("ONN_JAX_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's own: inline
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    if any("recorded_walk" in c.source for c in code):
        pytest.importorskip("gaitkit", reason="the recorded walk needs gaitkit")
    for cell in code:
        if any(d in cell.source for d in DRAWS):
            assert "figure" in cell.metadata.get("tags", []), cell.source[:200]
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": ROOT}}
    )
    client.execute()  # raises CellExecutionError, naming the cell, if one fails
    errors = [o for c in code for o in c.outputs if o.get("output_type") == "error"]
    assert not errors
    for cell in code:
        if "figure" not in cell.metadata.get("tags", []):
            continue
        images = [o for o in cell.outputs if "image/png" in o.get("data", {})]
        text = "".join(o.get("text", "") for o in cell.outputs)
        if not images and "no offscreen rendering here" in text:
            assert not _can_render(), "the frames cell did not render, but GL works"
            continue
        assert images, f"no image from the cell: {cell.source[:200]}"
