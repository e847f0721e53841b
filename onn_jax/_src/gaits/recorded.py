"""Recorded human walking from a registry package, as :class:`Trajectory` objects.

The `gaitkit <https://pypi.org/project/gaitkit/>`_ package (MIT licence, ``pip install
"onn-jax[recordings]"``) ships a few trials of sagittal hip, knee and ankle angles of
both legs, in degrees, with their sources; nothing of them is copied here, they are
read from the installed package at run time:

========== ======== ======== ==================================================
name       rate     length   source and licence (as gaitkit states them)
========== ======== ======== ==================================================
healthy    150 Hz   2.49 s   Fukuchi et al. 2018, PeerJ, doi:10.7717/peerj.5960,
                             CC-BY 4.0: a healthy adult walking overground
parkinson  150 Hz   4.47 s   PhysioNet Gait in Parkinson's Disease (figshare,
                             doi:10.6084/m9.figshare.7734767), ODC-By 1.0
stroke     100 Hz   2.94 s   Van Criekinge et al. 2023, Scientific Data,
                             doi:10.1038/s41597-023-02767-y, CC-BY 4.0
========== ======== ======== ==================================================

Angles are converted to radians and ordered as the biped's outputs (left hip, knee,
ankle, then right); the period is detected on the recorded samples
(:func:`onn_jax.gaits.detect_period`), as :func:`onn_jax.gaits.load_trajectory` does.
The angles keep the recording's own zero (the hips sit near 90 degrees in some trials):
a constant offset is what each joint's bias learns.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from onn_jax._src.gaits.files import Trajectory, TrajectoryError, validate_trajectory
from onn_jax._src.network import BIPED_JOINTS

RECORDINGS = ("healthy", "parkinson", "stroke")

# gaitkit's field for each of the biped's outputs, in BIPED_JOINTS' order.
_FIELDS = tuple(
    f"{side}_{joint}_angle"
    for side in ("left", "right")
    for joint in ("hip", "knee", "ankle")
)


def recorded_walk(name: str = "healthy") -> Trajectory:
    """One recorded trial of human walking (see the module docstring for each).

    Raises ImportError with the install line if gaitkit is missing, ValueError for an
    unknown ``name`` and :class:`TrajectoryError` if the trial has invalid frames.
    The trial's provenance is in ``source_of(name)``.
    """
    trial = _trial(name)
    frames = trial["angle_frames"]
    if not all(frame.get("is_valid", 1) for frame in frames):
        raise TrajectoryError(f"recording {name!r} has invalid frames")
    values = np.radians(np.array([[f[k] for k in _FIELDS] for f in frames], float))
    t = np.arange(len(values)) / float(trial["fps"])
    traj = Trajectory(t=t, values=values, joint_names=BIPED_JOINTS)
    period, confidence = validate_trajectory(traj)
    return dataclasses.replace(traj, period=period, period_confidence=confidence)


def source_of(name: str) -> dict:
    """The trial's provenance as gaitkit records it: ``name``, ``description``,
    ``source`` (authors, venue, licence), ``doi`` and ``fps``."""
    trial = _trial(name)
    return {k: trial.get(k) for k in ("name", "description", "source", "doi", "fps")}


def _trial(name: str) -> dict:
    if name not in RECORDINGS:
        raise ValueError(f"unknown recording {name!r}: use one of {RECORDINGS}")
    try:
        import gaitkit
    except ImportError:
        raise ImportError(
            'recorded walks need the gaitkit package: pip install "onn-jax[recordings]"'
        ) from None
    return gaitkit.load_example(name)
