"""ZMP preview control on the cart-table model (Kajita et al. 2003).

State ``x = [c, c', c'']`` of the CoM along the walking direction, jerk input ``u``,
ZMP ``p = c - (z_c / g) c''``:

    x_{k+1} = A x_k + B u_k,   p_k = C x_k
    A = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],  B = [dt^3/6, dt^2/2, dt],
    C = [1, 0, -z_c/g]

The servo augments the state with the integral of the ZMP error; with
``At = [[1, C A], [0, A]]``, ``Bt = [C B; B]``, ``Q = diag(Q_e, 0, 0, 0)`` and ``R``, P
solves the discrete algebraic Riccati equation (scipy), and

    [G_i, G_x] = (R + Bt^T P Bt)^-1 Bt^T P At
    G_p(1) = -G_i,  G_p(j) = (R + Bt^T P Bt)^-1 Bt^T X(j-1),  X(j) = Ac^T X(j-1),
    X(1) = -Ac^T P [1, 0, 0, 0]^T,  Ac = At - Bt [G_i, G_x]
    u_k = -G_i sum_{i<=k} (p_i - p_ref,i) - G_x x_k - sum_{j=1..N_L} G_p(j) p_ref,k+j.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

GRAVITY = 9.81


@dataclasses.dataclass(frozen=True)
class PreviewController:
    """Gains of the preview servo; arrays are numpy, ``gp`` has ``N_L`` entries."""

    dt: float
    com_height: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    gi: float
    gx: np.ndarray
    gp: np.ndarray


def preview_controller(
    dt: float,
    com_height: float,
    preview_time: float = 1.6,
    *,
    q_e: float = 1.0,
    r: float = 1e-6,
    gravity: float = GRAVITY,
) -> PreviewController:
    """Gains for a preview horizon of ``round(preview_time / dt)`` steps."""
    if not (dt > 0 and com_height > 0 and preview_time > 0 and q_e > 0 and r > 0):
        raise ValueError(
            "dt, com_height, preview_time, q_e and r must be positive, got "
            f"{dt}, {com_height}, {preview_time}, {q_e}, {r}"
        )
    a = np.array([[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
    b = np.array([dt**3 / 6, dt**2 / 2, dt])
    c = np.array([1.0, 0.0, -com_height / gravity])
    at = np.zeros((4, 4))
    at[0, 0] = 1.0
    at[0, 1:] = c @ a
    at[1:, 1:] = a
    bt = np.concatenate([[c @ b], b])[:, None]
    q = np.diag([q_e, 0.0, 0.0, 0.0])
    p = scipy.linalg.solve_discrete_are(at, bt, q, np.array([[r]]))
    s = r + float((bt.T @ p @ bt)[0, 0])
    k = (bt.T @ p @ at / s).ravel()
    ac = at - bt @ k[None, :]
    num = round(preview_time / dt)
    gp = np.empty(num)
    gp[0] = -k[0]
    x = -ac.T @ p @ np.array([1.0, 0.0, 0.0, 0.0])
    for j in range(1, num):
        gp[j] = float(bt[:, 0] @ x) / s
        x = ac.T @ x
    return PreviewController(dt, com_height, a, b, c, float(k[0]), k[1:], gp)


def track_zmp(
    ctrl: PreviewController, zmp_ref: np.ndarray, x0: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Run the servo on ``zmp_ref (T,)``; return CoM states ``(T, 3)``, ZMP ``(T,)``.

    The reference is held at its last value beyond its end for the preview.
    """
    zmp_ref = np.asarray(zmp_ref, np.float64)
    num = len(ctrl.gp)
    padded = np.concatenate([zmp_ref, np.full(num + 1, zmp_ref[-1])])
    x = np.array([zmp_ref[0], 0.0, 0.0]) if x0 is None else np.asarray(x0, np.float64)
    states = np.empty((len(zmp_ref), 3))
    zmp = np.empty(len(zmp_ref))
    err_sum = 0.0
    for k in range(len(zmp_ref)):
        states[k] = x
        zmp[k] = ctrl.C @ x
        err_sum += zmp[k] - zmp_ref[k]
        u = -ctrl.gi * err_sum - ctrl.gx @ x - ctrl.gp @ padded[k + 1 : k + 1 + num]
        x = ctrl.A @ x + ctrl.B * u
    return states, zmp
