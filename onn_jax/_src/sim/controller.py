"""Controllers on disk (ONN parameters, feedback gains and, for a robot's own network,
its spec), and the biped's committed walking controller.

``data/walker.npz`` holds the result of ``onn-jax train --fitness mjx`` (command and
measures in ``data/walker.json``): imitation of :func:`walking_gait` by NG-PSO, then
PSO on the walking score in simulation.
"""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile

import jax.numpy as jnp
import numpy as np

from onn_jax._src.atomic import not_npz, replacing, write_text
from onn_jax._src.gaits.walk import nao_walk
from onn_jax._src.network import NetworkSpec, ONNParams
from onn_jax._src.sim.inputs import MODE_FIELDS, FeedbackGains, check_mode

_DATA = os.path.join(os.path.dirname(__file__), "data")


def walking_gait(num_cycles: int = 4, **plan):
    """The gait the controller imitates: NAO-sized steps of 5 cm every 0.5 s (0.1
    m/s) with a 3 cm foot lift (the default 1.5 cm lets a servo-lagged swing foot
    scuff the floor). ``plan``: other arguments of :func:`onn_jax.gaits.nao_walk`
    (``step_length``, ``step_period``, ``com_height``, ...) in place of these."""
    plan = {"step_length": 0.05, "step_height": 0.03, **plan}
    return nao_walk(num_cycles=num_cycles, **plan)


def save_controller(
    path: str,
    params: ONNParams,
    gains: FeedbackGains,
    info=None,
    spec=None,
    mapping: dict | None = None,
):
    """Write ``params`` and ``gains`` to ``path`` (.npz) and ``info`` beside it (.json);
    with ``spec`` (a :class:`onn_jax.NetworkSpec`) and ``mapping`` (the robot's) the
    network and the mapping too, as JSON text, so that :func:`load_spec` and
    :func:`load_stored_mapping` rebuild them."""
    arrays = {k: np.asarray(v) for k, v in params._asdict().items()}
    if spec is not None:
        arrays["spec"] = np.asarray(json.dumps(dataclasses.asdict(spec)))
    if mapping is not None:
        arrays["mapping"] = np.asarray(json.dumps(mapping))
    arrays.update(
        {
            f"gain_{k}": np.asarray(v)
            for k, v in gains._asdict().items()
            if v is not None
        }
    )
    with replacing(path) as tmp:
        np.savez(tmp, **arrays)
    if info is not None:
        write_text(os.path.splitext(path)[0] + ".json", json.dumps(info, indent=2))


def load_controller(path: str) -> tuple[ONNParams, FeedbackGains]:
    """Read one controller written by :func:`save_controller` (or ``params.npz`` of
    ``onn-jax train``, whose gains are then zero: open loop).

    Raises ValueError, naming what is wrong, for a file that is not such an ``.npz``
    (a CSV, a truncated archive), lacks the parameter arrays, or holds a batch of
    controllers; nothing in it is unpickled.
    """
    if not str(path).endswith(".npz"):
        raise ValueError(
            f"{path} is not an .npz controller: give params.npz of onn-jax train, or "
            "controller.npz of onn-jax train --fitness mjx or of onn-jax control"
        )
    kind = not_npz(path)
    if kind is not None:
        raise ValueError(f"{path} is not an .npz controller: it holds {kind}")
    with open(path, "rb") as handle:  # closed also when numpy cannot read it
        try:
            data = np.load(handle, allow_pickle=False)
        except (ValueError, EOFError, zipfile.BadZipFile) as err:
            raise ValueError(
                f"{path} is not a readable .npz archive ({type(err).__name__})"
            ) from None
        return _controller_fields(path, data)


def _controller_fields(path, data):
    """:func:`load_controller`'s result from the open archive ``data``."""
    with data as z:
        missing = [k for k in ONNParams._fields if k not in z]
        if missing:
            raise ValueError(f"{path} lacks the parameter arrays {missing}")
        params = ONNParams(*(jnp.asarray(z[k], jnp.float32) for k in ONNParams._fields))
        if params.w.ndim != 2:
            raise ValueError(
                f"{path} holds w of shape {params.w.shape}: one controller has w of "
                "shape (joints, neurons); index a batch (a swarm's) first"
            )
        j, n = params.w.shape
        inputs = ("pa", "pb", "pc")
        present = [k for k in inputs if f"gain_{k}" in z]
        if present and len(present) < len(inputs):
            absent = [f"gain_{k}" for k in inputs if k not in present]
            raise ValueError(
                f"{path} holds some feedback gains but lacks {absent}: a controller "
                "has all three (gain_pa, gain_pb, gain_pc) or none (open loop)"
            )
        if present:
            gains = FeedbackGains(
                *(jnp.asarray(z[f"gain_{k}"], jnp.float32) for k in inputs)
            )
        else:
            gains = FeedbackGains(*(jnp.zeros((3, j, n)) for _ in range(3)))
        # Controllers written before the set-point reflex existed have none: zero.
        setpoint = z["gain_setpoint"] if "gain_setpoint" in z else None
        setpoint = jnp.zeros(gains.pa.shape[:-1]) if setpoint is None else setpoint
        mode = {
            k: jnp.asarray(z[f"gain_{k}"], jnp.float32)
            for k in MODE_FIELDS
            if f"gain_{k}" in z
        }
    gains = gains._replace(setpoint=jnp.asarray(setpoint, jnp.float32), **mode)
    check_mode(gains, (), path, "gain_")
    stored = {
        **params._asdict(),
        **{f"gain_{k}": v for k, v in gains._asdict().items() if v is not None},
    }
    for name, value in stored.items():
        if not bool(jnp.all(jnp.isfinite(value))):
            raise ValueError(f"{path}: {name} holds NaN or inf")
    return params, gains


def _stored(path: str, key: str):
    """The JSON value stored under ``key`` in the controller ``path``, or None."""
    with open(path, "rb") as handle:
        try:
            with np.load(handle, allow_pickle=False) as z:
                return json.loads(str(z[key])) if key in z else None
        except (ValueError, EOFError, zipfile.BadZipFile) as err:
            raise ValueError(
                f"{path} is not a readable .npz archive ({type(err).__name__})"
            ) from None


def load_stored_mapping(path: str) -> dict | None:
    """The robot mapping stored in the controller ``path`` (:func:`save_controller`),
    or None where it holds none."""
    return _stored(path, "mapping")


def load_spec(path: str) -> NetworkSpec | None:
    """The network stored in the controller ``path`` by :func:`save_controller`, or
    None where it holds none (a biped-preset controller)."""
    fields = _stored(path, "spec")
    if fields is None:
        return None
    for name in ("intra_edges", "inter_edges"):
        if fields.get(name) is not None:
            fields[name] = tuple(tuple(e) for e in fields[name])
    fields["joint_names"] = tuple(fields.get("joint_names", ()))
    try:
        return NetworkSpec(**fields)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: not a valid NetworkSpec ({err})") from None


def walker_params() -> tuple[ONNParams, FeedbackGains]:
    """The committed walking controller (biped preset, 6 joints x 3 neurons)."""
    return load_controller(os.path.join(_DATA, "walker.npz"))
