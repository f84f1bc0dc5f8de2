"""Pose of a circle of known radius from its image conic, and the body axis from the light.

A circle's image conic back-projects to an elliptic cone X^T Q X = 0 with apex at the camera
(Q = K^T C K). In the cone's eigenframe, Λ = diag(λ1, λ2, λ3), λ1 >= λ2 > 0 > λ3, the planes
cutting it in circles have normals n ∝ (±√(λ1-λ2), 0, √(λ2-λ3)): on such a plane
X^T (Λ - λ2 I) X factors into (n'·X)(m'·X), so the section lies on a sphere through the apex.
That gives two candidate poses per conic (Safaee-Rad et al., IEEE Trans. Robot. Autom. 8(5),
1992); the light, which sits on the axis, tells them apart.
"""

from __future__ import annotations

import numpy as np

from annulus.geometry.camera import Camera
from annulus.geometry.conic import intrinsic_matrix


def circle_poses(cam: Camera, conic_px: np.ndarray, radius_ft: float
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The two (centre_B, normal_B) of a circle of radius_ft imaged as conic_px. Normals point
    away from the camera (for our base: from the base toward the nose)."""
    K = intrinsic_matrix(cam)
    Q = K.T @ conic_px @ K
    lam, V = np.linalg.eigh(Q)
    if np.sum(lam > 0) == 1:  # make two eigenvalues positive
        lam, V = -lam[::-1], V[:, ::-1]
    # order: λ1 >= λ2 > 0 > λ3
    order = np.argsort(lam)[::-1]
    lam, V = lam[order], V[:, order]
    l1, l2, l3 = lam
    if not (l1 >= l2 > 0 > l3):
        return []
    g = np.sqrt(max(l1 - l2, 0.0) / (l1 - l3))
    h = np.sqrt((l2 - l3) / (l1 - l3))
    out = []
    for s in (1.0, -1.0):
        n = np.array([s * g, 0.0, h])           # unit normal in the eigenframe
        m = np.array([s * g, 0.0, -h])          # the other factor, |m'| = |n'|
        # On n·X = d the section lies on λ2|X|² + (λ1-λ3) d (m·X) = 0: sphere centre s0.
        # Fix d by the radius: r² = |s0|² - (n·s0 - d)², everything linear in d.
        s0 = -(l1 - l3) * m / (2 * l2)         # for d = 1
        dist = n @ s0 - 1.0
        r1 = np.sqrt(max(s0 @ s0 - dist**2, 1e-300))
        d = radius_ft / r1
        c = d * (s0 - dist * n)
        c_cam, n_cam = V @ c, V @ n
        if c_cam[2] < 0:  # the sign of d (and of V's columns) must put the circle in front
            c_cam = -c_cam
        if n_cam @ c_cam < 0:
            n_cam = -n_cam
        out.append((cam.C + cam.R.T @ c_cam, cam.R.T @ n_cam))
    return out


def light_axis(cam: Camera, centre_B: np.ndarray, light_uv: np.ndarray, depth_ft: float
               ) -> np.ndarray | None:
    """Unit body axis that puts a light depth_ft along it from centre_B onto pixel light_uv:
    the far intersection of the light's ray with the sphere of radius depth_ft about the
    centre (the light is forward of the base, away from the camera)."""
    d = cam.rays(np.asarray(light_uv, float))
    oc = cam.C - centre_B
    b = d @ oc
    disc = b * b - (oc @ oc - depth_ft**2)
    if disc < 0:
        return None
    s = -b + np.sqrt(disc)
    P = cam.C + s * d
    return (P - centre_B) / depth_ft


def plane_point(cam: Camera, uv: np.ndarray, centre_B: np.ndarray, normal_B: np.ndarray
                ) -> np.ndarray | None:
    """Where the ray through pixel uv meets the plane through centre_B with normal normal_B."""
    d = cam.rays(np.asarray(uv, float))
    den = d @ normal_B
    if abs(den) < 1e-12:
        return None
    return cam.C + ((centre_B - cam.C) @ normal_B / den) * d
