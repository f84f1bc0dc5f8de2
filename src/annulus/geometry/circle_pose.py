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


def circle_poses(cam: Camera, conics_px: np.ndarray, radius_ft: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The two poses of a circle of radius_ft imaged as each of conics_px (N, 3, 3):
    centres (N, 2, 3) and unit normals (N, 2, 3) in B, and ok (N,), False (and NaN poses)
    where a conic is not the image of a circle in front of the camera. Normals point away
    from the camera (for our base: from the base toward the nose)."""
    Q = np.asarray(conics_px, float).reshape(-1, 3, 3)
    N = Q.shape[0]
    centres = np.full((N, 2, 3), np.nan)
    normals = np.full((N, 2, 3), np.nan)
    fin = np.all(np.isfinite(Q), axis=(1, 2))
    if not fin.any():
        return centres, normals, np.zeros(N, bool)
    K = intrinsic_matrix(cam)
    lam, V = np.linalg.eigh(K.T @ Q[fin] @ K)
    flip = np.sum(lam > 0, axis=1) == 1   # make two eigenvalues positive
    lam = np.where(flip[:, None], -lam[:, ::-1], lam)
    V = np.where(flip[:, None, None], V[:, :, ::-1], V)
    # order: λ1 >= λ2 > 0 > λ3
    order = np.argsort(lam, axis=1)[:, ::-1]
    lam = np.take_along_axis(lam, order, axis=1)
    V = np.take_along_axis(V, order[:, None, :], axis=2)
    l1, l2, l3 = lam.T
    good = (l1 >= l2) & (l2 > 0) & (0 > l3)
    zero = np.zeros_like(l1)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.sqrt(np.maximum(l1 - l2, 0.0) / (l1 - l3))
        h = np.sqrt((l2 - l3) / (l1 - l3))
        for j, sg in enumerate((1.0, -1.0)):
            n = np.stack([sg * g, zero, h], axis=1)    # unit normal in the eigenframe
            m = np.stack([sg * g, zero, -h], axis=1)   # the other factor, |m'| = |n'|
            # On n·X = d the section lies on λ2|X|² + (λ1-λ3) d (m·X) = 0: sphere centre
            # s0. Fix d by the radius: r² = |s0|² - (n·s0 - d)², everything linear in d.
            s0 = -((l1 - l3) / (2 * l2))[:, None] * m   # for d = 1
            dist = np.sum(n * s0, axis=1) - 1.0
            r1 = np.sqrt(np.maximum(np.sum(s0 * s0, axis=1) - dist**2, 1e-300))
            c = (radius_ft / r1)[:, None] * (s0 - dist[:, None] * n)
            c_cam = np.einsum("kij,kj->ki", V, c)
            n_cam = np.einsum("kij,kj->ki", V, n)
            # the sign of d (and of V's columns) must put the circle in front
            c_cam = np.where((c_cam[:, 2] < 0)[:, None], -c_cam, c_cam)
            n_cam = np.where((np.sum(n_cam * c_cam, axis=1) < 0)[:, None], -n_cam, n_cam)
            centres[fin, j] = np.where(good[:, None], cam.C + c_cam @ cam.R, np.nan)
            normals[fin, j] = np.where(good[:, None], n_cam @ cam.R, np.nan)
    ok = np.zeros(N, bool)
    ok[fin] = good
    return centres, normals, ok


def light_axis(cam: Camera, centre_B: np.ndarray, light_uv: np.ndarray, depth_ft: float
               ) -> np.ndarray:
    """Unit body axes (..., 3) that put a light depth_ft along them from centres_B (..., 3)
    onto pixels light_uv (..., 2): the far intersection of the light's ray with the sphere
    of radius depth_ft about the centre (the light is forward of the base, away from the
    camera); NaN where the ray misses the sphere."""
    d = cam.rays(np.asarray(light_uv, float))
    oc = cam.C - np.asarray(centre_B, float)
    b = np.sum(d * oc, axis=-1)
    disc = b * b - (np.sum(oc * oc, axis=-1) - depth_ft**2)
    with np.errstate(invalid="ignore"):
        s = np.where(disc >= 0, -b + np.sqrt(disc), np.nan)
    P = cam.C + s[..., None] * d
    return (P - centre_B) / depth_ft


def plane_point(cam: Camera, uv: np.ndarray, centre_B: np.ndarray, normal_B: np.ndarray
                ) -> np.ndarray:
    """Where the rays through pixels uv (..., 2) meet the planes through centre_B with
    normal_B (..., 3); NaN where a ray runs along its plane."""
    d = cam.rays(np.asarray(uv, float))
    den = np.sum(d * normal_B, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(np.abs(den) < 1e-12, np.nan,
                     np.sum((centre_B - cam.C) * normal_B, axis=-1) / den)
    return cam.C + k[..., None] * d
