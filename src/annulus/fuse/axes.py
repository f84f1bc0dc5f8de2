"""Per-camera samples of the body's axis and c.g., and local fits onto a common time grid.

The four overhead cameras run on their own clocks, so their frames fall at different instants.
Each camera's per-frame estimates are fitted locally (weighted quadratic in time over a short
window, with outlier rejection) and evaluated on one grid; the grid values are what the
cameras are compared and combined on.

Axis coordinates: the body axis x_b (unit, B) nearly points down, so it is carried as its
gnomonic tilt (a_x, a_y) = (x_b,x, x_b,y) / (-x_b,z): radians for small tilts, smooth and
without wrap (the complex yaw's own coordinates, measured from straight down).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from annulus.world.registry import Model

GOOD = ("ok",)  # partial frames (the annulus cut by the edge) carry errors their sigmas miss


def tilt_of(xb: np.ndarray) -> np.ndarray:
    """Gnomonic tilt (n, 2) of unit axes (n, 3) pointing below the horizon."""
    xb = np.asarray(xb, float)
    return xb[:, :2] / (-xb[:, 2:3])


def axis_of(tilt: np.ndarray) -> np.ndarray:
    """Unit axes (n, 3) from gnomonic tilts (n, 2)."""
    tilt = np.asarray(tilt, float)
    v = np.column_stack([tilt, -np.ones(len(tilt))])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def camera_samples(table: pd.DataFrame, model: Model) -> pd.DataFrame:
    """One top camera's usable frames: t_s, tilt (ax, ay), its 1-sigma (rad), the c.g.'s
    position in B (from the base centre and the axis) and the roll angle.

    The axis is the tracker's own combination of the light's and the ellipses' estimates,
    weighted by their sigmas (`annulus.track.top.geometry.flight_path_angles`)."""
    d = table[table.status.isin(GOOD)]
    nl = d[["nl_x", "nl_y", "nl_z"]].to_numpy(float)
    ne = d[["ne_x", "ne_y", "ne_z"]].to_numpy(float)
    sl, se = d.sig_nl_rad.to_numpy(float), d.sig_ne_rad.to_numpy(float)
    wl = np.where(np.isfinite(sl) & np.all(np.isfinite(nl), 1), 1 / np.maximum(sl, 1e-9)**2, 0)
    we = np.where(np.isfinite(se) & np.all(np.isfinite(ne), 1), 1 / np.maximum(se, 1e-9)**2, 0)
    comb = np.nan_to_num(nl) * wl[:, None] + np.nan_to_num(ne) * we[:, None]
    norm = np.linalg.norm(comb, axis=1, keepdims=True)
    ok = (norm[:, 0] > 0) & np.isfinite(d.t_s.to_numpy(float))
    xb = comb[ok] / norm[ok]
    sig = 1 / np.sqrt(wl[ok] + we[ok])
    base = d[["base_x_ft", "base_y_ft", "base_z_ft"]].to_numpy(float)[ok]
    cg = base + model.cg_to_base_ft * xb
    ok2 = xb[:, 2] < -0.2
    tilt = tilt_of(np.where(ok2[:, None], xb, np.nan))
    # sigma of the gnomonic tilt ~ angle sigma / cos^2(tilt); near vertical ~ the angle's
    sig_t = sig / np.maximum(xb[:, 2] ** 2, 0.04)
    return pd.DataFrame({
        "frame": d.frame.to_numpy()[ok], "t_s": d.t_s.to_numpy(float)[ok],
        "ax": tilt[:, 0], "ay": tilt[:, 1], "sig_a": sig_t,
        "cg_x": cg[:, 0], "cg_y": cg[:, 1], "cg_z": cg[:, 2],
        "roll_deg": d.roll_deg.to_numpy(float)[ok],
    }).dropna(subset=["ax", "ay", "sig_a"]).reset_index(drop=True)


def noise_scale(t: np.ndarray, y: np.ndarray, sig: np.ndarray, half_s: float = 0.05) -> float:
    """How much larger the scatter is than the stated sigmas (n,): robust RMS of normalised
    residuals of y (n,) or (n, k) about a running local fit that leaves each point out
    (> 1 means the sigmas understate it)."""
    if len(t) < 9:
        return 1.0
    sig = np.asarray(sig, float)
    fit, *_ = local_fit(t, y, sig, t, half_s, deg=2, leave_out=True)
    r = (y - fit) / (sig[:, None] if np.ndim(y) == 2 else sig)
    r = r[np.isfinite(r)]
    if len(r) < 5:
        return 1.0
    return float(max(1.4826 * np.median(np.abs(r)), 0.3))


def local_fit(t: np.ndarray, y: np.ndarray, sig: np.ndarray, grid: np.ndarray, half_s: float,
              deg: int = 2, min_pts: int = 4, leave_out: bool = False, reject: float = 4.0,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Weighted local polynomial fit of y(t) (columns of y fitted together) at each grid time.

    Returns (value, sigma, slope, sigma of slope) at the grid times (sigmas in the units
    of `sig`); NaN where fewer than `min_pts` samples
    lie within +-half_s or the grid time is outside the samples' span. Samples whose
    normalised residual exceeds `reject` times the fit's robust scatter are dropped once.
    `leave_out` drops the sample at the grid time itself (grid == t), for residual checks.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    one = y.ndim == 1
    Y = y[:, None] if one else y
    grid = np.asarray(grid, float)
    out = np.full((len(grid), Y.shape[1]), np.nan)
    osig = np.full((len(grid), Y.shape[1]), np.nan)
    slope = np.full((len(grid), Y.shape[1]), np.nan)
    sslope = np.full((len(grid), Y.shape[1]), np.nan)
    order = np.argsort(t)
    t, Y, sig = t[order], Y[order], np.asarray(sig, float)[order]
    lo = np.searchsorted(t, grid - half_s)
    hi = np.searchsorted(t, grid + half_s, side="right")
    for i, g in enumerate(grid):
        idx = np.arange(lo[i], hi[i])
        if leave_out:
            idx = idx[np.abs(t[idx] - g) > 1e-9]
        if len(idx) < min_pts or g < t[idx[0]] - 1e-9 or g > t[idx[-1]] + 1e-9:
            continue
        dt = (t[idx] - g) / half_s
        k = min(deg, len(idx) - 2)
        A = np.vander(dt, k + 1, increasing=True)
        w = 1.0 / sig[idx]
        keep = np.ones(len(idx), bool)
        for _ in range(2):
            Aw = A[keep] * w[keep, None]
            try:
                c, *_ = np.linalg.lstsq(Aw, Y[idx][keep] * w[keep, None], rcond=None)
            except np.linalg.LinAlgError:
                break
            r = (Y[idx] - A @ c) * w[:, None]
            rr = np.sqrt(np.mean(r ** 2, axis=1))
            s = max(1.0, 1.4826 * float(np.median(rr[keep])))
            new = rr < reject * s
            if new.sum() < min_pts or (new == keep).all():
                break
            keep = new
        Aw = A[keep] * w[keep, None]
        try:
            cov = np.linalg.inv(Aw.T @ Aw)
        except np.linalg.LinAlgError:
            continue
        out[i] = c[0]
        osig[i] = math.sqrt(max(cov[0, 0], 0.0))
        if k >= 1:
            slope[i] = c[1] / half_s
            sslope[i] = math.sqrt(max(cov[1, 1], 0.0)) / half_s
    if one:
        return out[:, 0], osig[:, 0], slope[:, 0], sslope[:, 0]
    return out, osig, slope, sslope
