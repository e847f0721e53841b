"""Sagittal inverse and forward kinematics of a NAO leg (docs/gaits.md).

With the torso upright and ``d = (dx, dz)`` the ankle relative to the hip (dz < 0),
``L = |d|``, thigh ``l1`` and tibia ``l2``:

    knee  = pi - arccos((l1^2 + l2^2 - L^2) / (2 l1 l2))
    hip   = -(atan2(dx, -dz) + arccos((l1^2 + L^2 - l2^2) / (2 l1 L)))
    ankle = -(hip + knee)                                   (foot kept flat)

Forward kinematics: the thigh points at ``-hip`` from straight down (forward positive),
the shank at ``-hip - knee``.
"""

from __future__ import annotations

import numpy as np

from onn_jax._src.gaits.nao import THIGH, TIBIA


class GaitLimitError(ValueError):
    """A gait plan that NAO's legs cannot follow."""


class ReachError(GaitLimitError):
    """A planned ankle position lies outside the leg's reach."""


def sagittal_ik(dx, dz, *, thigh: float = THIGH, tibia: float = TIBIA):
    """Hip, knee and ankle pitch (rad) placing the ankle at ``(dx, dz)`` from the hip.

    Elementwise over arrays; raises ReachError when ``|d|`` exceeds ``thigh + tibia``
    or is shorter than ``|thigh - tibia|``.
    """
    dx, dz = np.asarray(dx, np.float64), np.asarray(dz, np.float64)
    length = np.hypot(dx, dz)
    longest, shortest = thigh + tibia, abs(thigh - tibia)
    if np.any(length > longest) or np.any(length < shortest):
        worst = float(length.max() if np.any(length > longest) else length.min())
        raise ReachError(
            f"hip-to-ankle distance {worst * 1e3:.1f} mm is outside the leg's reach "
            f"[{shortest * 1e3:.1f}, {longest * 1e3:.1f}] mm: lower the CoM or shorten "
            "the step"
        )
    cos_knee = (thigh**2 + tibia**2 - length**2) / (2 * thigh * tibia)
    knee = np.pi - np.arccos(np.clip(cos_knee, -1, 1))
    cos_hip = (thigh**2 + length**2 - tibia**2) / (2 * thigh * length)
    hip = -(np.arctan2(dx, -dz) + np.arccos(np.clip(cos_hip, -1, 1)))
    ankle = -(hip + knee)
    return hip, knee, ankle


def sagittal_fk(hip, knee, *, thigh: float = THIGH, tibia: float = TIBIA):
    """Ankle position ``(dx, dz)`` relative to the hip for hip and knee pitch (rad)."""
    hip, knee = np.asarray(hip, np.float64), np.asarray(knee, np.float64)
    thigh_angle = -hip
    shank_angle = thigh_angle - knee
    dx = thigh * np.sin(thigh_angle) + tibia * np.sin(shank_angle)
    dz = -thigh * np.cos(thigh_angle) - tibia * np.cos(shank_angle)
    return dx, dz
