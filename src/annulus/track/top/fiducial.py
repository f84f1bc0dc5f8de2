"""The roll fiducial: angle of the black bar on the annulus around the ellipse centre.

Pixel convention: (x, y) = (column, row), origin at the centre of pixel (0, 0), y down.
Angles: `angle_deg` is the image direction atan2(dy, dx) from the outer ellipse's centre to
the bar, in [0, 360) (clockwise on screen, since y points down); `param_rad` is the bar's
parameter angle t on the outer ellipse (see `annulus.track.top.ellipse`), i.e. its angle on the
disc from the major axis under an affine view.

Method: the annulus brightness is sampled along ellipses concentric with the outer edge at
disc radii 4.8-6.2 in (the bar spans 4.5-6.5 in, 0.6 in wide), normalised by its median. The
bar is the dip, dark at every radius, that best matches the bar's angular width; its centre
is the centroid of the dip depth over a window re-centred on it (the blurred bar is
symmetric about its axis, so the centroid is unbiased), with the uncertainty propagated from
the scatter of the profile outside the bar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from annulus.track.order import small_median as median
from annulus.track.top.ellipse import Ellipse

R_OUT_IN = 7.0
BAR_HALF_W_IN = 0.3
BAR_MID_IN = 5.5
COARSE_RADII_IN = (4.9, 5.5, 6.1)
FINE_RADII_IN = (4.8, 5.15, 5.5, 5.85, 6.2)


@dataclass(frozen=True)
class Fiducial:
    """Roll fiducial measurement; falsy when the bar was not found."""

    angle_deg: float = math.nan
    sigma_deg: float = math.nan
    param_rad: float = math.nan
    x_px: float = math.nan
    y_px: float = math.nan
    depth: float = math.nan   # dip depth as a fraction of the annulus brightness

    def __bool__(self) -> bool:
        return math.isfinite(self.angle_deg)


def _sample(image, e: Ellipse, t: np.ndarray, radii_in, dn_scale: float, window):
    """Bilinear samples (len(radii), len(t)) on scaled copies of e; NaN outside window."""
    th = math.radians(e.theta_deg)
    c, s = math.cos(th), math.sin(th)
    f = np.asarray(radii_in, float)[:, None] / R_OUT_IN
    u, v = e.a * f * np.cos(t)[None, :], e.b * f * np.sin(t)[None, :]
    X = (e.cx + c * u - s * v).astype(np.float32)
    Y = (e.cy + s * u + c * v).astype(np.float32)
    x0, x1, y0, y1 = window
    inside = (X >= x0 + 1) & (X <= x1 - 2) & (Y >= y0 + 1) & (Y <= y1 - 2)
    vals = cv2.remap(image, X, Y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    vals = vals.astype(np.float64) / dn_scale
    vals[~inside] = np.nan
    return vals


def _row_medians(v: np.ndarray) -> np.ndarray:
    return np.array([median(np.ascontiguousarray(r)) for r in v])[:, None]


def _param_to_angle(e: Ellipse, t: float) -> float:
    th = math.radians(e.theta_deg)
    return math.atan2(e.b * math.sin(t), e.a * math.cos(t)) + th


def coarse_param(image: np.ndarray, outer: Ellipse, *, dn_scale: float = 1.0,
                 window=None) -> float | None:
    """Parameter angle (rad) of the bar to about a degree, or None if no dip is found."""
    H, W = image.shape[:2]
    window = window or (0, W, 0, H)
    n = int(np.clip(2 * math.pi * outer.a * BAR_MID_IN / R_OUT_IN / 1.0, 180, 1440))
    t = np.linspace(-math.pi, math.pi, n, endpoint=False)
    v = _sample(image, outer, t, COARSE_RADII_IN, dn_scale, window)
    good = np.isfinite(v).all(axis=0)
    if good.sum() < 0.2 * n:
        return None
    ref = _row_medians(v[:, good])
    p = np.full(n, np.nan)
    p[good] = np.max(v[:, good] / ref, axis=0)   # dark at every radius
    half = max(round(math.asin(BAR_HALF_W_IN / BAR_MID_IN) / (2 * math.pi) * n), 1)
    # matched filter: mean over the bar's width against the shoulders beside it
    pp = np.where(np.isfinite(p), p, 1.0)
    ext = np.concatenate([pp[-3 * half:], pp, pp[:3 * half]])
    cs = np.concatenate([[0.0], np.cumsum(ext)])
    k = np.arange(n) + 3 * half
    inner = (cs[k + half + 1] - cs[k - half]) / (2 * half + 1)
    sh = (cs[k + 3 * half + 1] - cs[k + 2 * half] + cs[k - 2 * half + 1] - cs[k - 3 * half]) \
        / (2 * half)
    score = sh - inner
    score[~np.isfinite(p)] = -np.inf
    i = int(np.argmax(score))
    if not score[i] > 0.2:   # the bar (0.05) on white (0.85) dips by ~0.9 when resolved
        return None
    return float(t[i])


def measure_fiducial(image: np.ndarray, outer: Ellipse, *, guess_t: float | None = None,
                     blur_px: float = 1.0, dn_scale: float = 1.0, window=None) -> Fiducial:
    """Sub-degree angle of the roll fiducial.

    Parameters
    ----------
    image : 2-D grey frame.
    outer : fitted outer ellipse (the sampling ellipses are its scaled copies).
    guess_t : coarse parameter angle from `coarse_param` (found here when None).
    blur_px : edge blur (px), sets the centroid window's margin.
    dn_scale : divisor to the 8-bit scale.
    window : (x0, x1, y0, y1) picture region.

    Returns
    -------
    Fiducial
    """
    H, W = image.shape[:2]
    window = window or (0, W, 0, H)
    if guess_t is None:
        guess_t = coarse_param(image, outer, dn_scale=dn_scale, window=window)
        if guess_t is None:
            return Fiducial()
    r_mid = 0.5 * (outer.a + outer.b) * BAR_MID_IN / R_OUT_IN
    half_t = math.asin(BAR_HALF_W_IN / 4.8)             # widest at the smallest radius
    win = half_t + (3.0 * blur_px + 1.5) / r_mid        # dip fully inside the window
    span = win + max(2.0 * half_t, 6.0 / r_mid)         # plus shoulders
    step = min(0.3 / r_mid, math.radians(0.1))
    t = guess_t + np.arange(-span, span + step / 2, step)
    v = _sample(image, outer, t, FINE_RADII_IN, dn_scale, window)
    if np.isnan(v).any():
        return Fiducial()
    tc = guess_t
    for _ in range(4):
        off = np.angle(np.exp(1j * (t - tc)))
        sh = np.abs(off) > win
        if sh.sum() < 6:
            return Fiducial()
        ref = v[:, sh].mean(axis=1, keepdims=True)   # the median only at the end
        depth = 1.0 - np.mean(v / ref, axis=0)
        m = ~sh
        mass = depth[m].sum()
        if not mass > 0:
            return Fiducial()
        tc_new = tc + float((depth[m] * off[m]).sum() / mass)
        if abs(tc_new - tc) < 1e-6:
            tc = tc_new
            break
        tc = tc_new
    off = np.angle(np.exp(1j * (t - tc)))
    sh = np.abs(off) > win
    m = ~sh
    depth = 1.0 - np.mean(v / _row_medians(v[:, sh]), axis=0)
    # samples 0.3 px apart are correlated over about a pixel: count independent ones
    corr = max(1.0, 1.0 / (step * r_mid))
    sd = float(np.std(depth[sh])) * math.sqrt(corr)
    mass = float(depth[m].sum())
    if not mass > 0:
        # no dip against the shoulders' medians (the loop's means can show one they do not)
        return Fiducial()
    sig_t = sd * math.sqrt(float((off[m] ** 2).sum())) / mass
    phi = _param_to_angle(outer, tc)
    dphi = outer.a * outer.b / (outer.a**2 * math.cos(tc) ** 2 + outer.b**2 * math.sin(tc) ** 2)
    th = math.radians(outer.theta_deg)
    f = BAR_MID_IN / R_OUT_IN
    u, vv = outer.a * f * math.cos(tc), outer.b * f * math.sin(tc)
    x = outer.cx + math.cos(th) * u - math.sin(th) * vv
    y = outer.cy + math.sin(th) * u + math.cos(th) * vv
    peak = float(depth[m].max())
    return Fiducial(math.degrees(phi) % 360.0, math.degrees(sig_t * dphi),
                    float(math.atan2(math.sin(tc), math.cos(tc))), x, y, peak)
