"""Joint trajectories on disk (CSV, NPZ): validation, period detection, resampling.

CSV (UTF-8, a byte-order mark allowed): optional ``# key=value`` comment lines
(``units=rad|deg``, ``sample_rate=HZ``), then a header row with an optional ``time``
column and one column per joint, then one row per sample. NPZ: arrays ``values (T,
J)``, ``joint_names (J,)``, ``units``, and either ``t (T,)`` or ``sample_rate``.
Angles are held in radians in memory.

The declared unit is checked against the numbers: joint angles beyond a full turn
(``|angle| > 2 pi`` rad) are refused as radians (they are most likely degrees); a file
declared in radians that reaches past 2.5 rad (143 degrees, beyond a leg joint's range)
or one declared in degrees whose every angle is below ``0.1`` rad once converted (under
6 degrees, no walking joint moves so little) raises a :class:`TrajectoryWarning` that
names the likely mix-up.

So is the time column: a period over a minute (a gait's is seconds; time in
milliseconds read as seconds gives a thousand times the period) and a gap of more than
two median steps (a hole that resampling would fill with a straight line) are refused.
A file is checked to be what its extension says before it is parsed: a regular file
(never a FIFO or a device, which could block or never end), text for ``.csv``, a ZIP
archive for ``.npz`` (an ``.npy`` array, a pickle or gzip bytes are named as such), no
duplicated column, no complex or pickled arrays.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import warnings
import zipfile
from collections.abc import Sequence

import numpy as np

from onn_jax._src.atomic import file_kind, not_npz, regular_head, replacing
from onn_jax._src.gaits.period import estimate_period
from onn_jax._src.network import BIPED_JOINTS


class TrajectoryError(ValueError):
    """A trajectory file or array that cannot be used as a teaching signal."""


class TrajectoryWarning(UserWarning):
    """A trajectory that loads but looks mislabelled (its units, say)."""


# Beyond a full turn a joint angle in radians is implausible; below this peak (rad)
# a recording declared in degrees is more likely radians mislabelled.
_MAX_RADIANS = 2 * math.pi
_MIN_PEAK_RADIANS = 0.1
_PLAUSIBLE_RADIANS = 2.5  # past a human knee's 2.4 rad of flexion
_MAX_PERIOD = 60.0  # s: a gait's period is seconds, never minutes
_MAX_GAP = 2.0  # median steps


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Joint angles ``values (T, J)`` in radians at times ``t (T,)`` (s)."""

    t: np.ndarray
    values: np.ndarray
    joint_names: tuple[str, ...] = BIPED_JOINTS
    period: float | None = None  # s, detected on these samples by load_trajectory
    period_confidence: float = 0.0

    @property
    def dt(self) -> float:
        """Median sample interval (s)."""
        return float(np.median(np.diff(self.t)))


def detect_period(t: np.ndarray, values: np.ndarray) -> tuple[float | None, float]:
    """The dominant period (s) of ``values (T,)`` or ``(T, J)`` at times ``t (T,)``,
    and its confidence in ``[0, 1]``: :func:`onn_jax.gaits.estimate_period`
    (a normalised difference function, the smallest repeating lag, refined by the
    best single-period harmonic fit). ``(None, confidence)`` if nothing repeats
    within half the record."""
    found = estimate_period(t, values)
    return found.seconds, found.confidence


def _once(path, names, what: str) -> None:
    """Raise TrajectoryError where one of ``names`` (``what``) appears twice."""
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:
        raise TrajectoryError(f"{path}: the {what} {twice} appear more than once")


def _check_finite(t: np.ndarray, values: np.ndarray) -> None:
    """Raise TrajectoryError at the first NaN or inf of ``t`` or ``values``."""
    if not np.all(np.isfinite(t)):
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise TrajectoryError(f"the time column holds {t[k]} at sample {k}")
    if not np.all(np.isfinite(values)):
        k, j = np.argwhere(~np.isfinite(values))[0]
        raise TrajectoryError(
            f"the trajectory contains NaN or inf (first at sample {k}, column {j}: "
            f"{values[k, j]})"
        )


def validate_trajectory(
    traj: Trajectory,
    *,
    min_samples_per_cycle: int = 20,
    min_periodicity: float = 0.8,
) -> tuple[float, float]:
    """Check ``traj`` can be learned.

    Returns ``(period, confidence)`` (:func:`detect_period`, on the samples as they
    are). Raises TrajectoryError for NaN/inf, non-increasing time, a gap of more than
    two median steps, a period over a minute, a signal that does not repeat well
    enough (confidence below ``min_periodicity``, reported with the
    period found), or fewer than ``min_samples_per_cycle`` samples a period.
    """
    t, values = np.asarray(traj.t), np.asarray(traj.values)
    if values.ndim != 2 or values.shape != (len(t), len(traj.joint_names)):
        raise TrajectoryError(
            f"values must have shape (T, {len(traj.joint_names)}) with T = len(t) = "
            f"{len(t)}, got {values.shape}"
        )
    _check_finite(t, values)
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) if len(t) >= 2 else 0
        raise TrajectoryError(f"time must increase strictly; it does not at sample {k}")
    if values.size and not np.any(np.ptp(values, axis=0) > 0):
        raise TrajectoryError(
            "the signal is constant: no joint moves, nothing to learn"
        )
    steps = np.diff(t)
    dt = float(np.median(steps))
    if np.any(steps > _MAX_GAP * dt):
        k = int(np.argmax(steps > _MAX_GAP * dt))
        raise TrajectoryError(
            f"the time column has a gap of {steps[k]:.4g} s after sample {k} (the "
            f"median step is {dt:.4g} s): resampling would draw a straight line "
            "through it; cut the record there or fill it"
        )
    found = estimate_period(t, values)
    if found.seconds is not None and found.seconds > _MAX_PERIOD:
        raise TrajectoryError(
            f"the period is {found.seconds:.4g} s, more than a minute: is the time "
            "column in milliseconds? give it in seconds"
        )
    if found.seconds is None or found.confidence < min_periodicity:
        what = (
            "no period within half the record"
            if found.seconds is None
            else f"period {found.seconds:.3f} s"
        )
        raise TrajectoryError(
            f"the signal is not periodic enough to learn: {what} with periodicity "
            f"{found.confidence:.2f} < {min_periodicity} (it needs at least two "
            "similar cycles)"
        )
    per_cycle = found.seconds / traj.dt
    if per_cycle < min_samples_per_cycle:
        raise TrajectoryError(
            f"only {per_cycle:.1f} samples per cycle (period {found.seconds:.3f} s, "
            f"dt {traj.dt:.4f} s); at least {min_samples_per_cycle} are needed"
        )
    return found.seconds, found.confidence


def _to_radians(values, units):
    """``values`` in radians from the declared ``units``, checked for a mix-up."""
    if units not in ("rad", "deg"):
        raise TrajectoryError(
            f"units must be declared as 'rad' or 'deg', got {units!r}"
        )
    peak = float(np.max(np.abs(values))) if values.size else 0.0
    if units == "rad" and peak > _MAX_RADIANS:
        raise TrajectoryError(
            f"the angles reach {peak:.4g} rad, more than a full turn: the file most "
            "likely holds degrees; declare units=deg"
        )
    if units == "rad" and peak > _PLAUSIBLE_RADIANS:
        warnings.warn(
            f"the angles reach {peak:.3g} rad ({np.degrees(peak):.0f} deg), beyond a "
            "leg joint's range: if the file holds degrees, declare units=deg",
            TrajectoryWarning,
            stacklevel=3,
        )
    if units == "deg" and 0 < np.radians(peak) < _MIN_PEAK_RADIANS:
        warnings.warn(
            f"the largest angle is {peak:.3g} deg ({np.radians(peak):.3g} rad): if "
            "the file holds radians, declare units=rad",
            TrajectoryWarning,
            stacklevel=3,
        )
    return np.radians(values) if units == "deg" else values


def _time_axis(num, t, sample_rate):
    if t is not None:
        return np.asarray(t, np.float64)
    if sample_rate is None:
        raise TrajectoryError("the file has no time column: give sample_rate (Hz)")
    try:
        sample_rate = float(sample_rate)
    except ValueError:
        raise TrajectoryError(
            f"sample_rate must be a number of samples a second (Hz), got "
            f"{sample_rate!r}"
        ) from None
    if not (math.isfinite(sample_rate) and sample_rate > 0):
        raise TrajectoryError(f"sample_rate must be positive, got {sample_rate}")
    return np.arange(num) / sample_rate


def _check_columns(names, expected):
    missing = [n for n in expected if n not in names]
    extra = [n for n in names if n not in expected]
    if missing or extra:
        raise TrajectoryError(
            f"columns do not match the joints: missing {missing}, extra {extra} "
            f"(expected {list(expected)})"
        )


def _read_npz(path):
    """``(names, values, units, t, sample_rate)`` of an NPZ trajectory."""
    kind = not_npz(path, TrajectoryError)
    if kind is not None:
        raise TrajectoryError(
            f"{path} is not an .npz archive: it holds {kind}; write one with "
            "numpy.savez(path, t=..., values=..., joint_names=..., units=...)"
        )
    with open(path, "rb") as handle:  # closed also when numpy cannot read it
        try:
            data = np.load(handle, allow_pickle=False)
        except (ValueError, EOFError, zipfile.BadZipFile) as err:
            raise TrajectoryError(
                f"{path} is not a readable .npz archive ({type(err).__name__})"
            ) from None
        return _npz_fields(path, data)


def _npz_fields(path, data):
    """:func:`_read_npz`'s result from the open archive ``data``."""
    with data:
        missing = [k for k in ("values", "joint_names") if k not in data]
        if "t" not in data and "sample_rate" not in data:
            missing.append("t or sample_rate")
        if missing:
            raise TrajectoryError(
                f"{path} lacks the arrays {missing} (it holds {sorted(data.files)}; "
                "needed: values (T, J), joint_names (J,), units, and t (T,) or "
                "sample_rate)"
            )
        try:
            names = tuple(str(n) for n in np.atleast_1d(data["joint_names"]))
            raw = {k: data[k] for k in ("values", "t") if k in data}
            units = str(data["units"]) if "units" in data else None
            rate = data["sample_rate"].item() if "sample_rate" in data else None
        except ValueError as err:
            if "allow_pickle" in str(err):  # onn_jax never unpickles
                raise TrajectoryError(
                    f"{path}: an array holds pickled Python objects, which are never "
                    "loaded; store numbers and strings"
                ) from None
            raise TrajectoryError(f"{path}: an array is not readable ({err})") from None
        for key, a in raw.items():
            if np.iscomplexobj(a):
                raise TrajectoryError(f"{path}: {key} is complex; store real numbers")
            if not np.issubdtype(a.dtype, np.number):
                raise TrajectoryError(f"{path}: {key} is {a.dtype}, not numeric")
        values = np.asarray(raw["values"], np.float64)
        t = np.asarray(raw["t"], np.float64) if "t" in raw else None
    if values.ndim != 2 or values.shape[1] != len(names):
        raise TrajectoryError(
            f"{path}: values must have shape (T, {len(names)}) for its "
            f"{len(names)} joint_names, got {values.shape}"
        )
    return names, values, units, t, rate


def _read_csv(path):
    """``(names, values, units, t, sample_rate)`` of a CSV trajectory. The numbers
    are parsed by NumPy's C reader: millions of rows load in seconds."""
    kind = file_kind(regular_head(path, TrajectoryError))
    if kind is not None:
        raise TrajectoryError(f"{path} is not a text CSV: it holds {kind}")
    meta, header, body = {}, None, []
    with open(path, newline="", encoding="utf-8-sig") as f:
        for line in f:
            if header is None and line.startswith("#"):
                for item in line[1:].replace(",", " ").split():
                    if "=" in item:
                        key, value = item.split("=", 1)
                        meta[key.strip()] = value.strip()
            elif header is None and line.strip():
                header = [h.strip() for h in next(csv.reader([line]))]
            elif header is not None:
                body.append(line)
                body.extend(f)  # the rest in one go
                break
    if header is None:
        raise TrajectoryError(f"{path} has no header row")
    _once(path, header, "columns")
    text = "".join(body)
    data = np.zeros((0, len(header)))  # a header and no samples
    try:
        if text.strip():
            data = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2)
    except ValueError as err:
        raise TrajectoryError(f"{path}: {err} (after the header row)") from None
    if data.size and data.shape[1] != len(header):
        raise TrajectoryError(
            f"{path}: rows have {data.shape[1]} values for {len(header)} columns"
        )
    data = data.reshape(-1, len(header))
    t = data[:, header.index("time")] if "time" in header else None
    names = tuple(h for h in header if h != "time")
    values = data[:, [header.index(n) for n in names]]
    return names, values, meta.get("units"), t, meta.get("sample_rate")


def load_trajectory(
    path: str | os.PathLike,
    *,
    joint_names: Sequence[str] = BIPED_JOINTS,
    units: str | None = None,
    sample_rate: float | None = None,
    min_samples_per_cycle: int = 20,
    min_periodicity: float = 0.8,
) -> Trajectory:
    """Read and validate a CSV or NPZ trajectory (see the module docstring).

    ``units`` and ``sample_rate`` given here override the file's. Columns are
    reordered to ``joint_names``. Raises TrajectoryError on any bad content.
    """
    path = os.fspath(path)
    expected = tuple(joint_names)
    if path.endswith(".npz"):
        names, values, file_units, t, rate = _read_npz(path)
    elif path.endswith(".csv"):
        names, values, file_units, t, rate = _read_csv(path)
    else:
        raise TrajectoryError(f"unknown trajectory format {path!r}: use .csv or .npz")
    t = _time_axis(len(values), t, sample_rate or rate)
    if len(values) < 2:
        raise TrajectoryError(
            f"{path} holds {len(values)} sample{'s' * (len(values) != 1)}: a "
            f"trajectory needs whole cycles of at least {min_samples_per_cycle} each"
        )
    _once(path, names, "joints")
    _check_columns(names, expected)
    values = values[:, [names.index(n) for n in expected]]
    _check_finite(np.asarray(t), values)
    values = _to_radians(values, units or file_units)
    traj = Trajectory(t=t, values=values, joint_names=expected)
    period, confidence = validate_trajectory(
        traj,
        min_samples_per_cycle=min_samples_per_cycle,
        min_periodicity=min_periodicity,
    )
    return dataclasses.replace(traj, period=period, period_confidence=confidence)


def save_trajectory(
    path: str | os.PathLike, traj: Trajectory, *, units: str = "rad"
) -> None:
    """Write ``traj`` as CSV or NPZ (by the extension), angles in ``units``."""
    path = os.fspath(path)
    values = np.asarray(traj.values, np.float64)
    if units not in ("rad", "deg"):
        raise ValueError(f"units must be 'rad' or 'deg', got {units!r}")
    values = np.degrees(values) if units == "deg" else values
    if path.endswith(".npz"):
        with replacing(path) as tmp:
            np.savez(
                tmp,
                t=np.asarray(traj.t, np.float64),
                values=values,
                joint_names=np.array(traj.joint_names),
                units=np.array(units),
            )
    elif path.endswith(".csv"):
        with replacing(path) as tmp, open(tmp, "w", newline="") as f:
            f.write(f"# onn_jax trajectory units={units}\n")
            writer = csv.writer(f)
            writer.writerow(["time", *traj.joint_names])
            for k in range(len(traj.t)):
                writer.writerow(
                    [repr(float(traj.t[k])), *map(repr, values[k].tolist())]
                )
    else:
        raise ValueError(f"unknown trajectory format {path!r}: use .csv or .npz")


def resample(traj: Trajectory, dt: float) -> Trajectory:
    """The trajectory on ``t0 + k dt`` within its time span, by linear interpolation.

    Downsampling first low-pass filters the samples (a zero-phase Butterworth of
    order 4 at 80% of the new Nyquist frequency), so that what the new grid cannot
    hold does not alias into it. The period found on the original samples is kept.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, got {dt}")
    values = np.asarray(traj.values, np.float64)
    step = traj.dt
    if dt > 1.25 * step and len(values) > 27:
        import scipy.signal

        cutoff = 0.8 * 0.5 / dt  # Hz
        sos = scipy.signal.butter(4, cutoff, fs=1.0 / step, output="sos")
        mean = values.mean(axis=0)
        values = scipy.signal.sosfiltfilt(sos, values - mean, axis=0) + mean
    t = np.arange(traj.t[0], traj.t[-1] + 1e-9 * dt, dt)
    values = np.stack([np.interp(t, traj.t, col) for col in values.T], axis=1)
    # The period stays the one detected on the original samples.
    return dataclasses.replace(traj, t=t - t[0], values=values)
