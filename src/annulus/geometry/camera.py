"""Pinhole camera with one radial term, posed by position, look-at point and image-up.

Conventions (docs/conventions.md): pixel (u, v) = (column, row) with the origin at the centre of
pixel (0, 0), v growing downward. Camera axes: z forward along the line of sight, y toward
increasing rows, x = y × z toward increasing columns. Distortion per WORLD.md:
x_d = x_u (1 + k1 r²), r² = x_u² + y_u² with x_u = X/Z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from annulus.world.registry import CameraSpec, Pose


def look_at_rotation(pose: Pose) -> np.ndarray:
    """Rows are the camera's x, y, z axes in B (so R @ (P - C) gives camera coordinates)."""
    c = np.asarray(pose.position_ft, float)
    f = np.asarray(pose.look_at_ft, float) - c
    n = np.linalg.norm(f)
    if n == 0:
        raise ValueError("pose: look_at_ft equals position_ft")
    z = f / n
    up = np.asarray(pose.image_up, float)
    up = up - up.dot(z) * z
    nu = np.linalg.norm(up)
    if nu < 1e-9:
        raise ValueError("pose: image_up is parallel to the line of sight")
    y = -up / nu
    x = np.cross(y, z)
    return np.vstack([x, y, z])


@dataclass(frozen=True)
class Camera:
    R: np.ndarray          # 3x3, B -> camera
    C: np.ndarray          # camera centre in B, ft
    f_px: float
    cx: float
    cy: float
    k1: float
    width: int
    height: int

    @classmethod
    def from_spec(cls, spec: CameraSpec) -> Camera:
        i = spec.intrinsics
        return cls(R=look_at_rotation(spec.pose), C=np.asarray(spec.pose.position_ft, float),
                   f_px=i.focal_px, cx=i.principal_point_px[0], cy=i.principal_point_px[1],
                   k1=i.radial_k1, width=i.width_px, height=i.height_px)

    def to_camera(self, P: np.ndarray) -> np.ndarray:
        """Points (..., 3) in B to camera coordinates (..., 3)."""
        return (np.asarray(P, float) - self.C) @ self.R.T

    def project(self, P: np.ndarray) -> np.ndarray:
        """Points (..., 3) in B to pixels (..., 2). Points behind the camera give NaN."""
        Xc = self.to_camera(P)
        z = Xc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xu = np.where(z > 0, Xc[..., 0] / z, np.nan)
            yu = np.where(z > 0, Xc[..., 1] / z, np.nan)
        s = 1.0 + self.k1 * (xu * xu + yu * yu)
        return np.stack([self.cx + self.f_px * xu * s, self.cy + self.f_px * yu * s], axis=-1)

    def normalized(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) to undistorted normalized coordinates (..., 2)."""
        uv = np.asarray(uv, float)
        xd = (uv[..., 0] - self.cx) / self.f_px
        yd = (uv[..., 1] - self.cy) / self.f_px
        if self.k1 == 0.0:
            return np.stack([xd, yd], axis=-1)
        rd = np.hypot(xd, yd)
        ru = rd.copy()
        for _ in range(20):  # Newton on ru (1 + k1 ru²) = rd
            g = ru * (1 + self.k1 * ru * ru) - rd
            ru = ru - g / (1 + 3 * self.k1 * ru * ru)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(rd > 0, ru / rd, 1.0)
        return np.stack([xd * s, yd * s], axis=-1)

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) to unit ray directions in B (..., 3)."""
        n = self.normalized(uv)
        d = np.concatenate([n, np.ones(n.shape[:-1] + (1,))], axis=-1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d @ self.R

    @property
    def forward(self) -> np.ndarray:
        return self.R[2]
