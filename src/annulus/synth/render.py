"""Optical pictures of one camera: what reaches the film during one frame's exposure, in DN
before the film defects (`annulus.synth.film`) and the 8/16-bit scan.

Brightness scale
----------------
A surface of reflectance rho lit by the building's lights exposes the film to
``DN = 255 * rho`` (before flicker, vignetting and grain): annulus 0.85 -> 217 DN, interior
0.04 -> 10 DN, fiducial bar 0.05 -> 13 DN, floor 0.15-0.35 -> 38-89 DN, net rope 0.50 ->
128 DN, side cameras' wall 0.60 -> 153 DN, silhouette 0.10 -> 26 DN.

The model light is a pixel-integrated Gaussian of the clip's sigma (0.8-1.5 px) whose peak is
``255 * (330 ft / range)^2`` DN, plus a halo of sigma 4 px and 2 % of that peak, so it clips at
255 out to about 330 ft (before lens blur). It is drawn only in the sub-exposure samples in
which its line of sight crosses the base plane inside the hole (r < 4 in); it sits
`light_depth_in` behind (forward of) the base plane, so it is seen with parallax.

The release lamp is a pixel-integrated Gaussian, sigma 2 px, at the sidecar's
`release_lamp_ft` point, with peak LAMP_PEAK_DN (170 DN on the floor for top cameras, 90 DN on
the wall for side cameras) times the fraction of the exposure before t = 0.

Motion blur: the frame is the mean of N sub-exposure samples at the midpoints of N equal parts
of the exposure [t_open, t_open + 1/(2 fps)], N chosen so that no marked body point moves more
than 0.4 px between samples. Pixels farther than the motion from every edge are shaded once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtr

from annulus.geometry.camera import Camera
from annulus.synth import kernels
from annulus.synth.scene import IN, Body, BodyStates, base_faces, surface_points_body
from annulus.world.registry import WORLD, CameraSpec

DN_PER_REFLECTANCE = 255.0
LIGHT_SATURATION_RANGE_FT = 330.0
LIGHT_HALO_SIGMA_PX = 4.0
LIGHT_HALO_FRACTION = 0.02
LAMP_SIGMA_PX = 2.0
LAMP_PEAK_DN = {"top": 170.0, "side": 90.0}
NET_LINE_WIDTH_FT = 0.75 / 12.0
NET_REFLECTANCE = 0.50
BG_SUPERSAMPLE = 3
MAX_SAMPLE_STEP_PX = 0.4
MAX_SAMPLES = 96
SIDE_SUPERSAMPLE = 8


def gaussian_patch(img: np.ndarray, x: float, y: float, sigma: float, peak: float,
                   radius: float) -> None:
    """Add a pixel-integrated Gaussian (continuous peak `peak`, so its flux is
    peak 2 pi sigma^2) centred at (x, y) to img, in place."""
    if not (np.isfinite(x) and np.isfinite(y)) or peak == 0.0:
        return
    h, w = img.shape
    u0, u1 = max(int(math.floor(x - radius)), 0), min(int(math.ceil(x + radius)) + 1, w)
    v0, v1 = max(int(math.floor(y - radius)), 0), min(int(math.ceil(y + radius)) + 1, h)
    if u0 >= u1 or v0 >= v1:
        return
    u = np.arange(u0, u1, dtype=float)
    v = np.arange(v0, v1, dtype=float)
    gx = ndtr((u + 0.5 - x) / sigma) - ndtr((u - 0.5 - x) / sigma)
    gy = ndtr((v + 0.5 - y) / sigma) - ndtr((v - 0.5 - y) / sigma)
    flux = peak * 2.0 * math.pi * sigma * sigma
    img[v0:v1, u0:u1] += (flux * np.outer(gy, gx)).astype(np.float32)


@dataclass(frozen=True)
class Exposure:
    """One frame's exposure, s since release."""

    t_open: float
    t_close: float

    @property
    def t_mid(self) -> float:
        return 0.5 * (self.t_open + self.t_close)


class CameraRenderer:
    """Renders the optical picture of one camera (its *true* pose) for any exposure."""

    def __init__(self, spec: CameraSpec, body: Body, light_sigma_px: float,
                 motion_blur: bool = True):
        self.spec = spec
        self.kind = spec.kind
        self.cam = Camera.from_spec(spec)
        self.body = body
        self.light_sigma_px = light_sigma_px
        self.motion_blur = motion_blur
        i = spec.intrinsics
        self.width, self.height = i.width_px, i.height_px
        self.pic_u0, self.pic_u1 = i.picture_columns
        self._bg: np.ndarray | None = None
        w = WORLD
        self.geo = np.array([w.annulus_inner_radius_in, w.annulus_outer_radius_in,
                             0.5 * w.fiducial_width_in, w.fiducial_r0_in, w.fiducial_r1_in,
                             w.annulus_reflectance, w.interior_reflectance,
                             w.fiducial_reflectance])
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        rim = np.stack([np.zeros(16), np.cos(ang), np.sin(ang)], axis=1)
        hw, y0, y1 = self.geo[2], self.geo[3], self.geo[4]
        bar = np.array([[0, y0, -hw], [0, y0, hw], [0, y1, -hw], [0, y1, hw]])
        # points whose image motion bounds the sampling: rims, bar corners, light (body, ft)
        self._marks = np.vstack([rim * w.annulus_outer_radius_in, rim * w.annulus_inner_radius_in,
                                 bar]) * IN
        self._surface = surface_points_body(body.model, look=body.look)
        self.lamp_uv = self.cam.project(np.asarray(spec.marks.release_lamp_ft, float))

    # ------------------------------------------------------------ static background

    @property
    def background(self) -> np.ndarray:
        """The static scene (DN, float32) over all columns (the margin is overwritten later,
        but the picture's gate weave needs the columns next to it)."""
        if self._bg is None:
            c = self.cam
            if self.kind == "top":
                self._bg = kernels.top_background(
                    c.R, c.C, c.f_px, c.cx, c.cy, c.k1, self.width, self.height, 0,
                    BG_SUPERSAMPLE, WORLD.net_height_ft, 0.5 * WORLD.net_size_ft,
                    WORLD.net_mesh_ft, NET_LINE_WIDTH_FT, NET_REFLECTANCE, DN_PER_REFLECTANCE)
            else:
                p0 = np.asarray(self.spec.marks.release_lamp_ft, float)
                n = c.forward.copy()
                n[2] = 0.0
                n /= np.linalg.norm(n)
                e1 = np.array([-n[1], n[0], 0.0])
                self._bg = kernels.wall_background(
                    c.R, c.C, c.f_px, c.cx, c.cy, c.k1, self.width, self.height, 0, p0, n, e1,
                    WORLD.side_wall_reflectance, DN_PER_REFLECTANCE)
                f = self.body.look.wall_texture
                if f != 1.0:
                    lit = np.float32(WORLD.side_wall_reflectance * DN_PER_REFLECTANCE)
                    self._bg = lit + np.float32(f) * (self._bg - lit)
        return self._bg

    # ------------------------------------------------------------ sampling

    def _mark_points(self, s: BodyStates) -> np.ndarray:
        """Image points (n_t, m, 2) of the marked points at the states."""
        c = self.body.base_centre(s)
        if self.kind == "top":
            pts = np.concatenate([self._marks, self.body.light_body_ft[None]], axis=0)
        else:
            pts = self._surface[:: max(1, len(self._surface) // 64)]
        P = c[:, None, :] + np.einsum("nij,mj->nmi", s.R, pts)
        return self.cam.project(P)

    def sample_times(self, exp: Exposure) -> np.ndarray:
        """Sub-exposure sample times (midpoint rule over equal parts of the exposure)."""
        if not self.motion_blur:
            return np.array([exp.t_mid])
        probe = np.linspace(exp.t_open, exp.t_close, 5)
        uv = self._mark_points(self.body.states(probe))
        ok = np.all(np.isfinite(uv), axis=(1, 2))
        m = 40.0  # px: the light's halo and the ROI pads reach this far
        near = (np.isfinite(uv).all(axis=-1) & (uv[..., 0] > -m) & (uv[..., 0] < self.width + m)
                & (uv[..., 1] > -m) & (uv[..., 1] < self.height + m))
        if ok.sum() < 2 or not near.any():
            n = 1
        else:
            uv = uv[ok]
            # path length of each point over the exposure, the largest
            step = np.linalg.norm(np.diff(uv, axis=0), axis=-1).sum(axis=0)
            n = int(min(MAX_SAMPLES, max(1, math.ceil(step.max() / MAX_SAMPLE_STEP_PX))))
        T = exp.t_close - exp.t_open
        return exp.t_open + (np.arange(n) + 0.5) / n * T

    # ------------------------------------------------------------ the picture

    def picture(self, exp: Exposure, light: bool = True, lamp: bool = True) -> np.ndarray:
        """The optical picture (float32 DN, all columns) for one exposure. `light` and `lamp`
        off leave out the model light and the release lamp (for tests)."""
        img = self.background.copy()
        times = self.sample_times(exp)
        s = self.body.states(times)
        if self.kind == "top":
            self._draw_base(img, s)
        else:
            self._draw_silhouette(img, s)
        if lamp:
            self._draw_lamp(img, exp)
        if light and self.kind == "top":
            self._draw_light(img, s)
        return img

    def _roi(self, uv: np.ndarray, pad: float) -> tuple[int, int, int, int] | None:
        uv = uv.reshape(-1, 2)
        if not np.all(np.isfinite(uv)):
            return None
        u0 = max(int(math.floor(uv[:, 0].min() - pad)), 0)
        u1 = min(int(math.ceil(uv[:, 0].max() + pad)) + 1, self.width)
        v0 = max(int(math.floor(uv[:, 1].min() - pad)), 0)
        v1 = min(int(math.ceil(uv[:, 1].max() + pad)) + 1, self.height)
        if u0 >= u1 or v0 >= v1:
            return None
        return u0, u1, v0, v1

    def _draw_base(self, img: np.ndarray, s: BodyStates) -> None:
        c = self.body.base_centre(s)
        n = len(s.t)
        mid = n // 2
        if not base_faces(self.cam, c[mid], s.xb[mid]):
            return
        ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        rim = (WORLD.annulus_outer_radius_in * IN) * (np.cos(ang)[None, :, None] * s.yb[:, None]
                                                       + np.sin(ang)[None, :, None] * s.zb[:, None])
        uv = self.cam.project(c[:, None, :] + rim)
        # a polygon of 48 vertices lies inside the circle by <= r (1 - cos(pi/48)) ~ 0.2 % r
        roi = self._roi(uv, 3.0 + 0.003 * float(np.nanmax(np.ptp(uv[mid], axis=0))))
        if roi is None:
            return
        marks = self._mark_points(s)
        thresh = float(np.max(np.linalg.norm(marks - marks[mid], axis=-1))) + 1.0
        kernels.render_base(img, roi[0], roi[1], roi[2], roi[3], self.cam.R, self.cam.C,
                            self.cam.f_px, self.cam.cx, self.cam.cy, self.cam.k1,
                            np.ascontiguousarray(c), np.ascontiguousarray(s.xb),
                            np.ascontiguousarray(s.yb), np.ascontiguousarray(s.zb), mid, thresh,
                            self.geo, DN_PER_REFLECTANCE)

    def light_samples(self, s: BodyStates) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image position (n, 2), visibility (n,) and range (n,) of the light per sample."""
        c = self.body.base_centre(s)
        L = self.body.light(s)
        C = self.cam.C
        xb = s.xb
        dL = L - C
        nd = np.einsum("ni,ni->n", xb, dL)
        side = np.einsum("ni,ni->n", xb, c - C)  # > 0: camera on the base's side
        with np.errstate(divide="ignore", invalid="ignore"):
            f = side / nd
        P = C + f[:, None] * dL
        rr = np.linalg.norm(P - c, axis=-1) / IN
        vis = (side > 0) & (f > 0) & (f < 1) & (rr < WORLD.annulus_inner_radius_in)
        return self.cam.project(L), vis, np.linalg.norm(dL, axis=-1)

    def _draw_light(self, img: np.ndarray, s: BodyStates) -> None:
        uv, vis, rng = self.light_samples(s)
        n = len(s.t)
        rad = 6.0 * LIGHT_HALO_SIGMA_PX
        for k in range(n):
            if not vis[k]:
                continue
            peak = DN_PER_REFLECTANCE * (LIGHT_SATURATION_RANGE_FT / rng[k]) ** 2 / n
            gaussian_patch(img, uv[k, 0], uv[k, 1], self.light_sigma_px, peak, rad)
            gaussian_patch(img, uv[k, 0], uv[k, 1], LIGHT_HALO_SIGMA_PX,
                           LIGHT_HALO_FRACTION * peak, rad)

    def _draw_lamp(self, img: np.ndarray, exp: Exposure) -> None:
        frac = min(max((0.0 - exp.t_open) / (exp.t_close - exp.t_open), 0.0), 1.0)
        if frac > 0.0:
            gaussian_patch(img, float(self.lamp_uv[0]), float(self.lamp_uv[1]), LAMP_SIGMA_PX,
                           LAMP_PEAK_DN[self.kind] * frac, 5.0 * LAMP_SIGMA_PX)

    def _draw_silhouette(self, img: np.ndarray, s: BodyStates) -> None:
        c = self.body.base_centre(s)
        P = c[:, None, :] + np.einsum("nij,mj->nmi", s.R, self._surface)
        uv = self.cam.project(P)
        look = self.body.look
        roi = self._roi(uv, 2.0 + 8.0 * look.edge_soft_px)
        if roi is None:
            return
        u0, u1, v0, v1 = roi
        n = len(s.t)
        if look.edge_soft_px > 0:
            cov = _soft_coverage(uv, roi, look.edge_soft_px)
        else:
            S = SIDE_SUPERSAMPLE
            cov = np.zeros(((v1 - v0) * S, (u1 - u0) * S), np.float32)
            layer = np.zeros_like(cov, dtype=np.uint8)
            shift = 4
            for k in range(n):
                # supersampled coordinates: sub-pixel centres at u - 0.5 + (i + 0.5)/S
                q = (uv[k] - [u0, v0] + 0.5) * S - 0.5
                hull = cv2.convexHull(np.round(q * (1 << shift)).astype(np.int32))
                layer[:] = 0
                cv2.fillConvexPoly(layer, hull, 1, lineType=cv2.LINE_8, shift=shift)
                cov += layer
            cov = cov.reshape(v1 - v0, S, u1 - u0, S).mean(axis=(1, 3)) / n
        if look.edge_gamma != 1.0:
            cov = np.clip(cov, 0.0, 1.0) ** np.float32(look.edge_gamma)
        sil = DN_PER_REFLECTANCE * WORLD.side_silhouette_reflectance
        roi_img = img[v0:v1, u0:u1]
        roi_img += cov * (sil - roi_img)


def _soft_coverage(uv: np.ndarray, roi: tuple[int, int, int, int], soft_px: float) -> np.ndarray:
    """Mean over the samples (n, m, 2 image points) of a logistic ramp of scale `soft_px` in
    the signed distance of each pixel centre to the points' convex hull (the largest of the
    distances to the edges' lines: exact inside and along the edges)."""
    u0, u1, v0, v1 = roi
    vv, uu = np.mgrid[v0:v1, u0:u1]
    p = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    cov = np.zeros(len(p))
    for k in range(len(uv)):
        h = cv2.convexHull(uv[k].astype(np.float32)).reshape(-1, 2).astype(float)
        e = np.roll(h, -1, axis=0) - h
        area2 = float(np.sum(h[:, 0] * np.roll(h[:, 1], -1) - np.roll(h[:, 0], -1) * h[:, 1]))
        nrm = np.column_stack([e[:, 1], -e[:, 0]]) * (1.0 if area2 > 0 else -1.0)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        d = (p @ nrm.T - np.einsum("ij,ij->i", h, nrm)[None, :]).max(axis=1)
        cov += 0.5 * (1.0 - np.tanh(0.5 * d / soft_px))
    return (cov / len(uv)).reshape(v1 - v0, u1 - u0).astype(np.float32)
