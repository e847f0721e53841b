"""Every file the ``onn-jax`` commands write, in one place: the locked output
directory and each command's files, each written whole (:mod:`onn_jax._src.atomic`:
strict JSON, no NaN)."""

from __future__ import annotations

import contextlib
import os

from onn_jax._src.atomic import replacing, write_json, write_text


@contextlib.contextmanager
def output_directory(path: str):
    """Create ``path`` and hold a lock on it for the run: a second run on the same
    directory is refused while the first holds it. The lock file is removed when the
    run ends (and the lock with the process, however it ends)."""
    if not path:
        raise ValueError("--out is empty; give a directory")
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"--out {path} is a file, not a directory")
    os.makedirs(path, exist_ok=True)
    lock = os.path.join(path, ".onn-jax.lock")
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise ValueError(
                    f"--out {path} is in use by another onn-jax run; wait for it or "
                    "give another --out"
                ) from None
        yield path
    finally:
        # Removed while still held, so no other run can have locked this file.
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


def parent_directory(path: str) -> None:
    """Create the folder a file is to be written in."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)


def write_training(out: str, spec, result, t, y, metrics: dict, names) -> None:
    """``train``'s files: metrics.json, params.npz, history.csv (the per-joint best
    RMSE after every iteration), fit.png and learning_curve.png."""
    import numpy as np

    from onn_jax._src.figures import plot_fit, plot_learning_curve
    from onn_jax._src.fitness import overall_rmse
    from onn_jax._src.network import closed_form

    write_json(os.path.join(out, "metrics.json"), metrics)
    with replacing(os.path.join(out, "params.npz")) as tmp:
        np.savez(tmp, **{k: np.asarray(v) for k, v in result.params._asdict().items()})
    lines = [",".join(["iteration", "stage", "rmse", *names])]
    for k, row in enumerate(result.history):
        total_k = float(overall_rmse(row))
        cells = [str(k + 1), result.history_stage[k], f"{total_k:.6g}"]
        lines.append(",".join(cells + [f"{x:.6g}" for x in row]))
    write_text(os.path.join(out, "history.csv"), "\n".join(lines) + "\n")
    yard = metrics["yardstick_rmse_rad"]
    plot_fit(
        t, y, np.asarray(closed_form(spec, result.params, t)), names,
        os.path.join(out, "fit.png"),
        title=f"NG-PSO fit, RMSE {result.rmse:.4f} rad (yardstick {yard:.4f})",
    )  # fmt: skip
    plot_learning_curve(
        result.history, result.history_stage, names,
        os.path.join(out, "learning_curve.png"),
    )  # fmt: skip


def write_controller(path: str, params, gains, info: dict) -> None:
    """A walking controller (``path``, .npz) and what made it (beside, .json)."""
    from onn_jax._src.sim.controller import save_controller

    save_controller(path, params, gains)
    write_json(os.path.splitext(path)[0] + ".json", info)


def write_frames(out: str, model, frames, times, gif: bool, strip: bool) -> list[str]:
    """Rendered frames as frames.png (a strip) and walk.gif; the paths written."""
    from onn_jax._src.sim.render import save_gif, save_strip

    written = []
    if strip:
        written.append(os.path.join(out, "frames.png"))
        save_strip(written[-1], frames, times=times)
    if gif:
        written.append(os.path.join(out, "walk.gif"))
        save_gif(written[-1], frames, fps=25.0)
    return written


def write_sweep(out: str, meta: dict, runs: list[dict]) -> None:
    """sweep.json (``meta`` and every run) and sweep.csv (one row a run)."""
    write_json(os.path.join(out, "sweep.json"), {**meta, "runs": runs})
    lines = ["seed,inertia,c1,c2,c3,rmse,iterations_to_target"]
    for r in runs:
        reached = r["iterations_to_target"]
        reached = "" if reached is None else reached
        lines.append(
            f"{r['seed']},{r['inertia']:g},{r['c1']:g},{r['c2']:g},"
            f"{r['c3']:g},{r['rmse']:.6g},{reached}"
        )
    write_text(os.path.join(out, "sweep.csv"), "\n".join(lines) + "\n")
