"""Compiled per-pixel kernels of the renderer: the static backgrounds (floor and net for the top
cameras, the far wall for the side cameras) and the base disc by exact perspective.

Every kernel casts the ray of pixel (u, v) (origin at the centre of pixel (0, 0)) through the
same pinhole-plus-k1 model as `annulus.geometry.camera.Camera`: undistorted normalized
coordinates (x_u, y_u) from x_d = x_u (1 + k1 r²), direction d = R^T (x_u, y_u, 1) in B.

The base disc is anti-aliased with signed distances: each edge is a level set f = f0 of a body
coordinate (radius, or y_b / z_b for the fiducial bar) on the base plane; the signed distance in
pixels is (f - f0) / |grad_uv f| with the gradient from the ray's exact Jacobian at the pixel
centre, and the pixel's coverage is the linear ramp clamp(0.5 - s, 0, 1). The ramp is odd about
the edge, so the rendered edge sits exactly where the ray meets the edge; only the ramp's width
uses the linearisation (the distortion's derivative is left out of it).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _undistort(u, v, f, cx, cy, k1):
    xd = (u - cx) / f
    yd = (v - cy) / f
    if k1 == 0.0:
        return xd, yd
    rd = math.sqrt(xd * xd + yd * yd)
    if rd == 0.0:
        return xd, yd
    ru = rd
    for _ in range(20):
        g = ru * (1.0 + k1 * ru * ru) - rd
        ru -= g / (1.0 + 3.0 * k1 * ru * ru)
    s = ru / rd
    return xd * s, yd * s


@nb.njit(cache=True, inline="always")
def _clamp01(x):
    return 0.0 if x < 0.0 else (min(x, 1.0))


@nb.njit(cache=True, inline="always")
def _hash(ix, iy, salt):
    h = (ix * 374761393 + iy * 668265263 + salt * 1442695041) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return (h & 0xFFFFFF) / 8388607.5 - 1.0  # [-1, 1]


@nb.njit(cache=True)
def value_noise(x, y, salt):
    """Smooth value noise in [-1, 1] with unit lattice spacing."""
    fx = math.floor(x)
    fy = math.floor(y)
    ix = int(fx)
    iy = int(fy)
    tx = x - fx
    ty = y - fy
    sx = tx * tx * (3.0 - 2.0 * tx)
    sy = ty * ty * (3.0 - 2.0 * ty)
    a = _hash(ix, iy, salt)
    b = _hash(ix + 1, iy, salt)
    c = _hash(ix, iy + 1, salt)
    d = _hash(ix + 1, iy + 1, salt)
    return (a + (b - a) * sx) + ((c + (d - c) * sx) - (a + (b - a) * sx)) * sy


@nb.njit(cache=True)
def floor_reflectance(x, y):
    """The VAB floor's low-contrast texture, reflectance 0.15-0.35 (fixed: the same building
    in every drop). Octaves of 9, 2.3, 0.6 and 0.15 ft."""
    n = (0.45 * value_noise(x / 9.0, y / 9.0, 11) + 0.30 * value_noise(x / 2.3, y / 2.3, 12)
         + 0.17 * value_noise(x / 0.6, y / 0.6, 13) + 0.08 * value_noise(x / 0.15, y / 0.15, 14))
    n = 1.6 * n
    if n > 1.0:
        n = 1.0
    elif n < -1.0:
        n = -1.0
    return 0.25 + 0.10 * n


@nb.njit(cache=True)
def top_background(R, C, f, cx, cy, k1, width, height, u_lo, ss, net_z, net_half, mesh,
                   line_w, net_refl, scale):
    """Floor and net as one camera sees them, DN (float32), supersampled ss x ss per pixel.
    Columns below u_lo (the film margin) are left at 0."""
    out = np.zeros((height, width), np.float32)
    for v in range(height):
        for u in range(u_lo, width):
            acc = 0.0
            for i in range(ss):
                for j in range(ss):
                    uu = u - 0.5 + (j + 0.5) / ss
                    vv = v - 0.5 + (i + 0.5) / ss
                    xn, yn = _undistort(uu, vv, f, cx, cy, k1)
                    dx = R[0, 0] * xn + R[1, 0] * yn + R[2, 0]
                    dy = R[0, 1] * xn + R[1, 1] * yn + R[2, 1]
                    dz = R[0, 2] * xn + R[1, 2] * yn + R[2, 2]
                    val = 0.0
                    if dz < 0.0:
                        t = (net_z - C[2]) / dz
                        px = C[0] + t * dx
                        py = C[1] + t * dy
                        on_net = False
                        if abs(px) <= net_half and abs(py) <= net_half:
                            mx = abs(px / mesh - math.floor(px / mesh + 0.5)) * mesh
                            my = abs(py / mesh - math.floor(py / mesh + 0.5)) * mesh
                            if mx < 0.5 * line_w or my < 0.5 * line_w:
                                on_net = True
                        if on_net:
                            val = net_refl
                        else:
                            t = -C[2] / dz
                            val = floor_reflectance(C[0] + t * dx, C[1] + t * dy)
                    acc += val
            out[v, u] = scale * acc / (ss * ss)
    return out


@nb.njit(cache=True)
def wall_background(R, C, f, cx, cy, k1, width, height, u_lo, p0, n, e1, refl, scale):
    """A lit far wall (plane through p0, normal n; e1 a horizontal direction in it) with a
    faint texture (+-3 %), DN (float32), one ray per pixel centre (the wall is smooth)."""
    out = np.zeros((height, width), np.float32)
    for v in range(height):
        for u in range(u_lo, width):
            xn, yn = _undistort(float(u), float(v), f, cx, cy, k1)
            dx = R[0, 0] * xn + R[1, 0] * yn + R[2, 0]
            dy = R[0, 1] * xn + R[1, 1] * yn + R[2, 1]
            dz = R[0, 2] * xn + R[1, 2] * yn + R[2, 2]
            den = n[0] * dx + n[1] * dy + n[2] * dz
            val = refl
            if den != 0.0:
                t = (n[0] * (p0[0] - C[0]) + n[1] * (p0[1] - C[1]) + n[2] * (p0[2] - C[2])) / den
                if t > 0.0:
                    qx = C[0] + t * dx - p0[0]
                    qy = C[1] + t * dy - p0[1]
                    qz = C[2] + t * dz - p0[2]
                    s = qx * e1[0] + qy * e1[1] + qz * e1[2]
                    nz = (0.7 * value_noise(s / 6.0, qz / 6.0, 21)
                          + 0.3 * value_noise(s / 1.5, qz / 1.5, 22))
                    val = refl * (1.0 + 0.03 * nz)
            out[v, u] = scale * val
    return out


@nb.njit(cache=True, inline="always")
def _shade_base(dx, dy, dz, dux, duy, duz, dvx, dvy, dvz, C, c, n, yb, zb, geo):
    """Coverage of the base disc, its shade (reflectance) and the smallest distance in pixels
    to any edge, for one pixel ray and one body state. geo = (r_in, r_out, bar_half_w,
    bar_y0, bar_y1, refl_annulus, refl_interior, refl_bar), inches."""
    big = 1.0e9
    # the camera must be on the base's side of the base plane (-x_b side)
    side = n[0] * (C[0] - c[0]) + n[1] * (C[1] - c[1]) + n[2] * (C[2] - c[2])
    if side >= 0.0:
        return 0.0, 0.0, big
    nd = n[0] * dx + n[1] * dy + n[2] * dz
    if abs(nd) < 1e-12:
        return 0.0, 0.0, big
    t = -side / nd
    if t <= 0.0:
        return 0.0, 0.0, big
    qx = C[0] + t * dx - c[0]
    qy = C[1] + t * dy - c[1]
    qz = C[2] + t * dz - c[2]
    y = 12.0 * (qx * yb[0] + qy * yb[1] + qz * yb[2])
    z = 12.0 * (qx * zb[0] + qy * zb[1] + qz * zb[2])
    ndu = n[0] * dux + n[1] * duy + n[2] * duz
    ndv = n[0] * dvx + n[1] * dvy + n[2] * dvz
    tu = -t * ndu / nd
    tv = -t * ndv / nd
    pux = tu * dx + t * dux
    puy = tu * dy + t * duy
    puz = tu * dz + t * duz
    pvx = tv * dx + t * dvx
    pvy = tv * dy + t * dvy
    pvz = tv * dz + t * dvz
    yu = 12.0 * (pux * yb[0] + puy * yb[1] + puz * yb[2])
    yv = 12.0 * (pvx * yb[0] + pvy * yb[1] + pvz * yb[2])
    zu = 12.0 * (pux * zb[0] + puy * zb[1] + puz * zb[2])
    zv = 12.0 * (pvx * zb[0] + pvy * zb[1] + pvz * zb[2])
    r = math.sqrt(y * y + z * z)
    r = max(r, 1e-9)
    gu = (y * yu + z * zu) / r
    gv = (y * yv + z * zv) / r
    gr = math.sqrt(gu * gu + gv * gv) + 1e-300
    gy = math.sqrt(yu * yu + yv * yv) + 1e-300
    gz = math.sqrt(zu * zu + zv * zv) + 1e-300
    r_in, r_out, hw, y0, y1 = geo[0], geo[1], geo[2], geo[3], geo[4]
    s_out = (r - r_out) / gr
    s_in = (r_in - r) / gr
    s_z = (abs(z) - hw) / gz
    s_y0 = (y0 - y) / gy
    s_y1 = (y - y1) / gy
    cov = _clamp01(0.5 - s_out)
    ca = _clamp01(0.5 - s_in)
    cb = _clamp01(0.5 - s_z) * _clamp01(0.5 - s_y0) * _clamp01(0.5 - s_y1)
    shade = (1.0 - ca) * geo[6] + ca * (geo[5] + (geo[7] - geo[5]) * cb)
    s_bar = max(s_z, max(s_y0, s_y1))
    dmin = min(abs(s_out), min(abs(s_in), abs(s_bar)))
    return cov, shade, dmin


@nb.njit(cache=True)
def render_base(img, u0, u1, v0, v1, R, C, f, cx, cy, k1, cs, ns, ys, zs, mid, thresh, geo,
                scale):
    """Composite the base disc over img (DN, float32, already holding the background) in the
    region [u0, u1) x [v0, v1), averaging the body states (cs centres, ns = x_b, ys = y_b,
    zs = z_b; one row per sub-exposure sample). A pixel farther than `thresh` px from every
    edge in state `mid` is constant over the exposure and is shaded once."""
    nsamp = cs.shape[0]
    dux = R[0, 0] / f
    duy = R[0, 1] / f
    duz = R[0, 2] / f
    dvx = R[1, 0] / f
    dvy = R[1, 1] / f
    dvz = R[1, 2] / f
    for v in range(v0, v1):
        for u in range(u0, u1):
            xn, yn = _undistort(float(u), float(v), f, cx, cy, k1)
            dx = R[0, 0] * xn + R[1, 0] * yn + R[2, 0]
            dy = R[0, 1] * xn + R[1, 1] * yn + R[2, 1]
            dz = R[0, 2] * xn + R[1, 2] * yn + R[2, 2]
            bg = img[v, u]
            cov, sh, dmin = _shade_base(dx, dy, dz, dux, duy, duz, dvx, dvy, dvz, C,
                                        cs[mid], ns[mid], ys[mid], zs[mid], geo)
            if dmin > thresh or nsamp == 1:
                img[v, u] = cov * sh * scale + (1.0 - cov) * bg
                continue
            acc = 0.0
            for k in range(nsamp):
                cov, sh, dmin = _shade_base(dx, dy, dz, dux, duy, duz, dvx, dvy, dvz, C,
                                            cs[k], ns[k], ys[k], zs[k], geo)
                acc += cov * sh * scale + (1.0 - cov) * bg
            img[v, u] = acc / nsamp
