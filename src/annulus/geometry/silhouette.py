"""The model's outline as a side camera sees it: the image of a convex body of revolution.

The body (WORLD.md, "Models"): a cone of the model's half angle from the base (diameter d)
toward the nose, closed by a spherical nose cap of radius 1.75 in tangent to the cone, the
nose `nose_to_base_in` forward of the base plane; a rounded base edge (model3) is a shoulder
arc of radius `edge_radius_in`. The body is convex, so under a pinhole camera its silhouette
is the convex hull of the images of its surface points. Polygon moments (area, centroid) and
clipping to the picture let a measured silhouette be matched to a 3-D position.

Pixels as everywhere: (u, v) = (column, row), origin at the centre of pixel (0, 0).
"""

from __future__ import annotations

import math
from functools import cache

import cv2
import numpy as np

from annulus.geometry.camera import Camera
from annulus.world.registry import Model

NOSE_RADIUS_IN = 1.75
IN_FT = 1.0 / 12.0
N_AZ = 72   # surface points round the axis (`surface_points`' grid, `around`'s too)


def meridian(model: Model, n: int = 24,
             nose_radius_in: float = NOSE_RADIUS_IN) -> tuple[np.ndarray, np.ndarray]:
    """Meridian points (s, rho), inches: s forward of the base plane along x_b, rho from the
    axis. Base rim (or shoulder arc), cone, spherical nose cap, nose tip."""
    th = math.radians(model.half_angle_deg)
    rb = model.d_in / 2.0
    sc = model.nose_to_base_in - nose_radius_in  # nose sphere centre
    e = model.edge_radius_in
    pts: list[tuple[float, float]] = []
    s_cone0 = 0.0
    if e > 0:
        for a in np.linspace(math.pi, math.pi / 2 - th, n):
            pts.append((e + e * math.cos(a), rb - e + e * math.sin(a)))
        s_cone0 = e + e * math.sin(th)
    else:
        pts.append((0.0, rb))
    s_t = sc + nose_radius_in * math.sin(th)
    for s in np.linspace(s_cone0, s_t, n):
        pts.append((s, max(rb - s * math.tan(th), 0.0)))
    for a in np.linspace(math.pi / 2 - th, 0.0, n):
        pts.append((sc + nose_radius_in * math.cos(a), nose_radius_in * math.sin(a)))
    P = np.array(pts)
    return P[:, 0], P[:, 1]


@cache
def _surface(model: Model, n_az: int) -> np.ndarray:
    s, rho = meridian(model)
    az = np.linspace(0.0, 2 * math.pi, n_az, endpoint=False)
    pts = np.empty((len(s), n_az, 3))
    pts[..., 0] = s[:, None]
    pts[..., 1] = rho[:, None] * np.cos(az)[None, :]
    pts[..., 2] = rho[:, None] * np.sin(az)[None, :]
    out = pts.reshape(-1, 3) * IN_FT
    out.setflags(write=False)
    return out


def surface_points(model: Model, n_az: int = N_AZ) -> np.ndarray:
    """Surface points (m, 3), ft, in body axes (x_b, y_b, z_b) about the base centre."""
    return _surface(model, n_az)


def body_frame(xb: np.ndarray) -> np.ndarray:
    """Columns x_b, y, z: any right-handed frame with first axis x_b (the body is round)."""
    xb = np.asarray(xb, float) / np.linalg.norm(xb)
    ref = np.array([1.0, 0.0, 0.0]) if abs(xb[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(xb, ref)
    y /= np.linalg.norm(y)
    return np.column_stack([xb, y, np.cross(xb, y)])


def outline(cam: Camera, model: Model, cg_ft: np.ndarray, xb: np.ndarray) -> np.ndarray:
    """Silhouette polygon (k, 2) px, counter-clockwise in (u, v), of the body with its c.g. at
    `cg_ft` and its axis along `xb` (unit, B)."""
    return outline_among(cam, model, cg_ft, xb)[0]


def outline_among(cam: Camera, model: Model, cg_ft: np.ndarray, xb: np.ndarray,
                  among: np.ndarray | None = None, frame: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """`outline`'s polygon and the indices of the surface points at its vertices, the hull
    taken over the points `among` (indices into `surface_points`; None: all); `frame`:
    `body_frame(xb)`, where already made."""
    pts = surface_points(model)
    idx = np.arange(len(pts)) if among is None else among
    base = np.asarray(cg_ft, float) - model.cg_to_base_ft * np.asarray(xb, float)
    uv = cam.project(base + pts[idx] @ (body_frame(xb) if frame is None else frame).T)
    ok = np.all(np.isfinite(uv), axis=1)
    uv, idx = uv[ok], idx[ok]
    if len(uv) < 3:
        return np.empty((0, 2)), np.empty(0, int)
    k = cv2.convexHull(uv.astype(np.float32), returnPoints=False).ravel()
    return uv[k].astype(np.float32).astype(float), idx[k]


def around(model: Model, idx: np.ndarray, reach: int = 2, n_az: int = N_AZ) -> np.ndarray:
    """The surface points within `reach` steps of `idx` along the meridian and round the
    axis (`surface_points`' grid): where a hull's vertices can move to when the body moves
    by a small fraction of a pixel."""
    n = len(surface_points(model, n_az))
    i, j = np.divmod(np.asarray(idx, int), n_az)
    d = np.arange(-reach, reach + 1)
    ii = np.clip(i[:, None, None] + d[None, :, None], 0, n // n_az - 1)
    jj = (j[:, None, None] + d[None, None, :]) % n_az
    near = np.zeros(n, bool)
    near[(ii * n_az + jj).ravel()] = True
    return np.flatnonzero(near)


def moments(poly: np.ndarray) -> tuple[float, float, float]:
    """(area, centroid u, centroid v) of a simple polygon (shoelace); area >= 0."""
    if len(poly) < 3:
        return 0.0, math.nan, math.nan
    x, y = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cr = x * y1 - x1 * y
    a = 0.5 * cr.sum()
    if abs(a) < 1e-12:
        return 0.0, math.nan, math.nan
    cx = ((x + x1) * cr).sum() / (6 * a)
    cy = ((y + y1) * cr).sum() / (6 * a)
    return abs(a), float(cx), float(cy)


def clip_rect(poly: np.ndarray, u0: float, u1: float, v0: float, v1: float) -> np.ndarray:
    """The part of a convex polygon inside u0 <= u <= u1, v0 <= v <= v1 (Sutherland-Hodgman)."""
    out = [tuple(p) for p in poly]
    for axis, lim, keep_above in ((0, u0, True), (0, u1, False), (1, v0, True), (1, v1, False)):
        if not out:
            break
        src, out = out, []
        for i, p in enumerate(src):
            q = src[i - 1]
            pin = p[axis] >= lim if keep_above else p[axis] <= lim
            qin = q[axis] >= lim if keep_above else q[axis] <= lim
            if pin != qin:
                f = (lim - q[axis]) / (p[axis] - q[axis])
                out.append((q[0] + f * (p[0] - q[0]), q[1] + f * (p[1] - q[1])))
            if pin:
                out.append(p)
    return np.array(out, float).reshape(-1, 2)
