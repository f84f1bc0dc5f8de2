"""Ellipses in the image and the subpixel fit of the annulus's outer and inner edges.

Pixel convention: (x, y) = (column, row), origin at the centre of pixel (0, 0), y down.
An ellipse is (cx, cy, a, b, theta_deg) with semi-axes a >= b and theta_deg the angle of the
major axis from +x toward +y (clockwise on screen, since y points down), in [0, 180) -- the
convention of `annulus.geometry.conic`. Its parameter angle t maps to the point
c + R(theta) (a cos t, b sin t); for a circle seen in orthographic projection t is the angle
on the disc measured from the major axis (the line of nodes).

The fit (`fit_edge`): the pixels in a band about a guess ellipse are grouped into short
angular sectors (about 3 px of arc; beyond `max_sectors`, alternate sectors and, on a large
ellipse, alternate rows are skipped). In each sector the pixel values against their signed
distance to the guess are fitted with a step blurred by the unit pixel box and a Gaussian
(free levels, position and width, and on the outer edge a background slope for the floor
texture), using the pixels themselves rather than interpolated profiles, so every sector
gives one edge point with its own uncertainty. Huber then Tukey weights drop pixels of mesh
lines, dust and a scratch; sectors that lost many pixels, or whose width or contrast is off
the typical one, are dropped whole. The edge points are corrected for the inward shift of a
blurred curved edge ((s^2 + 1/12) kappa / 2) and fitted with an ellipse by iteratively
reweighted Gauss-Newton on their distances (Huber, then Tukey weights). Sectors in `exclude`
(the fiducial bar, a light close to the edge) are never used. Failure is a falsy
`EllipseFit` with a reason, never an exception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numba as nb
import numpy as np

from annulus.track.order import small_median as median

SQRT_2PI = math.sqrt(2.0 * math.pi)
MAX_REJECTED = 0.2   # sectors that lost more of their pixels to the robust weights are dropped


@dataclass(frozen=True)
class Ellipse:
    """An ellipse in pixels; see the module docstring for the conventions."""

    cx: float
    cy: float
    a: float
    b: float
    theta_deg: float

    @classmethod
    def normalized(cls, cx: float, cy: float, a: float, b: float, theta_deg: float) -> Ellipse:
        """Build with a >= b > 0 and theta in [0, 180)."""
        a, b = abs(float(a)), abs(float(b))
        if b > a:
            a, b, theta_deg = b, a, theta_deg + 90.0
        return cls(float(cx), float(cy), a, b, float(theta_deg) % 180.0)

    def scaled(self, f: float) -> Ellipse:
        return replace(self, a=self.a * f, b=self.b * f)

    @property
    def perimeter(self) -> float:
        a, b = self.a, self.b  # Ramanujan's approximation
        h = ((a - b) / (a + b)) ** 2
        return math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))

    def to_frame(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Coordinates (u along the major axis, v along the minor) of pixel points."""
        th = math.radians(self.theta_deg)
        c, s = math.cos(th), math.sin(th)
        dx = np.asarray(x, float) - self.cx
        dy = np.asarray(y, float) - self.cy
        return c * dx + s * dy, -s * dx + c * dy

    def point(self, t) -> tuple[np.ndarray, np.ndarray]:
        th = math.radians(self.theta_deg)
        c, s = math.cos(th), math.sin(th)
        u, v = self.a * np.cos(t), self.b * np.sin(t)
        return self.cx + c * u - s * v, self.cy + s * u + c * v

    def normal(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Outward unit normal at parameter t."""
        th = math.radians(self.theta_deg)
        c, s = math.cos(th), math.sin(th)
        nu, nv = np.cos(t) / self.a, np.sin(t) / self.b
        n = np.hypot(nu, nv)
        nu, nv = nu / n, nv / n
        return c * nu - s * nv, s * nu + c * nv

    def curvature(self, t) -> np.ndarray:
        a, b = self.a, self.b
        return a * b / (a * a * np.sin(t) ** 2 + b * b * np.cos(t) ** 2) ** 1.5

    def distance(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (px, positive outside) and parameter angle of points.

        The distance is (rho - 1) / |grad rho| with rho = sqrt(u^2/a^2 + v^2/b^2): exact for a
        circle and first-order exact at the curve for an ellipse.
        """
        u, v = self.to_frame(x, y)
        ua, vb = u / self.a, v / self.b
        rho = np.hypot(ua, vb)
        g = np.hypot(ua / self.a, vb / self.b)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(g > 0, (rho - 1.0) * rho / np.where(g > 0, g, 1.0), -self.b)
        return d, np.arctan2(vb, ua)

    def param_of_direction(self, phi_rad: float) -> float:
        """Parameter angle t of the point seen from the centre in image direction phi."""
        th = math.radians(self.theta_deg)
        return math.atan2(math.sin(phi_rad - th) / self.b, math.cos(phi_rad - th) / self.a)

    def direction_of_param(self, t: float) -> float:
        """Image direction (rad, atan2(dy, dx)) from the centre to the point at parameter t."""
        x, y = self.point(t)
        return math.atan2(float(y) - self.cy, float(x) - self.cx)


@dataclass(frozen=True)
class EllipseFit:
    """Result of `fit_edge`; falsy when the fit failed (then `reason` says why).

    sigma: 1-sigma uncertainties of (cx, cy, a, b, theta_deg) from the residual scatter.
    edge_width_px: median fitted erf width of the edge (lens blur and pixel together).
    arc_fraction: fraction of the parameter circle covered by the sectors used.
    levels: median (dark, bright) DN on the two sides of the edge.
    rejected: when the arc was too short, the ellipse that was fitted anyway (a guess).
    """

    ellipse: Ellipse | None
    sigma: tuple[float, float, float, float, float] = (math.nan,) * 5
    rms_px: float = math.nan
    n_points: int = 0
    n_used: int = 0
    edge_width_px: float = math.nan
    arc_fraction: float = 0.0
    levels: tuple[float, float] = (math.nan, math.nan)
    reason: str = ""
    points: np.ndarray | None = field(default=None, repr=False, compare=False)
    rejected: Ellipse | None = None   # the fit refused for too short an arc (a guess only)

    def __bool__(self) -> bool:
        return self.ellipse is not None


# --------------------------------------------------------------------------------------------
# compiled kernels: band sampling, per-sector step fits, ellipse residuals

@nb.njit(cache=True)
def _solve_spd(A, b):
    """Solve A x = b for a small symmetric positive-definite A (Cholesky); NaN if not SPD."""
    n = b.size
    Lm = np.zeros((n, n))
    x = np.empty(n)
    for i in range(n):
        for j in range(i + 1):
            acc = A[i, j]
            for k in range(j):
                acc -= Lm[i, k] * Lm[j, k]
            if i == j:
                if acc <= 0.0:
                    x[:] = np.nan
                    return x
                Lm[i, i] = math.sqrt(acc)
            else:
                Lm[i, j] = acc / Lm[j, j]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= Lm[i, k] * x[k]
        x[i] = acc / Lm[i, i]
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for k in range(i + 1, n):
            acc -= Lm[k, i] * x[k]
        x[i] = acc / Lm[i, i]
    return x


@nb.njit(cache=True)
def _row_span(dy, A, B, c, s):
    """x-offsets (lo, hi) where row dy crosses the ellipse (A, B, angle); lo > hi if it misses."""
    al = c * c / (A * A) + s * s / (B * B)
    be = dy * c * s * (1.0 / (A * A) - 1.0 / (B * B))
    ga = dy * dy * (s * s / (A * A) + c * c / (B * B)) - 1.0
    disc = be * be - al * ga
    if disc < 0.0:
        return 1.0, -1.0
    r = math.sqrt(disc)
    return (-be - r) / al, (-be + r) / al


@nb.njit(cache=True, nogil=True)   # (nogil: the reader thread decodes meanwhile)
def _band_samples(img, dn_scale, cx, cy, a, b, th, dlo, dhi, x0, x1, y0, y1, nsec_all,
                  stride, excl, row_step):
    """Pixels at signed distance dlo..dhi from the ellipse in every `stride`-th sector and
    every `row_step`-th row, sorted by sector.

    Returns x, y, d, t, value, per-sector start index, count and mean parameter angle.
    """
    c, s = math.cos(th), math.sin(th)
    A, B = a + dhi + 1.5, b + dhi + 1.5
    Ai, Bi = a + dlo - 1.5, b + dlo - 1.5
    r = max(A, B)
    ylo = max(math.floor(cy - r), y0)
    yhi = min(math.ceil(cy + r) + 1, y1)
    cap = int(math.pi * (A * B - max(Ai, 0.0) * max(Bi, 0.0)) + 8.0 * (A + B) + 64)
    xs = np.empty(cap, np.int64)
    ys = np.empty(cap, np.int64)
    ds = np.empty(cap)
    ts = np.empty(cap)
    ss = np.empty(cap, np.int64)
    n = 0
    inv2pi = 1.0 / (2.0 * math.pi)
    nsec = (nsec_all + stride - 1) // stride
    for y in range(ylo, yhi):
        if y % row_step != 0:
            continue
        dy = y - cy
        lo, hi = _row_span(dy, A, B, c, s)
        if lo > hi:
            continue
        hlo, hhi = 1.0, -1.0
        if Ai > 0.0 and Bi > 0.0:
            hlo, hhi = _row_span(dy, Ai, Bi, c, s)
        xa = max(math.ceil(cx + lo), x0)
        xb = min(math.floor(cx + hi), x1 - 1)
        ha, hb = xb + 1, xb
        if hlo < hhi:  # pixels strictly inside the inner offset ellipse are skipped
            ha, hb = math.floor(cx + hlo) + 1, math.ceil(cx + hhi) - 1
        x = xa
        while x <= xb:
            if ha <= x <= hb:
                x = hb + 1
                continue
            dx = x - cx
            x += 1
            u = c * dx + s * dy
            v = -s * dx + c * dy
            ua, vb = u / a, v / b
            t = math.atan2(vb, ua)
            k = int((t + math.pi) * inv2pi * nsec_all)
            if k >= nsec_all:
                k = 0
            if k % stride != 0:
                continue
            rho = math.sqrt(ua * ua + vb * vb)
            g = math.sqrt((ua / a) ** 2 + (vb / b) ** 2)
            if g <= 0.0:
                continue
            d = (rho - 1.0) * rho / g
            if d < dlo or d > dhi:
                continue
            skip = False
            for j in range(excl.shape[0]):
                dt = (t - excl[j, 0] + math.pi) % (2.0 * math.pi) - math.pi
                if abs(dt) < excl[j, 1]:
                    skip = True
            if skip or n >= cap:
                continue
            xs[n], ys[n], ds[n], ts[n], ss[n] = x - 1, y, d, t, k // stride
            n += 1
    # counting sort by sector
    cnt = np.zeros(nsec, np.int64)
    for i in range(n):
        cnt[ss[i]] += 1
    start = np.zeros(nsec, np.int64)
    for k in range(1, nsec):
        start[k] = start[k - 1] + cnt[k - 1]
    pos = start.copy()
    ox = np.empty(n, np.int64)
    oy = np.empty(n, np.int64)
    od = np.empty(n)
    ot = np.empty(n)
    ov = np.empty(n)
    cs = np.zeros(nsec)
    sn = np.zeros(nsec)
    for i in range(n):
        k = ss[i]
        j = pos[k]
        pos[k] += 1
        ox[j], oy[j], od[j], ot[j] = xs[i], ys[i], ds[i], ts[i]
        ov[j] = img[ys[i], xs[i]] / dn_scale
        cs[k] += math.cos(ts[i])
        sn[k] += math.sin(ts[i])
    tc = np.arctan2(sn, cs)
    return ox, oy, od, ot, ov, start, cnt, tc


# tables of the normal pdf, cdf and psi(z) = z cdf(z) + pdf(z) for the step model: linear
# interpolation at step 1/128 is good to 1e-5, well below a DN, and three times faster
_TZ = 10.0
_TSTEP = 1.0 / 128.0
_ZS = np.arange(-_TZ, _TZ + _TSTEP / 2, _TSTEP)
_TAB = np.empty((_ZS.size, 3))
for _i, _z in enumerate(_ZS):
    _c = 0.5 * math.erfc(-_z / math.sqrt(2.0))
    _p = math.exp(-0.5 * _z * _z) / SQRT_2PI
    _TAB[_i] = (_p, _c, _z * _c + _p)


@nb.njit(cache=True, inline="always")
def _lookup(z):
    """(pdf, cdf, psi) at z by table interpolation (NaN reads as far below)."""
    if not z > -_TZ:
        return 0.0, 0.0, 0.0
    if z >= _TZ:
        return 0.0, 1.0, z
    u = (z + _TZ) / _TSTEP
    i = int(u)
    f = u - i
    g = 1.0 - f
    return (g * _TAB[i, 0] + f * _TAB[i + 1, 0], g * _TAB[i, 1] + f * _TAB[i + 1, 1],
            g * _TAB[i, 2] + f * _TAB[i + 1, 2])


@nb.njit(cache=True)
def _model(x, s):
    """Step blurred by the unit pixel box and a Gaussian of width s, its d/dx and d/ds."""
    if x > 0.5 + 6.0 * s:
        return 1.0, 0.0, 0.0
    if x < -0.5 - 6.0 * s:
        return 0.0, 0.0, 0.0
    z1, z2 = (x + 0.5) / s, (x - 0.5) / s
    p1, c1, s1 = _lookup(z1)
    p2, c2, s2 = _lookup(z2)
    return s * (s1 - s2), c1 - c2, p1 - p2


@nb.njit(cache=True, nogil=True)
def _sector_fits(d, val, start, cnt, q, wb, wd, iters, slope_ridge, s_fixed, bg):
    """Fit val = L (r - r_in F) + (L + C) F(x; s) + beta x (1 - F), x = q (d - e), in every
    sector.

    F is the pixel-box-and-Gaussian blurred step (`_model`); r is the known background's
    pattern, `bg` over its sector's mean (the floor and the net's mesh lines from a frame
    without the model, blurred by the lens as the frame is), and r_in its mean on the
    bright side, the part the annulus hides: the frame is the background with the hidden
    part's blur taken out and the annulus's blur put in, so a line beside the edge keeps
    its whole blurred profile (all ones when unknown: a plain step); beta is a background slope on the dark side (floor texture), held near zero
    by the ridge `slope_ridge` (relative to the sample count; 1e9 disables it). s_fixed > 0
    holds the blur width at that value (a narrow band cannot tell it from the plateaus).
    Damped Gauss-Newton, Huber then Tukey weights.

    Returns per-sector arrays e, s, L, C, sigma_e, a validity flag and the fraction of the
    sector's samples the robust weights threw out.
    """
    K = start.size
    e = np.zeros(K)
    s = np.full(K, s_fixed if s_fixed > 0 else 0.7)
    L = np.zeros(K)
    C = np.zeros(K)
    beta = np.zeros(K)
    sig = np.full(K, np.inf)
    ok = np.zeros(K, np.bool_)
    rej = np.zeros(K)
    hw = min(wb, wd)
    r_bg = np.ones(d.size)
    r_in = np.ones(K)
    for k in range(K):
        n0, n = start[k], cnt[k]
        if n < 8:
            continue
        sb = 0.0
        for i in range(n0, n0 + n):
            sb += bg[i]
        if sb > 0.0:
            si = 0.0
            ni = 0
            for i in range(n0, n0 + n):
                r_bg[i] = bg[i] * n / sb
                if q * d[i] > 0.0:
                    si += r_bg[i]
                    ni += 1
            r_in[k] = si / ni if ni > 0 else 1.0
        sl = sh = 0.0
        nl = nh = 0
        for i in range(n0, n0 + n):
            qd = q * d[i]
            if qd < -0.55 * wd:
                sl += val[i] / max(r_bg[i], 0.05)
                nl += 1
            elif qd > 0.55 * wb:
                sh += val[i]
                nh += 1
        if nl < 2 or nh < 2:
            continue
        L[k], C[k] = sl / nl, sh / nh - sl / nl
        if C[k] <= 0.0:
            continue
        fs = 0.0
        for i in range(n0, n0 + n):
            fs += min(max((val[i] - L[k]) / C[k], 0.0), 1.0)
        e[k] = min(max(q * (wb - (wb + wd) * fs / n), -0.6 * hw), 0.6 * hw)
        ok[k] = True
    res = np.zeros(d.size)
    A = np.zeros((5, 5))
    g = np.zeros(5)
    scale = 1e9
    for it in range(iters + 1):
        if it == 2:  # global robust scale of the residuals for the robust weights
            m = 0
            for k in range(K):
                if ok[k]:
                    m += cnt[k]
            if m == 0:
                break
            stp = max(1, m // 1500)
            buf = np.empty(m // stp + 1)
            j = 0
            c = 0
            for k in range(K):
                if ok[k]:
                    for i in range(start[k], start[k] + cnt[k]):
                        if c % stp == 0 and j < buf.size:
                            buf[j] = abs(res[i])
                            j += 1
                        c += 1
            scale = max(1.4826 * np.median(buf[:j]), 0.3)
        for k in range(K):
            if not ok[k]:
                continue
            a00 = a01 = a02 = a03 = a04 = a11 = a12 = a13 = a14 = 0.0
            a22 = a23 = a24 = a33 = a34 = a44 = 0.0
            g0 = g1 = g2 = g3 = g4 = 0.0
            r2 = 0.0
            wsum = 0.0
            Lk, Ck, ek, sk, bk, rik = L[k], C[k], e[k], s[k], beta[k], r_in[k]
            for i in range(start[k], start[k] + cnt[k]):
                x = q * (d[i] - ek)
                F, dF, dFs = _model(x, sk)
                rb = r_bg[i]
                j0 = rb + (1.0 - rik) * F   # d/dL
                cf = Ck + Lk * (1.0 - rik)  # the step's height
                r = val[i] - (Lk * j0 + Ck * F + bk * x * (1.0 - F))
                res[i] = r
                w = 1.0
                if it >= 4:  # Tukey's biweight: drop mesh-line, dust and scratch pixels
                    u = r / (4.685 * scale)
                    w = (1.0 - u * u) ** 2 if abs(u) < 1.0 else 0.0
                elif abs(r) > 2.0 * scale:
                    w = 2.0 * scale / abs(r)
                if it == iters:
                    rej[k] += 1.0 - w
                if w == 0.0:
                    continue
                j1 = F
                j2 = -q * (cf * dF + bk * (1.0 - F - x * dF))
                j3 = (cf - bk * x) * dFs
                j4 = x * (1.0 - F)
                wj0, wj1, wj2, wj3, wj4 = w * j0, w * j1, w * j2, w * j3, w * j4
                a00 += wj0 * j0
                a01 += wj0 * j1
                a02 += wj0 * j2
                a03 += wj0 * j3
                a04 += wj0 * j4
                a11 += wj1 * j1
                a12 += wj1 * j2
                a13 += wj1 * j3
                a14 += wj1 * j4
                a22 += wj2 * j2
                a23 += wj2 * j3
                a24 += wj2 * j4
                a33 += wj3 * j3
                a34 += wj3 * j4
                a44 += wj4 * j4
                g0 += wj0 * r
                g1 += wj1 * r
                g2 += wj2 * r
                g3 += wj3 * r
                g4 += wj4 * r
                r2 += w * r * r
                wsum += w
            A[0, 0], A[0, 1], A[0, 2], A[0, 3], A[0, 4] = a00, a01, a02, a03, a04
            A[1, 1], A[1, 2], A[1, 3], A[1, 4] = a11, a12, a13, a14
            A[2, 2], A[2, 3], A[2, 4], A[3, 3], A[3, 4], A[4, 4] = a22, a23, a24, a33, a34, a44
            for p1 in range(5):
                for p2 in range(p1):
                    A[p1, p2] = A[p2, p1]
                A[p1, p1] = A[p1, p1] * 1.001 + 1e-9
            A[4, 4] += slope_ridge * wsum
            if s_fixed > 0:
                A[3, 3] += 1e12
            g[0], g[1], g[2], g[3], g[4] = g0, g1, g2, g3, g4
            if it == iters:  # final pass: uncertainty of e from the sector's scatter
                rej[k] /= cnt[k]
                unit = np.zeros(5)
                unit[2] = 1.0
                cee = _solve_spd(A, unit)[2]
                s2 = r2 / max(wsum - 5.0, 1.0)
                sig[k] = math.sqrt(cee * s2 + 1e-12) if cee > 0.0 else np.inf
                continue
            step = _solve_spd(A, g)
            if not math.isfinite(step[0]):
                ok[k] = False
                continue
            L[k] += step[0]
            C[k] += step[1]
            e[k] = min(max(e[k] + min(max(step[2], -1.0), 1.0), -hw), hw)
            s[k] = min(max(s[k] + min(max(step[3], -0.5 * s[k]), 0.5 * s[k]), 0.05), hw)
            beta[k] += step[4]
    for k in range(K):
        if ok[k] and not (C[k] > 0.0 and abs(e[k]) < hw - 1.0 and math.isfinite(sig[k])):
            ok[k] = False
    return e, s, L, C, sig, ok, rej


@nb.njit(cache=True)
def _resid(p, x, y, out):
    a, b = p[2], p[2] * p[3]
    c, s = math.cos(p[4]), math.sin(p[4])
    for i in range(x.size):
        dx, dy = x[i] - p[0], y[i] - p[1]
        ua, vb = (c * dx + s * dy) / a, (-s * dx + c * dy) / b
        rho = math.sqrt(ua * ua + vb * vb)
        g = math.sqrt((ua / a) ** 2 + (vb / b) ** 2)
        out[i] = (rho - 1.0) * rho / max(g, 1e-12)


@nb.njit(cache=True)
def _resid_jac(p, x, y):
    n = x.size
    r = np.empty(n)
    J = np.empty((n, 5))
    _resid(p, x, y, r)
    tmp = np.empty(n)
    steps = np.array([1e-5 * p[2], 1e-5 * p[2], 1e-5 * p[2], 1e-7, 1e-7])
    for j in range(5):
        q = p.copy()
        q[j] += steps[j]
        _resid(q, x, y, tmp)
        for i in range(n):
            J[i, j] = (tmp[i] - r[i]) / steps[j]
    return r, J


# --------------------------------------------------------------------------------------------
# robust ellipse fit of edge points

def _params(e: Ellipse) -> np.ndarray:
    return np.array([e.cx, e.cy, e.a, e.b / e.a, math.radians(e.theta_deg)])


@nb.njit(cache=True, nogil=True)
def _irls_fit(x, y, base_w, p0, free, iters):
    """IRLS Gauss-Newton on the point distances; returns (p, cov_free, r, w, ok)."""
    p = p0.copy()
    n = x.size
    idx = np.nonzero(free)[0]
    nf = idx.size
    w = base_w.copy()
    A = np.zeros((nf, nf))
    g = np.zeros(nf)
    for it in range(iters):
        r, J = _resid_jac(p, x, y)
        if it >= 1:
            z = np.abs(r) * np.sqrt(base_w)
            sc = max(1.4826 * np.median(z), 1.0)
            for i in range(n):
                u = z[i] / sc
                if it < 4:  # Huber first, Tukey's biweight once near
                    rw = 2.0 / u if u > 2.0 else 1.0
                else:
                    rw = (1.0 - (u / 4.685) ** 2) ** 2 if u < 4.685 else 0.0
                w[i] = base_w[i] * rw
        A[:] = 0.0
        g[:] = 0.0
        for i in range(n):
            if w[i] == 0.0:
                continue
            for a_ in range(nf):
                ja = J[i, idx[a_]]
                g[a_] += w[i] * ja * r[i]
                for b_ in range(nf):
                    A[a_, b_] += w[i] * ja * J[i, idx[b_]]
        for a_ in range(nf):
            A[a_, a_] = A[a_, a_] * (1.0 + 1e-10) + 1e-14
        dpf = _solve_spd(A, g)
        if not np.all(np.isfinite(dpf)):
            return p, A, r, w, False
        lim = 0.25 * p[2]
        big = 0.0
        for a_ in range(nf):
            j = idx[a_]
            st = -dpf[a_]
            if j < 3:
                st = min(max(st, -lim), lim)
                big = max(big, abs(st))
            p[j] += st
        if not (np.all(np.isfinite(p)) and p[2] > 0.0 and p[3] > 0.05):
            return p, A, r, w, False
        if it >= 5 and big < 1e-6:
            break
    r, J = _resid_jac(p, x, y)
    cov = np.zeros((nf, nf))
    for a_ in range(nf):
        unit = np.zeros(nf)
        unit[a_] = 1.0
        cov[:, a_] = _solve_spd(A, unit)
    return p, cov, r, w, True


def fit_points(x: np.ndarray, y: np.ndarray, sigma: np.ndarray, guess: Ellipse,
               free=(True, True, True, True, True), iters: int = 12):
    """Robust Gauss-Newton ellipse fit to points with 1-sigma distances `sigma`.

    Parameters are (cx, cy, a, b/a, theta); `free` fixes some of them (e.g. shape and angle
    taken from the other edge for a short arc). Huber weights for the first iterations, then
    Tukey's biweight (c = 4.685 robust sigmas). Returns (ellipse, cov5, residuals, weights)
    with cov5 the covariance of (cx, cy, a, b, theta_deg) scaled by the reduced chi-square,
    or None when ill-posed.
    """
    free = np.asarray(free, np.bool_)
    nfree = int(free.sum())
    if x.size < nfree + 3:
        return None
    x = np.ascontiguousarray(x, float)
    y = np.ascontiguousarray(y, float)
    base_w = 1.0 / (np.asarray(sigma, float) ** 2 + 0.003**2)
    p, covf, r, w, ok = _irls_fit(x, y, base_w, _params(guess), free, iters)
    n_used = int(np.sum(w > 0))
    if not ok or n_used < nfree + 2 or not np.all(np.isfinite(covf)):
        return None
    red = float(np.sum(w * r * r)) / max(n_used - nfree, 1)
    cov = np.zeros((5, 5))
    cov[np.ix_(free, free)] = covf * red
    T = np.eye(5)  # (cx, cy, a, b/a, theta) -> (cx, cy, a, b, theta_deg)
    T[3, 2], T[3, 3] = p[3], p[2]
    T[4, 4] = math.degrees(1.0)
    cov = T @ cov @ T.T
    a, b = p[2], p[2] * p[3]
    if b > a:  # keep a >= b
        cov = cov[np.ix_([0, 1, 3, 2, 4], [0, 1, 3, 2, 4])]
    return Ellipse.normalized(p[0], p[1], a, b, math.degrees(p[4])), cov, r, w


# --------------------------------------------------------------------------------------------
# the edge fit

def _background_at(background, xs: np.ndarray, ys: np.ndarray, dn_scale: float) -> np.ndarray:
    """The background's level at the samples (8-bit scale); all ones when there is none."""
    if background is None:
        return np.ones(xs.size)
    arr, x0, y0 = background
    h, w = arr.shape
    v = arr[np.clip(ys - y0, 0, h - 1), np.clip(xs - x0, 0, w - 1)]
    return np.maximum(v.astype(np.float64) / dn_scale, 0.5)


def fit_edge(image: np.ndarray, guess: Ellipse, side: str, *, half_width: float,
             dark_width: float | None = None, exclude=(), window=None,
             dn_scale: float = 1.0, passes: int = 2, max_sectors: int = 90,
             min_arc: float = 0.25, free=(True,) * 5,
             shape_from: Ellipse | None = None, slope: bool = False,
             blur_px: float | None = None, background=None) -> EllipseFit:
    """Subpixel fit of one edge of the annulus.

    Parameters
    ----------
    image : 2-D array (uint8, uint16 or float); values are divided by `dn_scale`.
    guess : ellipse within about half_width / 2 of the edge.
    side : "outer" (bright inside: the white -> background edge) or "inner" (bright
        outside: the white -> dark interior edge).
    half_width : width in px of the band sampled on the bright (annulus) side of the guess
        in the first pass.
    dark_width : the same on the dark side (background or interior); default half_width.
    slope : fit a background slope on the dark side of each sector (floor texture) where
        the dark side is 4.5 px or wider.
    blur_px : hold the step's Gaussian width at this value (e.g. the other edge's) instead
        of fitting it per sector.
    background : (array, x0, y0), the dark side's background without the model (the floor
        and the net's mesh lines), aligned with `image` from pixel (x0, y0) on; its pattern
        then shapes each sector's dark level, so a mesh line along the edge does not pull it.
    exclude : iterable of (direction_rad, half_width_rad): sectors about these image
        directions (atan2(dy, dx) from the centre) are never used.
    window : (x0, x1, y0, y1) pixel region that is picture; pixels outside are not used.
    passes : band-sampling passes; each later pass re-centres a narrower band.
    max_sectors : cap on the sectors used (alternate ones are skipped beyond it).
    min_arc : smallest fraction of the parameter circle the used sectors must cover.
    free, shape_from : fix parameters of (cx, cy, a, b/a, theta); a fixed shape and angle
        are taken from `shape_from` (for short arcs).

    Returns
    -------
    EllipseFit
        Falsy on failure, with `reason` set. Never raises on bad image content.

    Notes
    -----
    Each sector's profile model is a step convolved with the pixel's unit box and a
    Gaussian of width s (the lens blur), so the step's total variance is s^2 + 1/12. A
    blurred convex edge's half level lies (s^2 + 1/12) kappa / 2 inward of the true edge
    (kappa the curvature), for the bright convex disc (outer edge) and the dark convex hole
    (inner edge) alike, and that shift is added back before the ellipse fit.
    """
    q = -1.0 if side == "outer" else 1.0
    img = np.ascontiguousarray(image)
    H, W = img.shape[:2]
    if window is None:
        window = (0, W, 0, H)
    x0, x1, y0, y1 = window
    win = (max(x0 + 2, 0), min(x1 - 2, W), max(y0 + 2, 0), min(y1 - 2, H))
    e = guess
    if shape_from is not None:
        e = Ellipse(e.cx, e.cy, e.a, e.a * shape_from.b / shape_from.a, shape_from.theta_deg)
    wb = float(half_width)
    wd = float(dark_width) if dark_width is not None else wb
    fit = EllipseFit(None, reason="no pass")
    for ps in range(passes):
        last = ps == passes - 1
        nsec_all = int(np.clip(e.perimeter / 3.0, 24, 4000))
        cap = max_sectors if last else min(max_sectors, 36)
        # a large ellipse has pixels to spare: every other row, twice the sectors
        row_step = 2 if e.b > (150.0 if last else 60.0) else 1
        stride = max(1, math.ceil(nsec_all / (cap * row_step)))
        dlo, dhi = (-wb, wd) if q < 0 else (-wd, wb)
        # excluded image directions to this pass's parameter angles (widened by a/b)
        excl = np.array([(e.param_of_direction(phi), h * e.a / e.b) for phi, h in exclude],
                        float).reshape(-1, 2)
        xs, ys, d, _t, val, start, cnt, tc = _band_samples(
            img, float(dn_scale), e.cx, e.cy, e.a, e.b, math.radians(e.theta_deg), dlo, dhi,
            win[0], win[1], win[2], win[3], nsec_all, stride, excl, row_step)
        if xs.size < 30:
            return EllipseFit(None, reason="edge outside picture")
        bg = _background_at(background, xs, ys, dn_scale)
        # a background slope only where the dark side is wide enough to tell it from the edge
        ridge = 0.01 if slope and wd >= 4.5 else 1e9
        es, ss, Ls, Cs, sig, ok, rej = _sector_fits(
            d, val, start, cnt, q, wb, wd, 4 if last else 2, ridge,
            float(blur_px) if blur_px is not None else 0.0, bg)
        if ok.sum() < 6:
            return EllipseFit(None, reason="too few edge sectors")
        # reject sectors whose contrast or width is far from the typical one
        cmed = float(median(Cs[ok]))
        smed = float(median(ss[ok]))
        ok &= (Cs > 0.4 * cmed) & (Cs < 2.5 * cmed) & (ss < 2.5 * smed + 0.3)
        if last:
            # a mesh line along the edge or dust on it widens the fitted step: keep the
            # sectors whose width agrees with the typical one
            mad = 1.4826 * float(median(np.abs(ss[ok] - smed)))
            ok &= np.abs(ss - smed) < max(3.0 * mad, 0.06 * smed + 0.02)
            ok &= rej < MAX_REJECTED
        if ok.sum() < 6:
            return EllipseFit(None, reason="too few edge sectors")
        tk, ek, sk = tc[ok], es[ok], sig[ok]
        ek = ek + 0.5 * (smed**2 + 1.0 / 12.0) * e.curvature(tk)
        px, py = e.point(tk)
        nx, ny = e.normal(tk)
        X, Y = px + ek * nx, py + ek * ny
        res = fit_points(X, Y, sk, e, free=free)
        if res is None:
            return EllipseFit(None, reason="ellipse fit failed")
        en, cov, r, w = res
        used = w > 0
        nb_ = min(36, int(ok.size))
        bins = np.unique(np.floor((tk[used] + math.pi) / (2 * math.pi) * nb_).astype(int))
        arc = bins.size / nb_
        fit = EllipseFit(
            en, tuple(float(math.sqrt(max(cov[i, i], 0.0))) for i in range(5)),
            float(np.sqrt(np.mean(r[used] ** 2))), int(tk.size), int(used.sum()), smed, arc,
            (float(median(Ls[ok])), float(median(Ls[ok] + Cs[ok]))),
            points=np.column_stack([X, Y, used]))
        # excluded sectors (bar, light) do not count against the arc the fit must cover
        excluded = min(float(np.sum(2.0 * excl[:, 1])) / (2 * math.pi), 0.8)
        if arc < min_arc * (1.0 - excluded):
            return replace(fit, ellipse=None, reason="arc too short", rejected=en)
        if abs(en.a - e.a) > max(0.5 * min(wb, wd), 1.0) + 0.2 * e.a:
            return replace(fit, ellipse=None, reason="fit moved too far")
        e = en
        w2 = 2.0 + 3.0 * math.hypot(smed, 0.29)
        wb = float(np.clip(w2, 2.5, wb))
        wd = float(np.clip(max(w2, 4.5), 2.5, wd))
    return fit
