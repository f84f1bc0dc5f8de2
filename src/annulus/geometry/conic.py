"""Images of circles: the conic a 3-D circle projects to, and ellipse <-> conic conversions.

Ellipse parameters (cx, cy, a, b, theta_deg): centre in pixels, semi-axes a >= b, theta the
angle of the major axis from +x (columns) toward +y (rows), in [0, 180). The conic of a circle
is exact for a pinhole camera; with radial distortion (k1 != 0) the image is no longer a conic
and these functions describe the undistorted image.
"""

from __future__ import annotations

import math

import numpy as np

from annulus.geometry.camera import Camera


def _basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = n / np.linalg.norm(n)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def intrinsic_matrix(cam: Camera) -> np.ndarray:
    return np.array([[cam.f_px, 0.0, cam.cx], [0.0, cam.f_px, cam.cy], [0.0, 0.0, 1.0]])


def circle_conic(cam: Camera, centre_B, normal_B, radius_ft: float) -> np.ndarray:
    """3x3 symmetric conic (x^T C x = 0, x = (u, v, 1) in pixels) of a circle in B."""
    u, w = _basis(np.asarray(normal_B, float))
    c = cam.to_camera(np.asarray(centre_B, float))
    H = intrinsic_matrix(cam) @ np.column_stack([radius_ft * (cam.R @ u),
                                                 radius_ft * (cam.R @ w), c])
    Hi = np.linalg.inv(H)
    C = Hi.T @ np.diag([1.0, 1.0, -1.0]) @ Hi
    return C / np.linalg.norm(C)


def conic_to_ellipse(C: np.ndarray) -> tuple[float, float, float, float, float]:
    """Centre, semi-axes (a >= b) and major-axis angle of an ellipse conic; NaNs when the
    conic is not a real ellipse."""
    A, B2, Cc = C[0, 0], C[0, 1], C[1, 1]
    D2, E2, F = C[0, 2], C[1, 2], C[2, 2]
    M = np.array([[A, B2], [B2, Cc]])
    if not np.linalg.det(M) > 0:
        return (math.nan,) * 5
    ctr = np.linalg.solve(M, -np.array([D2, E2]))
    f0 = F + D2 * ctr[0] + E2 * ctr[1]  # value at the centre
    evals, evecs = np.linalg.eigh(M)
    if not np.all(-f0 / evals > 0):
        return (math.nan,) * 5
    ax = np.sqrt(-f0 / evals)  # semi-axis along each eigenvector
    i = int(np.argmax(ax))
    v = evecs[:, i]
    theta = math.degrees(math.atan2(v[1], v[0])) % 180.0
    return float(ctr[0]), float(ctr[1]), float(ax[i]), float(ax[1 - i]), theta


def ellipse_to_conic(cx, cy, a, b, theta_deg) -> np.ndarray:
    """The normalised conic (3, 3) of an ellipse, or (N, 3, 3) of N given as arrays."""
    cx, cy, a, b, theta_deg = np.broadcast_arrays(*(np.asarray(v, float)
                                                    for v in (cx, cy, a, b, theta_deg)))
    t = np.radians(theta_deg)
    ct, st = np.cos(t), np.sin(t)
    ia, ib = 1 / a**2, 1 / b**2
    # M = R diag(1/a², 1/b²) R^T, R the rotation by theta
    m00 = ct * ct * ia + st * st * ib
    m01 = ct * st * (ia - ib)
    m11 = st * st * ia + ct * ct * ib
    d0, d1 = -(m00 * cx + m01 * cy), -(m01 * cx + m11 * cy)
    f = cx * (m00 * cx + m01 * cy) + cy * (m01 * cx + m11 * cy) - 1.0
    C = np.stack([np.stack([m00, m01, d0], -1), np.stack([m01, m11, d1], -1),
                  np.stack([d0, d1, f], -1)], -2)
    return C / np.linalg.norm(C, axis=(-2, -1), keepdims=True)


def ellipse_points(cx, cy, a, b, theta_deg, n: int = 64) -> np.ndarray:
    s = np.linspace(0, 2 * np.pi, n, endpoint=False)
    t = math.radians(theta_deg)
    x, y = a * np.cos(s), b * np.sin(s)
    return np.column_stack([cx + x * math.cos(t) - y * math.sin(t),
                            cy + x * math.sin(t) + y * math.cos(t)])
