"""Checkpoints of the stage loop: one ``.npz`` a run, written atomically.

A checkpoint holds the :class:`training.loop.Loop` (swarms, key, counters,
history) and the wall time so far, and the run's fingerprint: a hash of the spec, the
config, the hyperparameters, the data, the box and the key, so that a resume under
other settings or another seed is refused. Nothing in it is unpickled.

It also holds a digest of its own contents (SHA-256 of every array's name, dtype,
shape and bytes), so a checkpoint changed after it was written is refused, and on
resume every field is checked against the run it would continue: each array's shape
and dtype against the fresh loop's, the counters against the stages' budgets.
"""

from __future__ import annotations

import hashlib
import os
import zipfile

import jax
import jax.numpy as jnp
import numpy as np

from onn_jax._src.atomic import not_npz, replacing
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


def _digest(arrays: dict) -> str:
    """SHA-256 of every array's name, dtype, shape and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        digest.update(a.tobytes())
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
    arrays.update(
        key=np.asarray(jax.random.key_data(loop.key)),
        counters=np.array(counters, np.int64),
        best_seen=np.asarray(loop.best_seen),
        history=np.asarray(loop.history),
        history_stage=np.asarray(loop.history_stage),
        elapsed=np.float64(elapsed),
        fingerprint=np.array(fingerprint),
    )
    with replacing(path) as tmp:
        np.savez(tmp, **arrays, digest=np.array(_digest(arrays)))


def load_checkpoint(
    path: str, fingerprint: str | None = None, like: Loop | None = None, budgets=None
) -> tuple[Loop, float]:
    """Read a checkpoint written by :func:`save_checkpoint`: the loop and the wall
    time it had run (s).

    Raises :class:`CheckpointError` if it is unreadable (truncated, empty, not a
    checkpoint), changed since it was written (its digest), or, given
    ``fingerprint``, belongs to another run (other spec, config, hyperparameters,
    data or key); given ``like`` (the fresh loop's shapes and dtypes, e.g. from
    ``jax.eval_shape``) and the stages' ``budgets``, if any field does not fit the
    run. Nothing in it is unpickled.
    """
    if os.path.exists(path) and not_npz(path, CheckpointError) is not None:
        raise CheckpointError(
            f"checkpoint {path} is unreadable (not an .npz archive); remove it to "
            "start afresh"
        )
    try:
        with open(path, "rb") as handle, np.load(handle, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as err:
        if isinstance(err, (FileNotFoundError, IsADirectoryError, PermissionError)):
            raise
        raise CheckpointError(
            f"checkpoint {path} is unreadable (truncated, empty or not a checkpoint: "
            f"{type(err).__name__}); remove it to start afresh"
        ) from None
    stored = arrays.pop("digest", None)
    if stored is None or "fingerprint" not in arrays:
        raise CheckpointError(
            f"checkpoint {path} is not one of onn-jax's (no digest or fingerprint); "
            "remove it to start afresh"
        )
    if str(stored) != _digest(arrays):
        raise CheckpointError(
            f"checkpoint {path} was changed after it was written (its contents do "
            "not match its digest); remove it to start afresh"
        )
    if fingerprint is not None and str(arrays["fingerprint"]) != fingerprint:
        raise CheckpointError(
            f"checkpoint {path} belongs to another run (the spec, config, "
            "hyperparameters, data or key differ): remove it to start afresh"
        )
    try:
        loop, elapsed = _loop(arrays)
    except (KeyError, ValueError, TypeError) as err:
        raise CheckpointError(
            f"checkpoint {path} lacks or mangles a field ({err}); remove it to start "
            "afresh"
        ) from None
    if like is not None:
        _check_fields(path, loop, elapsed, like, budgets)
    return loop, elapsed


def _loop(arrays: dict) -> tuple[Loop, float]:
    def array(name, dtype=None):
        a = arrays[name]
        if dtype is None and jax.dtypes.canonicalize_dtype(a.dtype) != a.dtype:
            raise ValueError(f"{name} is {a.dtype}, which JAX would cast")
        return jnp.asarray(a, dtype)

    states = SwarmState(**{k: array(f"state_{k}") for k in SwarmState._fields})
    counters = arrays["counters"]
    if counters.shape != (4,) or counters.dtype != np.int64:
        raise ValueError(f"counters of shape {counters.shape}, {counters.dtype}")
    stage, done, iterations, since = (jnp.asarray(x, jnp.int32) for x in counters)
    loop = Loop(
        states,
        jax.random.wrap_key_data(array("key")),
        stage,
        done,
        iterations,
        array("best_seen"),
        since,
        array("history"),
        array("history_stage", jnp.int32),
    )
    return loop, float(arrays["elapsed"])


def _check_fields(path, loop: Loop, elapsed: float, like: Loop, budgets) -> None:
    """Every array of ``loop`` shaped and typed as ``like``'s, the counters within
    the stages' ``budgets`` (iterations a stage), the elapsed time finite and >= 0."""

    def bad(what):
        raise CheckpointError(
            f"checkpoint {path} does not fit this run: {what}; remove it to start "
            "afresh"
        )

    names = [
        jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_leaves_with_path(like)
    ]
    for name, got, want in zip(
        names, jax.tree.leaves(loop), jax.tree.leaves(like), strict=True
    ):
        if got.shape != want.shape or got.dtype != want.dtype:
            bad(f"{name} is {got.dtype}{list(got.shape)}, not {want.dtype}"
                f"{list(want.shape)}")  # fmt: skip
    budgets = [int(b) for b in budgets]
    stage, done, its, since = (
        int(x) for x in (loop.stage, loop.done, loop.iterations, loop.since)
    )
    if not 0 <= stage <= len(budgets):
        bad(f"stage {stage} is not in 0..{len(budgets)}")
    if stage < len(budgets) and not 0 <= done <= budgets[stage]:
        bad(f"{done} iterations done of stage {stage}'s {budgets[stage]}")
    if not 0 <= its <= sum(budgets):
        bad(f"{its} iterations run, not in 0..{sum(budgets)}")
    if not 0 <= since <= its:
        bad(f"{since} iterations since the last improvement of {its} run")
    if not (np.isfinite(elapsed) and elapsed >= 0):
        bad(f"elapsed time {elapsed}")
