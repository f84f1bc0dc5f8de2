"""Quaternion and attitude helpers (scalar-first quaternions, body -> B)."""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) [w, x, y, z] to rotation matrices (..., 3, 3), body -> B."""
    q = np.asarray(q, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """One rotation matrix to a unit quaternion [w, x, y, z] (Shepperd's method)."""
    R = np.asarray(R, float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q) * (1 if q[0] >= 0 else -1)


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    n = np.linalg.norm(a)
    if n < 1e-15 or angle == 0.0:
        return np.eye(3)
    a = a / n
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def release_attitude(alpha0: float, phase0: float, roll0: float) -> np.ndarray:
    """Body -> B rotation at release: nose tilted alpha0 from straight down toward azimuth
    phase0, rolled so that roll angle (see `roll_angle`) is roll0. Radians."""
    # Untilted: x_b down, y_b along +x of B (roll angle 0), z_b = x_b × y_b = -y of B.
    R0 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])  # columns x_b, y_b, z_b
    R0 = R0 @ axis_angle_matrix([1.0, 0.0, 0.0], roll0)  # roll about the body axis
    down = np.array([0.0, 0.0, -1.0])
    xb = np.array([np.sin(alpha0) * np.cos(phase0), np.sin(alpha0) * np.sin(phase0),
                   -np.cos(alpha0)])
    return axis_angle_matrix(np.cross(down, xb), alpha0) @ R0


def roll_angle(R: np.ndarray) -> np.ndarray:
    """Roll angle (rad) of attitude(s) (..., 3, 3): the fiducial direction y_b carried back to the
    untilted frame by the minimal rotation that takes x_b to straight down, measured right-handed
    about the downward nose direction from +x of B. Its rate is p for a body near vertical."""
    xb = R[..., :, 0]
    yb = R[..., :, 1]
    # Minimal rotation x_b -> down applied to y_b (Rodrigues with axis x_b × down).
    down = np.array([0.0, 0.0, -1.0])
    c = np.einsum("...i,i->...", xb, down)
    k = np.cross(xb, down)
    # v' = v c + (k × v) + k (k·v) / (1 + c)
    kv = np.einsum("...i,...i->...", k, yb)
    y0 = yb * c[..., None] + np.cross(k, yb) + k * (kv / (1.0 + c))[..., None]
    return np.arctan2(-y0[..., 1], y0[..., 0])
