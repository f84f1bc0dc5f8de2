"""Synthetic top-camera images of the model's base at known subpixel geometry, in the manner of
trackpy's ``artificial.py``, plus the film defects of WORLD.md, for testing the tracker.

Pixel convention: (x, y) = (column, row), origin at the centre of pixel (0, 0), y down.
Images are float64 DN on the 8-bit scale (255 = white clip) until `quantize`.

The base is drawn by area coverage: pixels farther than one pixel from every edge are shaded
once; the others are split into ``supersample`` x ``supersample`` subpixels, each covered by
the linear ramp clamp(0.5 - d / w, 0, 1) of its signed distance d to the edge (w the
subpixel's width along the edge normal). The ramp is odd about the edge, so the drawn edge
sits where the geometry says to well below 0.005 px (tests/test_track_artificial.py compares
the drawn areas and centroids with the exact ones). The light is integrated over each pixel
exactly (differences of erf) and hidden by the annulus where it lies outside the hole.

Drawing truth is independent of the measurement code: only the `Ellipse` record is shared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtr

from annulus.track.top.ellipse import Ellipse

EXPOSURE_DN = 235.0          # DN of reflectance 1.0 at the picture centre
WHITE, INTERIOR, BAR = 0.85, 0.04, 0.05   # reflectances (WORLD.md base markings)
R_IN, R_OUT, BAR_R0, BAR_R1, BAR_HALF_W = 4.0, 7.0, 4.5, 6.5, 0.3  # inches
SHAPE = (752, 1024)          # rows, columns of a scanned frame
PICTURE_COLUMNS = (24, 1024)


@dataclass(frozen=True)
class BaseScene:
    """Geometry and photometry of one drawn base.

    bar_angle_deg is the image direction (atan2(dy, dx), deg) of the fiducial bar's axis seen
    from the outer ellipse's centre. light_peak_dn may exceed 255 (the light then saturates).
    """

    outer: Ellipse
    inner: Ellipse
    bar_angle_deg: float
    light_x: float | None = None
    light_y: float | None = None
    light_sigma_px: float = 1.0
    light_peak_dn: float = 600.0
    halo_sigma_px: float = 4.0
    halo_peak_dn: float = 8.0
    exposure_dn: float = EXPOSURE_DN

    @property
    def bar_param_rad(self) -> float:
        """Parameter angle t (on the outer ellipse) of the bar's axis."""
        o = self.outer
        th = math.radians(o.theta_deg)
        phi = math.radians(self.bar_angle_deg)
        return math.atan2(math.sin(phi - th) / o.b, math.cos(phi - th) / o.a)


def tilted_base(cx: float, cy: float, diameter_px: float, tilt_deg: float, theta_deg: float,
                bar_angle_deg: float = 30.0, light_offset_px=(0.0, 0.0),
                inner_offset_px=(0.0, 0.0), light: bool = True, **kw) -> BaseScene:
    """A base of outer diameter `diameter_px` tilted by `tilt_deg` (b/a = cos tilt).

    The inner ellipse is the outer one scaled by 4/7 and moved by `inner_offset_px` (perspective
    moves the images of concentric circles' centres apart); the light sits at the inner
    centre plus `light_offset_px` (no light when `light` is false). Extra keywords go to
    `BaseScene`.
    """
    a = 0.5 * diameter_px
    outer = Ellipse(cx, cy, a, a * math.cos(math.radians(tilt_deg)), theta_deg % 180.0)
    inner = Ellipse(cx + inner_offset_px[0], cy + inner_offset_px[1], a * R_IN / R_OUT,
                    outer.b * R_IN / R_OUT, outer.theta_deg)
    if not light:
        return BaseScene(outer, inner, bar_angle_deg, None, None, **kw)
    return BaseScene(outer, inner, bar_angle_deg, inner.cx + light_offset_px[0],
                     inner.cy + light_offset_px[1], **kw)


# --------------------------------------------------------------------------------------------
# coverage

def _sub_offsets(n: int) -> np.ndarray:
    return (np.arange(n) + 0.5) / n - 0.5


def _ellipse_sd(e: Ellipse, x: np.ndarray, y: np.ndarray):
    """Signed distance (first order, exact sign) and unit normal of points to an ellipse."""
    th = math.radians(e.theta_deg)
    c, s = math.cos(th), math.sin(th)
    dx, dy = x - e.cx, y - e.cy
    u, v = c * dx + s * dy, -s * dx + c * dy
    F = (u / e.a) ** 2 + (v / e.b) ** 2 - 1.0
    gu, gv = 2 * u / e.a**2, 2 * v / e.b**2
    gn = np.maximum(np.hypot(gu, gv), 1e-12)
    # Newton-corrected distance along the gradient: solve F(p - d n) = 0 to second order
    d1 = F / gn
    nu, nv = gu / gn, gv / gn
    curv = 2 * ((nu / e.a) ** 2 + (nv / e.b) ** 2)   # d^2 F / d d^2 along n
    disc = np.maximum(gn * gn - 2 * curv * F, 0.0)
    d = np.where(np.abs(F) < 0.5, 2 * F / (gn + np.sqrt(disc)), d1)
    return d, c * nu - s * nv, s * nu + c * nv


def _poly_sd(poly: np.ndarray, x: np.ndarray, y: np.ndarray):
    """Signed distance (max over edges; positive outside) to a convex polygon, and normal."""
    best = np.full(x.shape, -np.inf)
    bnx = np.zeros(x.shape)
    bny = np.zeros(x.shape)
    area2 = 0.0
    m = len(poly)
    for i in range(m):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % m]
        area2 += x1 * y2 - x2 * y1
    sgn = 1.0 if area2 > 0 else -1.0
    for i in range(m):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % m]
        ex, ey = x2 - x1, y2 - y1
        ln = math.hypot(ex, ey)
        nx, ny = sgn * ey / ln, -sgn * ex / ln    # outward normal
        dd = (x - x1) * nx + (y - y1) * ny
        better = dd > best
        best = np.where(better, dd, best)
        bnx = np.where(better, nx, bnx)
        bny = np.where(better, ny, bny)
    return best, bnx, bny


def _coverage(sd, xs: np.ndarray, ys: np.ndarray, n: int) -> np.ndarray:
    """Area coverage of pixels (xs, ys) by the region sd < 0, supersampled n x n in the band."""
    d, _, _ = sd(xs, ys)
    cov = (d < 0).astype(float)
    band = np.abs(d) < 1.0
    if n > 0 and band.any():
        o = _sub_offsets(n)
        ox, oy = np.meshgrid(o, o)
        sx = xs[band][:, None] + ox.ravel()[None, :]
        sy = ys[band][:, None] + oy.ravel()[None, :]
        ds, nx, ny = sd(sx, sy)
        w = (np.abs(nx) + np.abs(ny)) / n   # subpixel width along the normal
        cov[band] = np.clip(0.5 - ds / w, 0.0, 1.0).mean(axis=1)
    return cov


def bar_polygon(scene: BaseScene) -> np.ndarray:
    """Image corners of the fiducial bar: the disc rectangle mapped by the outer ellipse."""
    o = scene.outer
    t = scene.bar_param_rad
    ax = np.array([math.cos(t), math.sin(t)])
    pr = np.array([-math.sin(t), math.cos(t)])
    corners = [r * ax + h * pr for r, h in ((BAR_R0, -BAR_HALF_W), (BAR_R1, -BAR_HALF_W),
                                            (BAR_R1, BAR_HALF_W), (BAR_R0, BAR_HALF_W))]
    th = math.radians(o.theta_deg)
    c, s = math.cos(th), math.sin(th)
    out = []
    for u, v in corners:
        u, v = u / R_OUT * o.a, v / R_OUT * o.b
        out.append((o.cx + c * u - s * v, o.cy + s * u + c * v))
    return np.array(out)


def bar_midpoint(scene: BaseScene) -> tuple[float, float]:
    """Image point of the bar's axis at radius 5.5 in (the middle of the bar)."""
    return tuple(bar_polygon(scene).mean(axis=0))


# --------------------------------------------------------------------------------------------
# drawing

def floor_texture(shape=SHAPE, seed: int = 0, lo: float = 0.15, hi: float = 0.35,
                  ft_px: float = 45.0, mesh_period_px: float | None = 45.0,
                  mesh_width_px: float = 1.5, mesh_angle_deg: float = 8.0,
                  mesh_reflectance: float = 0.38) -> np.ndarray:
    """Background reflectance: floor texture in [lo, hi] and the net's 1-ft mesh lines.

    The texture has octaves of 9, 2.3, 0.6 and 0.15 ft (weights 0.45, 0.30, 0.17, 0.08, as
    the project's renderer uses) at `ft_px` pixels per foot; the mesh has period
    `mesh_period_px` and lines `mesh_width_px` wide (box-filtered stripes).
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    n = np.zeros(shape)
    for size_ft, wt in ((9.0, 0.45), (2.3, 0.30), (0.6, 0.17), (0.15, 0.08)):
        cell = max(size_ft * ft_px, 2.0)
        gh, gw = int(h / cell) + 3, int(w / cell) + 3
        g = rng.uniform(-1, 1, (gh, gw)).astype(np.float32)
        up = cv2.resize(g, (math.ceil(gw * cell), math.ceil(gh * cell)),
                        interpolation=cv2.INTER_CUBIC)
        n += wt * up[:h, :w]
    n = np.clip(1.6 * n, -1.0, 1.0)
    refl = 0.5 * (lo + hi) + 0.5 * (hi - lo) * n
    if mesh_period_px:
        yy, xx = np.mgrid[0:h, 0:w].astype(float)
        th = math.radians(mesh_angle_deg)
        off = rng.uniform(0, mesh_period_px, 2)
        for k, ang in enumerate((th, th + math.pi / 2)):
            p = xx * math.cos(ang) + yy * math.sin(ang) + off[k]
            dist = np.abs((p / mesh_period_px - np.floor(p / mesh_period_px + 0.5))
                          * mesh_period_px)
            cov = np.clip(0.5 * mesh_width_px + 0.5 - dist, 0.0, 1.0)
            refl = refl * (1 - cov) + mesh_reflectance * cov
    return refl


def draw_base(scene: BaseScene, shape=SHAPE, background: np.ndarray | float = 0.25,
              supersample: int = 8, out: np.ndarray | None = None) -> np.ndarray:
    """Draw the base over a background (reflectance array or constant); DN, float64."""
    h, w = shape
    if out is None:
        bg = np.broadcast_to(np.asarray(background, float), shape)
        img = bg * scene.exposure_dn
    else:
        img = out
    o = scene.outer
    r = o.a + 2.0
    x0, x1 = max(int(o.cx - r), 0), min(int(o.cx + r) + 2, w)
    y0, y1 = max(int(o.cy - r), 0), min(int(o.cy + r) + 2, h)
    if x1 <= x0 or y1 <= y0:
        return img
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(float)
    xs, ys = xx.ravel(), yy.ravel()
    c_out = _coverage(lambda x, y: _ellipse_sd(o, x, y), xs, ys, supersample)
    c_in = _coverage(lambda x, y: _ellipse_sd(scene.inner, x, y), xs, ys, supersample)
    poly = bar_polygon(scene)
    c_bar = _coverage(lambda x, y: _poly_sd(poly, x, y), xs, ys, supersample)
    c_bar = np.minimum(c_bar, 1.0 - c_in)
    base = WHITE * (1 - c_in - c_bar) + INTERIOR * c_in + BAR * c_bar
    roi = img[y0:y1, x0:x1].ravel().copy()
    roi = roi * (1 - c_out) + c_out * base * scene.exposure_dn
    if scene.light_x is not None:
        light = (_gauss_pix(xs, ys, scene.light_x, scene.light_y, scene.light_sigma_px,
                            scene.light_peak_dn)
                 + _gauss_pix(xs, ys, scene.light_x, scene.light_y, scene.halo_sigma_px,
                              scene.halo_peak_dn))
        roi = roi + light * c_in   # the light is seen only through the hole
    img = np.array(img, float, copy=out is None)
    img[y0:y1, x0:x1] = roi.reshape(y1 - y0, x1 - x0)
    return img


def _gauss_pix(xs, ys, x0, y0, sigma, peak):
    """Pixel-integrated circular Gaussian of peak `peak` (the continuous function's maximum)."""
    k = sigma * math.sqrt(2 * math.pi)
    gx = (ndtr((xs + 0.5 - x0) / sigma) - ndtr((xs - 0.5 - x0) / sigma)) * k
    gy = (ndtr((ys + 0.5 - y0) / sigma) - ndtr((ys - 0.5 - y0) / sigma)) * k
    return peak * gx * gy


# --------------------------------------------------------------------------------------------
# film defects (WORLD.md), in the order they act

def lens_blur(img: np.ndarray, sigma_px: float) -> np.ndarray:
    if sigma_px <= 0:
        return img
    return cv2.GaussianBlur(img, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)


def motion_blur(img: np.ndarray, length_px: float, angle_deg: float = 0.0) -> np.ndarray:
    """Uniform linear smear of `length_px` along `angle_deg` (image direction)."""
    if length_px <= 0:
        return img
    n = math.ceil(length_px) * 4 + 1
    k = np.zeros((n, n))
    c = n // 2
    for s in np.linspace(-length_px / 2, length_px / 2, 8 * n):
        k[round(c + s * math.sin(math.radians(angle_deg))),
          round(c + s * math.cos(math.radians(angle_deg)))] += 1
    return cv2.filter2D(img, -1, k / k.sum(), borderType=cv2.BORDER_REFLECT)


def vignetting(img: np.ndarray, strength: float = 0.15, centre=(524.0, 376.0)) -> np.ndarray:
    h, w = img.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    r2 = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2
    rc2 = max((cx - centre[0]) ** 2 + (cy - centre[1]) ** 2
              for cx in (0, w - 1) for cy in (0, h - 1))
    return img * (1.0 - strength * r2 / rc2)


def flicker(img: np.ndarray, gain: float) -> np.ndarray:
    return img * gain


def grain(img: np.ndarray, rng: np.random.Generator, sigma_dn: float = 4.0) -> np.ndarray:
    """Additive grain of `sigma_dn` at full white, scaled with sqrt(brightness)."""
    s = sigma_dn * np.sqrt(np.clip(img, 0, None) / 255.0)
    return img + rng.standard_normal(img.shape) * s


def dust(img: np.ndarray, specks) -> np.ndarray:
    """Specks (x, y, radius_px, level_dn[, opacity[, axis_ratio, angle_deg]]): anti-aliased
    elliptical discs blended toward level_dn (WORLD.md: radius 1-4 px, dark or bright)."""
    img = img.copy()
    h, w = img.shape
    for sp in specks:
        x, y, r, level = sp[:4]
        opacity = sp[4] if len(sp) > 4 else 1.0
        q = sp[5] if len(sp) > 5 else 1.0
        ang = sp[6] if len(sp) > 6 else 0.0
        x0, x1 = max(int(x - r - 2), 0), min(int(x + r + 3), w)
        y0, y1 = max(int(y - r - 2), 0), min(int(y + r + 3), h)
        yy, xx = np.mgrid[y0:y1, x0:x1].astype(float)
        e = Ellipse(x, y, r, r * q, ang)
        c = _coverage(lambda px, py, e=e: _ellipse_sd(e, px, py), xx.ravel(), yy.ravel(), 4)
        c = c.reshape(xx.shape) * opacity
        img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - c) + level * c
    return img


def scratch(img: np.ndarray, x: float, width_px: float = 2.0, amplitude_dn: float = 40.0,
            drift_px_per_row: float = 0.0) -> np.ndarray:
    """A vertical scratch: +-amplitude over a `width_px` stripe centred at column x."""
    h, w = img.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    dist = np.abs(xx - (x + drift_px_per_row * (yy - h / 2)))
    cov = np.clip(0.5 * width_px + 0.5 - dist, 0.0, 1.0)
    return img + amplitude_dn * cov


def film_margin(img: np.ndarray, columns: int = 24, box=(2, 40, 22, 60),
                lamp_on: bool = True, level_dn: float = 12.0) -> np.ndarray:
    """Film margin left of the picture, with the timing-lamp box lit or dark."""
    img = img.copy()
    img[:, :columns] = level_dn
    if lamp_on:
        x0, y0, x1, y1 = box
        img[y0:y1, x0:x1] = 250.0
    return img


def quantize(img: np.ndarray, bits: int = 8) -> np.ndarray:
    """Round to 8- or 16-bit DN with clipping (16-bit is the 8-bit scale times 257)."""
    if bits == 8:
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.clip(np.rint(img * 257.0), 0, 65535).astype(np.uint16)


def all_defects(img: np.ndarray, seed: int, *, blur_px: float = 1.2, grain_dn: float = 4.0,
                vignette: float = 0.15, gain: float = 1.03, specks=(),
                scratch_x: float | None = None, motion_px: float = 0.0) -> np.ndarray:
    """Apply every defect at the given sizes (float DN in, float DN out), in the order of
    WORLD.md's film: blur, vignetting, flicker, then dust and scratch on the film, grain."""
    rng = np.random.default_rng(seed)
    img = motion_blur(img, motion_px, 30.0)
    img = lens_blur(img, blur_px)
    img = vignetting(img, vignette)
    img = flicker(img, gain)
    img = dust(img, specks)
    if scratch_x is not None:
        img = scratch(img, scratch_x, 2.0, 40.0, drift_px_per_row=0.01)
    return grain(img, rng, grain_dn)
