"""Subpixel centre of the light seen through the hole of the annulus.

Pixel convention: (x, y) = (column, row), origin at the centre of pixel (0, 0), y down.

Model, fitted to the pixels of a small window inside the hole: a pixel-integrated circular
Gaussian (centre, peak, width) plus a fixed-width halo (4 px, WORLD.md) and a plane for the
dark interior and the edge's blur. Clipped pixels are censored data: they only say that the
model is at or above the clip level, so they cost nothing when the model is above it and
pull it up when it is below; the saturated plateau's boundary then fixes the centre even when
the core is flat. A dust speck on or beside the light is handled in two steps: a grid search
over centres (linear parameters solved by iteratively reweighted least squares with Tukey's
biweight at each node) picks the centre whose model explains most pixels, so the speck's
pixels end up as outliers instead of dragging the start; Levenberg-Marquardt with the same
weights then refines all parameters. The uncertainty is the Gauss-Newton covariance scaled
by the reduced chi-square of the kept pixels (noise model: grain sigma ~ sqrt(brightness));
when pixels carrying more than 30 % of the centre's information (squared model gradient) were
thrown out -- a speck on the light -- the light is flagged `occluded` and the uncertainty is
widened by that share of the spot's radius, so that the frame counts little and can be
checked against its neighbours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numba as nb
import numpy as np
from scipy.special import ndtr

from annulus.track.order import median
from annulus.track.top.ellipse import Ellipse

HALO_SIGMA_PX = 4.0
SQRT_2PI = math.sqrt(2 * math.pi)
NPAR = 8   # x0, y0, ln A, s, A_halo, B0, Bx, By
TUKEY_C = 4.685
OCCLUDED = 0.3    # share of the centre's information hidden above which: occluded


@dataclass(frozen=True)
class Light:
    """Light measurement; falsy when no light was found (then `reason` says why)."""

    x_px: float = math.nan
    y_px: float = math.nan
    sigma_x_px: float = math.nan
    sigma_y_px: float = math.nan
    peak_dn: float = math.nan       # fitted peak above the interior, 8-bit DN (may exceed 255)
    width_px: float = math.nan      # fitted Gaussian sigma of the core (blur included)
    saturated: bool = False
    n_pixels: int = 0
    n_rejected: int = 0
    halo_dn: float = 0.0            # fitted halo peak (sigma HALO_SIGMA_PX), 8-bit DN
    occluded: bool = False          # a speck hides part of the core (sigma is widened)
    occluded_fraction: float = 0.0  # share of the centre's information in rejected pixels
    reason: str = ""

    def __bool__(self) -> bool:
        return math.isfinite(self.x_px)

    def render(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """The fitted light (core and halo, no background) at pixels (xs, ys), 8-bit DN."""
        cols = np.asarray(xs, float)
        rows = np.asarray(ys, float)
        gx, _, _ = _axis(cols.ravel(), self.x_px, self.width_px)
        gy, _, _ = _axis(rows.ravel(), self.y_px, self.width_px)
        hx, _ = _halo(cols.ravel(), self.x_px)
        hy, _ = _halo(rows.ravel(), self.y_px)
        halo = max(self.halo_dn, 0.0)
        return (self.peak_dn * gx * gy + halo * hx * hy).reshape(cols.shape)


# --------------------------------------------------------------------------------------------
# compiled model: separable pixel-integrated Gaussian, halo and plane on a window grid

@nb.njit(cache=True)
def _cdf(z):
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


@nb.njit(cache=True)
def _phi(z):
    return math.exp(-0.5 * z * z) / SQRT_2PI


@nb.njit(cache=True)
def _axis(c, x0, s):
    """Pixel-integrated unit-peak Gaussian on pixel centres c, and d/dx0, d/ds."""
    n = c.size
    g = np.empty(n)
    gx = np.empty(n)
    gs = np.empty(n)
    for i in range(n):
        zp, zm = (c[i] + 0.5 - x0) / s, (c[i] - 0.5 - x0) / s
        cp, cm, pp, pm = _cdf(zp), _cdf(zm), _phi(zp), _phi(zm)
        g[i] = SQRT_2PI * s * (cp - cm)
        gx[i] = -SQRT_2PI * (pp - pm)
        gs[i] = SQRT_2PI * ((cp - cm) - (zp * pp - zm * pm))
    return g, gx, gs


@nb.njit(cache=True)
def _halo(c, x0):
    n = c.size
    h = np.empty(n)
    hx = np.empty(n)
    for i in range(n):
        u = c[i] - x0
        h[i] = math.exp(-0.5 * u * u / HALO_SIGMA_PX**2)
        hx[i] = h[i] * u / HALO_SIGMA_PX**2
    return h, hx


@nb.njit(cache=True)
def _eval(p, cols, rows, ic, ir, v, clip, sat, xc, yc, r, J, want_j):
    """Residuals (data - model; censored where clipped) and the model's Jacobian."""
    gxv, gxd, gxs = _axis(cols, p[0], p[3])
    gyv, gyd, gys = _axis(rows, p[1], p[3])
    hxv, hxd = _halo(cols, p[0])
    hyv, hyd = _halo(rows, p[1])
    A = math.exp(min(p[2], 30.0))
    for i in range(ic.size):
        a, b = ic[i], ir[i]
        core = A * gxv[a] * gyv[b]
        halo = hxv[a] * hyv[b]
        dx, dy = cols[a] - xc, rows[b] - yc
        m = p[5] + p[6] * dx + p[7] * dy + core + p[4] * halo
        if clip[i]:
            r[i] = sat - m if m < sat else 0.0
            active = m < sat
        else:
            r[i] = v[i] - m
            active = True
        if want_j:
            if active:
                J[i, 0] = A * gxd[a] * gyv[b] + p[4] * hxd[a] * hyv[b]
                J[i, 1] = A * gxv[a] * gyd[b] + p[4] * hxv[a] * hyd[b]
                J[i, 2] = core
                J[i, 3] = A * (gxs[a] * gyv[b] + gxv[a] * gys[b])
                J[i, 4] = halo
                J[i, 5] = 1.0
                J[i, 6] = dx
                J[i, 7] = dy
            else:
                J[i, :] = 0.0


@nb.njit(cache=True)
def _tukey(r, noise, scale, w):
    for i in range(r.size):
        u = abs(r[i]) / (noise[i] * scale * TUKEY_C)
        w[i] = (1.0 - u * u) ** 2 if u < 1.0 else 0.0


@nb.njit(cache=True)
def _robust_cost(r, noise, scale):
    c = 0.0
    for i in range(r.size):
        z = r[i] / (noise[i] * scale * TUKEY_C)
        c += 1.0 - (1.0 - z * z) ** 3 if abs(z) < 1.0 else 1.0
    return c


@nb.njit(cache=True)
def _linear_fit(p, cols, rows, ic, ir, v, clip, sat, xc, yc, noise, scale, iters):
    """IRLS (Tukey) for the linear parameters (A, A_halo, B0, Bx, By) at fixed centre and
    width, clipped pixels left out of the solve. Started from two amplitudes (the median and
    the upper quantile of data / core shape over the core), since a dark speck on the core
    drags a plain least-squares start down and the weights then follow it. Returns
    (p, robust cost) of the better start."""
    n = ic.size
    gxv, _, _ = _axis(cols, p[0], p[3])
    gyv, _, _ = _axis(rows, p[1], p[3])
    hxv, _ = _halo(cols, p[0])
    hyv, _ = _halo(rows, p[1])
    X = np.zeros((n, 5))
    for i in range(n):
        a, b = ic[i], ir[i]
        X[i, 0] = gxv[a] * gyv[b]
        X[i, 1] = hxv[a] * hyv[b]
        X[i, 2] = 1.0
        X[i, 3] = cols[a] - xc
        X[i, 4] = rows[b] - yc
    ratios = np.empty(n)
    m = 0
    for i in range(n):
        if X[i, 0] > 0.3 and not clip[i]:
            ratios[m] = (v[i] - p[5]) / X[i, 0]
            m += 1
    if m < 3:
        return p, 1e300
    rs = np.sort(ratios[:m])
    best = p.copy()
    best_c = 1e300
    w = np.ones(n)
    r = np.zeros(n)
    for a0 in (rs[m // 2], rs[min(int(0.85 * m), m - 1)]):
        beta = np.array([a0, 0.0, p[5], 0.0, 0.0])
        for it in range(iters + 1):
            for i in range(n):
                mm = 0.0
                for j in range(5):
                    mm += X[i, j] * beta[j]
                if clip[i]:
                    r[i] = sat - mm if mm < sat else 0.0
                else:
                    r[i] = v[i] - mm
            if it == iters:
                break
            _tukey(r, noise, scale, w)
            M = np.zeros((5, 5))
            g = np.zeros(5)
            for i in range(n):
                if clip[i] or w[i] == 0.0:
                    continue
                wi = w[i] / (noise[i] * noise[i])
                for j in range(5):
                    g[j] += wi * X[i, j] * v[i]
                    for k in range(5):
                        M[j, k] += wi * X[i, j] * X[i, k]
            for j in range(5):
                M[j, j] += 1e-9 * (1.0 + M[j, j])
            beta = np.linalg.solve(M, g)
        c = _robust_cost(r, noise, scale)
        if c < best_c and beta[0] > 0.0:
            best_c = c
            best = p.copy()
            best[2] = math.log(beta[0])
            best[4], best[5], best[6], best[7] = max(beta[1], 0.0), beta[2], beta[3], beta[4]
    return best, best_c


@nb.njit(cache=True, nogil=True)   # (nogil: the reader thread decodes meanwhile)
def _grid_start(p0, cols, rows, ic, ir, v, clip, sat, xc, yc, noise, scale, widths):
    """Best start over centres around p0 and widths: the robust cost of the linear fit at
    each node of a 1-px grid (+-2 px) for every width, then of a 0.25-px grid about the best."""
    best = p0.copy()
    best_c = 1e300
    for s in widths:
        for i in range(-2, 3):
            for j in range(-2, 3):
                q = p0.copy()
                q[0] += i
                q[1] += j
                q[3] = s
                q, c = _linear_fit(q, cols, rows, ic, ir, v, clip, sat, xc, yc, noise, scale,
                                   3)
                if c < best_c:
                    best_c = c
                    best = q
    centre = best.copy()
    for i in range(-2, 3):
        for j in range(-2, 3):
            if i == 0 and j == 0:
                continue
            q = centre.copy()
            q[0] += 0.25 * i
            q[1] += 0.25 * j
            q, c = _linear_fit(q, cols, rows, ic, ir, v, clip, sat, xc, yc, noise, scale, 3)
            if c < best_c:
                best_c = c
                best = q
    return best


@nb.njit(cache=True, nogil=True)
def _cost_at(p, cols, rows, ic, ir, v, clip, sat, xc, yc, noise, scale):
    r = np.empty(ic.size)
    J = np.empty((1, NPAR))
    _eval(p, cols, rows, ic, ir, v, clip, sat, xc, yc, r, J, False)
    return _robust_cost(r, noise, scale)


@nb.njit(cache=True, nogil=True)
def _occlusion(p, w, cols, rows, ic, ir, v, clip, sat, xc, yc, noise, scale):
    """Share of the centre's information (squared model gradient over noise) in the pixels
    with zero robust weight. Where the model is above the clip level a pixel carries no
    position information (it would read saturated) whether or not a speck covers it."""
    n = ic.size
    r = np.empty(n)
    J = np.empty((n, NPAR))
    _eval(p, cols, rows, ic, ir, v, clip, sat, xc, yc, r, J, False)
    clip2 = clip.copy()
    for i in range(n):
        if not clip[i] and v[i] - r[i] >= sat:
            clip2[i] = True
    _eval(p, cols, rows, ic, ir, v, clip2, sat, xc, yc, r, J, True)
    tot = 0.0
    lost = 0.0
    for i in range(n):
        q = (J[i, 0] ** 2 + J[i, 1] ** 2) / (noise[i] * noise[i])
        tot += q
        if w[i] == 0.0:
            lost += q
    return lost / max(tot, 1e-12)


@nb.njit(cache=True, nogil=True)
def _lm(p0, cols, rows, ic, ir, v, clip, sat, xc, yc, noise, scale, iters):
    """Levenberg-Marquardt with Tukey weights. Returns (p, cov, weights)."""
    n = ic.size
    p = p0.copy()
    r = np.empty(n)
    rt = np.empty(n)
    J = np.empty((n, NPAR))
    w = np.ones(n)
    lam = 1e-2
    A = np.zeros((NPAR, NPAR))
    for it in range(iters):
        _eval(p, cols, rows, ic, ir, v, clip, sat, xc, yc, r, J, True)
        _tukey(r, noise, scale, w)
        c0 = 0.0
        A[:] = 0.0
        g = np.zeros(NPAR)
        for i in range(n):
            wi = w[i] / (noise[i] * noise[i])
            if wi == 0.0:
                continue
            c0 += wi * r[i] * r[i]
            for a in range(NPAR):
                g[a] += wi * J[i, a] * r[i]
                for b in range(a, NPAR):
                    A[a, b] += wi * J[i, a] * J[i, b]
        for a in range(NPAR):
            for b in range(a):
                A[a, b] = A[b, a]
        done = False
        for _ in range(10):
            M = A.copy()
            for a in range(NPAR):
                M[a, a] = A[a, a] * (1.0 + lam) + 1e-9
            step = np.linalg.solve(M, g)
            step[0] = min(max(step[0], -1.0), 1.0)
            step[1] = min(max(step[1], -1.0), 1.0)
            q = p + step
            q[3] = min(max(q[3], 0.4), 6.0)
            _eval(q, cols, rows, ic, ir, v, clip, sat, xc, yc, rt, J, False)
            c1 = 0.0
            for i in range(n):
                c1 += w[i] * (rt[i] / noise[i]) ** 2
            if c1 <= c0:
                p = q
                lam = max(lam / 3.0, 1e-7)
                done = abs(step[0]) < 1e-6 and abs(step[1]) < 1e-6
                break
            lam *= 5.0
        else:
            done = True
        if done and it > 3:
            break
    _eval(p, cols, rows, ic, ir, v, clip, sat, xc, yc, r, J, True)
    chi = 0.0
    nu = 0
    A[:] = 0.0
    for i in range(n):
        wi = w[i] / (noise[i] * noise[i])
        if w[i] > 0:
            chi += wi * r[i] * r[i]
            nu += 1
        for a in range(NPAR):
            for b in range(NPAR):
                A[a, b] += wi * J[i, a] * J[i, b]
    for a in range(NPAR):
        A[a, a] += 1e-9
    cov = np.linalg.inv(A) * max(chi / max(nu - NPAR, 1), 1.0)
    return p, cov, w


# --------------------------------------------------------------------------------------------

def _peak(sm: np.ndarray, thresh: float, guess_rc):
    """Brightest smoothed pixel above thresh, or the local maximum nearest to guess_rc."""
    if guess_rc is None:
        iy, ix = np.unravel_index(int(np.argmax(sm)), sm.shape)
        return (int(iy), int(ix)) if sm[iy, ix] > thresh else None
    peaks = (sm >= cv2.dilate(sm, np.ones((3, 3), np.uint8))) & (sm > thresh)
    py, px = np.nonzero(peaks)
    if px.size == 0:
        return None
    k = int(np.argmin((px - guess_rc[1]) ** 2 + (py - guess_rc[0]) ** 2))
    return int(py[k]), int(px[k])


def edge_step(d: np.ndarray, s: float) -> np.ndarray:
    """The edge profile of `annulus.track.top.ellipse` (a step blurred by the unit pixel box and
    a Gaussian of width s): 0 inside, 1 outside, at signed distances d (px)."""
    s = max(s, 0.05)

    def psi(z):
        return z * ndtr(z) + np.exp(-0.5 * z * z) / SQRT_2PI

    return s * (psi((d + 0.5) / s) - psi((d - 0.5) / s))


def measure_light(image: np.ndarray, inner: Ellipse, *, edge_blur_px: float = 1.0,
                  interior_dn: float | None = None, white_dn: float | None = None,
                  dn_scale: float = 1.0, sat_dn: float = 255.0, guess=None,
                  grain_dn: float = 4.0) -> Light:
    """Centre of the light inside the inner ellipse of the annulus.

    Parameters
    ----------
    image : 2-D grey frame.
    inner : fitted inner ellipse (edge of the dark interior).
    edge_blur_px : fitted edge blur; pixels this close to the inner edge are left out.
    interior_dn, white_dn : levels of the interior and the annulus (8-bit scale), for the
        detection threshold. Given both, the inner edge's blurred step (width edge_blur_px)
        is taken out of the data, so the fit may come closer to the edge.
    dn_scale : divisor to the 8-bit scale; sat_dn: clip level on that scale.
    guess : (x, y) expected position (e.g. last frame's); the nearest bright peak is used.
    grain_dn : grain sigma at full white for the noise model (WORLD.md: up to 4 DN).

    Returns
    -------
    Light
    """
    H, W = image.shape[:2]
    edge_known = interior_dn is not None and white_dn is not None
    margin = 0.7 + (1.5 if edge_known else 2.0) * math.hypot(edge_blur_px, 0.3)
    # the light is seen within ~0.7 of the hole's radius (5-in depth at 30 deg, plus an
    # offset bulb): a large hole need not be searched to its edge
    margin = max(margin, 0.22 * inner.b - 8.0)
    ea, eb = inner.a - margin, inner.b - margin
    if eb < 1.5:
        return Light(reason="hole too small")
    r = max(ea, eb)
    x0, x1 = max(int(inner.cx - r), 0), min(int(inner.cx + r) + 2, W)
    y0, y1 = max(int(inner.cy - r), 0), min(int(inner.cy + r) + 2, H)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return Light(reason="hole outside picture")
    roi = image[y0:y1, x0:x1].astype(np.float32) / np.float32(dn_scale)
    usable = np.zeros(roi.shape, np.uint8)
    cv2.ellipse(usable, (round((inner.cx - x0) * 16), round((inner.cy - y0) * 16)),
                (round(ea * 16), round(eb * 16)), inner.theta_deg, 0, 360, 1, -1,
                cv2.LINE_8, 4)
    usable = usable.astype(bool)
    if usable.sum() < 9:
        return Light(reason="hole too small")
    # the search keeps clear of the edge's blur; the fit may come closer when the edge's
    # profile is known and taken out of the data
    search = usable
    if edge_known:
        m2 = 0.5 * math.hypot(edge_blur_px, 0.3) + 0.7
        search = np.zeros(roi.shape, np.uint8)
        cv2.ellipse(search, (round((inner.cx - x0) * 16),
                             round((inner.cy - y0) * 16)),
                    (round(max(ea - m2, 0.5) * 16), round(max(eb - m2, 0.5) * 16)),
                    inner.theta_deg, 0, 360, 1, -1, cv2.LINE_8, 4)
        search = search.astype(bool)
        if not search.any():
            search = usable
    base = median(roi[usable]) if interior_dn is None else float(interior_dn)
    sm = cv2.GaussianBlur(roi, (0, 0), 1.0)
    # a vertical scratch across the hole is bright in whole columns; the light is not
    col = np.where(search, sm, np.nan)[::4]
    good_col = np.isfinite(col).sum(axis=0) >= 3
    colmed = np.zeros(sm.shape[1], np.float32)
    if good_col.any():
        c = col[:, good_col]
        c = np.where(np.isfinite(c), c, np.float32(base))
        colmed[good_col] = np.median(c, axis=0) - base
    sm = sm - np.clip(colmed, 0, None)[None, :]
    sm[~search] = -np.inf
    contrast = (white_dn - base) if white_dn is not None else 100.0
    g_rc = None if guess is None else (guess[1] - y0, guess[0] - x0)
    pk = _peak(sm, base + max(8.0, 0.08 * contrast), g_rc)
    if pk is None:
        return Light(reason="no light")
    iy, ix = pk
    # the saturated plateau around the peak sets the window size and the start
    clipped = roi >= sat_dn - 0.26
    k = 8
    wy0, wx0 = max(iy - k, 0), max(ix - k, 0)
    sub = clipped[wy0:iy + k + 1, wx0:ix + k + 1]
    n_sat = 0
    cy0, cx0 = float(iy), float(ix)
    if sub.any():
        _nlab, lab = cv2.connectedComponents(sub.astype(np.uint8), connectivity=8)
        near = lab[max(iy - wy0 - 2, 0):iy - wy0 + 3, max(ix - wx0 - 2, 0):ix - wx0 + 3]
        ids = np.unique(near[near > 0])
        if ids.size:
            sy, sx = np.nonzero(np.isin(lab, ids))
            n_sat = int(sy.size)
            cy0, cx0 = float(sy.mean() + wy0), float(sx.mean() + wx0)
    r_sat = math.sqrt(n_sat / math.pi)
    rfit = r_sat + 5.0
    hwn = math.ceil(rfit)
    ry0, ry1 = max(round(cy0) - hwn, 0), min(round(cy0) + hwn + 1, roi.shape[0])
    rx0, rx1 = max(round(cx0) - hwn, 0), min(round(cx0) + hwn + 1, roi.shape[1])
    wy, wx = np.mgrid[ry0:ry1, rx0:rx1]
    sel = usable[ry0:ry1, rx0:rx1] & ((wx - cx0) ** 2 + (wy - cy0) ** 2 <= rfit * rfit)
    if sel.sum() < 12:
        return Light(reason="too few pixels")
    ir, ic = np.nonzero(sel)
    cols = np.arange(rx0, rx1, dtype=np.float64) + x0
    rows = np.arange(ry0, ry1, dtype=np.float64) + y0
    v = roi[ry0:ry1, rx0:rx1][sel].astype(np.float64)
    if edge_known:   # the annulus's blurred edge, known from the inner-edge fit
        dd, _ = inner.distance(wx[sel] + x0, wy[sel] + y0)
        v = v - (white_dn - interior_dn) * edge_step(dd, edge_blur_px)
    clip = clipped[ry0:ry1, rx0:rx1][sel]
    noise = np.sqrt(0.5**2 + grain_dn**2 * np.clip(v, 0, None) / 255.0)
    xc, yc = cx0 + x0, cy0 + y0
    # width from the fall-off just outside the plateau (or a typical value)
    s0 = 1.3
    if n_sat:
        rr = np.hypot(wx - cx0, wy - cy0)
        ring = sel & ~clipped[ry0:ry1, rx0:rx1] & (rr > r_sat + 0.8) & (rr < r_sat + 2.2)
        if ring.sum() >= 4:
            r2 = float(np.median(rr[ring]))
            v2 = float(np.median(roi[ry0:ry1, rx0:rx1][ring])) - base
            ratio = (sat_dn - base) / max(v2, 1.0)
            if ratio > 1.05:
                s0 = float(np.clip(math.sqrt(max(r2**2 - r_sat**2, 0.25)
                                             / (2 * math.log(ratio))), 0.6, 4.0))
        lnA0 = math.log(max(sat_dn - base, 1.0)) + min(r_sat**2 / (2 * s0**2), 25.0)
    else:
        lnA0 = math.log(max(float(roi[iy, ix]) - base, 1.0))
    p0 = np.array([xc, yc, lnA0, s0, 0.0, base, 0.0, 0.0])
    ic64, ir64 = ic.astype(np.int64), ir.astype(np.int64)
    args = (cols, rows, ic64, ir64, v, clip, float(sat_dn), xc, yc, noise, 1.0)
    p, cov, w = _lm(p0, *args, 30)
    good = bool(np.all(np.isfinite(p)) and np.all(np.isfinite(np.diag(cov))))
    if not good or _occlusion(p, w, *args) > 0.1 or not 0.7 < p[3] < 2.4:
        # a speck (many rejected pixels) or a strange width: search for a better start
        widths = np.array([0.9, 1.3, 1.9]) if not n_sat else np.array([s0])
        p2, cov2, w2 = _lm(_grid_start(p0, *args, widths), *args, 30)
        if np.all(np.isfinite(p2)) and np.all(np.isfinite(np.diag(cov2))) and (
                not good or _cost_at(p2, *args) < _cost_at(p, *args)):
            p, cov, w, good = p2, cov2, w2, True
    if not good:
        return Light(reason="fit failed")
    dd, _ = inner.distance(np.array([p[0]]), np.array([p[1]]))
    if not dd[0] < 0 or math.hypot(p[0] - xc, p[1] - yc) > 3.0 + r_sat:
        return Light(reason="fit left the spot")
    if not (2.0 <= p[0] <= W - 3.0 and 2.0 <= p[1] <= H - 3.0) or p[3] > 4.0:
        return Light(reason="no light (edge of picture or too wide)")
    rejected = w == 0
    if math.exp(p[2]) < max(8.0, 0.08 * contrast):
        return Light(reason="no light (too faint)")
    # occlusion: the share of the centre's information (squared model gradient) carried by
    # pixels the robust weights threw out, i.e. hidden by a speck
    occl = _occlusion(p, w, *args)
    if rejected.mean() > 0.5:
        return Light(reason="no light (not a spot)")
    sx, sy = math.sqrt(max(cov[0, 0], 0)), math.sqrt(max(cov[1, 1], 0))
    if occl > OCCLUDED:   # the centre rests on what is left of the spot: widen sigma
        r_rej = math.sqrt(float(rejected.sum()) / math.pi)   # size of the speck
        extra = occl * (max(p[3], r_sat) + r_rej)
        sx, sy = math.hypot(sx, extra), math.hypot(sy, extra)
    return Light(float(p[0]), float(p[1]), sx, sy, float(math.exp(p[2])), float(p[3]),
                 n_sat > 0, int(ic.size), int(rejected.sum()), float(p[4]),
                 occluded=occl > OCCLUDED, occluded_fraction=occl)
