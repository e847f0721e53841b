"""Checkpoints of the stage loop: one ``.npz`` a run, written atomically.

A checkpoint holds the :class:`training.loop.Loop` (swarms, key, counters,
history) and the wall time so far, and the run's fingerprint: a hash of the spec, the
config, the hyperparameters, the data, the box and the key, so that a resume under
other settings or another seed is refused. Nothing in it is unpickled.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile

import jax
import jax.numpy as jnp
import numpy as np

from onn_jax._src.interrupts import sigint_after
from onn_jax._src.pso import SwarmState
from onn_jax._src.training.loop import Loop


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed: unreadable, or another run's."""


def fingerprint(spec, config, hp, t, y, bounds, key) -> str:
    """What a checkpoint must match to be resumed: the settings, the data, the box
    and the run's key (so a resume under another seed is refused)."""
    digest = hashlib.sha256()
    digest.update(repr((spec, config, tuple(float(x) for x in hp))).encode())
    for array in (t, y, *bounds, jax.random.key_data(key)):
        digest.update(np.ascontiguousarray(np.asarray(array)).tobytes())
    return digest.hexdigest()


def save_checkpoint(path: str, loop: Loop, fingerprint: str, elapsed: float):
    """Write the stage loop's state to ``path`` atomically: a temporary file of its
    own beside it (two writers never share one), then a rename. ``elapsed`` is the
    run's wall time so far (s). A Ctrl-C during the write is delivered after it."""
    with sigint_after():
        _write(path, loop, fingerprint, elapsed)


def _write(path: str, loop: Loop, fingerprint: str, elapsed: float):
    arrays = {f"state_{k}": np.asarray(v) for k, v in loop.states._asdict().items()}
    counters = tuple(
        int(x) for x in (loop.stage, loop.done, loop.iterations, loop.since)
    )
    folder, name = os.path.split(os.path.abspath(path))
    with tempfile.NamedTemporaryFile(
        "wb", dir=folder, prefix=f".{name}.", suffix=".tmp", delete=False
    ) as f:
        try:
            np.savez(
                f,
                **arrays,
                key=np.asarray(jax.random.key_data(loop.key)),
                counters=np.array(counters, np.int64),
                best_seen=np.asarray(loop.best_seen),
                history=np.asarray(loop.history),
                history_stage=np.asarray(loop.history_stage),
                elapsed=np.float64(elapsed),
                fingerprint=np.array(fingerprint),
            )
        except BaseException:
            os.unlink(f.name)
            raise
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(f.name, 0o666 & ~umask)  # as open() would make it, not private
    os.replace(f.name, path)


def load_checkpoint(path: str, fingerprint: str | None = None) -> tuple[Loop, float]:
    """Read a checkpoint written by :func:`save_checkpoint`: the loop and the wall
    time it had run (s).

    Raises :class:`CheckpointError` if it is unreadable (truncated, empty, not a
    checkpoint) or, given ``fingerprint``, belongs to another run (other spec,
    config, hyperparameters, data or key). Nothing in it is unpickled.
    """
    try:
        with open(path, "rb") as handle, np.load(handle, allow_pickle=False) as data:
            found = str(data["fingerprint"])
            states = SwarmState(
                **{k: jnp.asarray(data[f"state_{k}"]) for k in SwarmState._fields}
            )
            stage, done, iterations, since = (
                jnp.asarray(x, jnp.int32) for x in data["counters"]
            )
            loop = Loop(
                states,
                jax.random.wrap_key_data(jnp.asarray(data["key"])),
                stage,
                done,
                iterations,
                jnp.asarray(data["best_seen"]),
                since,
                jnp.asarray(data["history"]),
                jnp.asarray(data["history_stage"], jnp.int32),
            )
            elapsed = float(data["elapsed"])
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as err:
        if isinstance(err, (FileNotFoundError, IsADirectoryError, PermissionError)):
            raise
        raise CheckpointError(
            f"checkpoint {path} is unreadable (truncated, empty or not a checkpoint: "
            f"{type(err).__name__}); remove it to start afresh"
        ) from None
    if fingerprint is not None and found != fingerprint:
        raise CheckpointError(
            f"checkpoint {path} belongs to another run (the spec, config, "
            "hyperparameters, data or key differ): remove it to start afresh"
        )
    return loop, elapsed
