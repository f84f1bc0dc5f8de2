"""Each top camera's sigmas calibrated against the other cameras.

A clip alone shows only the scatter its series has from frame to frame
(`annulus.track.top.geometry.calibrate_sigma`). Its slowly varying errors (the gate weave's
residual, the background under the outer edge, the light's shape against the pixel grid, the
c.g.'s path that its flight path is taken from) change over tenths of a second, as the body's
motion does, and only another camera can tell them apart. So each camera's own series is
compared with the others' on the fusion grid, per 1-s block (`consensus.error_scales`, a
three-cornered hat: the mean square difference of two cameras is the sum of their variances;
`consensus.hat_variances`), and its per-frame sigmas are raised by one factor per series, fitted
to all its blocks with partners at once. Frames it sees alone and frames that fusion does not
use (partial) keep that factor.

Two series are calibrated, each scaling the sigmas that describe it:
- the complex yaw against the camera's own flight path, alpha_t (cos phase, sin phase) in
  degrees, per component of sigma sigma_alpha_deg: scales sigma_alpha_deg and
  sigma_phase_deg;
- the c.g. across the building's vertical (cg_x_ft, cg_y_ft), per component sigma
  sigma_cg_lateral_ft (its range error tilted by the line of sight included): scales
  sigma_cg_lateral_ft;
- the base centre's line of sight, compared pairwise across both lines of sight (`_rays`),
  which leaves the image position's error, per component sigma sigma_base_px in ft at the
  range: scales sigma_base_px.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pandas as pd

from annulus.fuse.consensus import hat_variances
from annulus.geometry.camera import Camera
from annulus.track.run import ClipTrack

BLOCK_S = 1.0
SERIES = (  # (columns compared, its per-component sigma, the sigmas it scales)
    ("yaw", "sigma_alpha_deg", ("sigma_alpha_deg", "sigma_phase_deg")),
    ("cg", "sigma_cg_lateral_ft", ("sigma_cg_lateral_ft",)),
    ("ray", "sigma_base_ft", ("sigma_base_px",)),
)


def _series(d: pd.DataFrame, name: str) -> np.ndarray:
    if name == "ray":
        return d[["base_x_ft", "base_y_ft", "base_z_ft"]].to_numpy(float)
    if name == "yaw":
        ph = np.radians(d.phase_deg.to_numpy(float))
        a = d.alpha_t_deg.to_numpy(float)
        return np.column_stack([a * np.cos(ph), a * np.sin(ph)])
    return d[["cg_x_ft", "cg_y_ft"]].to_numpy(float)


def _rays(base: dict[str, np.ndarray], cams: dict) -> tuple[dict, object]:
    """Each camera's base centres (n, 3) as points of its lines of sight, and `across(a, b)`:
    the horizontal direction normal to both cameras' lines of sight. Along it a pair's
    difference is the error across the lines of sight (the image positions'), free of both
    ranges' errors and of the height it is taken at; the other component trades with the
    range and is left out."""
    los = {}
    for p, b in base.items():
        v = b - np.asarray(cams[p], float)
        with np.errstate(invalid="ignore"):
            los[p] = v / np.linalg.norm(v, axis=1, keepdims=True)

    def across(a, b):
        nrm = np.cross(los[a], los[b])[:, :2]
        with np.errstate(invalid="ignore"):
            return nrm / np.linalg.norm(nrm, axis=1, keepdims=True)

    # the points moved along their lines of sight to the cameras' mean height: along
    # `across` the move adds nothing to first order
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        z = np.nanmean(np.stack([b[:, 2] for b in base.values()]), axis=0)
    pts = {}
    for p, b in base.items():
        with np.errstate(invalid="ignore", divide="ignore"):
            pts[p] = (b + ((z - b[:, 2]) / los[p][:, 2])[:, None] * los[p])[:, :2]
    return pts, across


def _on_grid(t: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of samples (n, k) at times t onto the grid, NaN where the grid
    time is outside them or between two samples more than 1.5 frame periods apart."""
    out = np.full((len(grid), y.shape[1]), np.nan)
    if len(t) < 2:
        return out
    dt = float(np.median(np.diff(t)))
    i = np.clip(np.searchsorted(t, grid), 1, len(t) - 1)
    ok = (grid >= t[0]) & (grid <= t[-1]) & (t[i] - t[i - 1] <= 1.5 * dt)
    for j in range(y.shape[1]):
        out[ok, j] = np.interp(grid[ok], t, y[:, j])
    return out


def calibrate_tracks(top: dict[str, ClipTrack], grid: np.ndarray,
                     block_s: float = BLOCK_S) -> tuple[dict[str, ClipTrack], dict[str, dict]]:
    """Top cameras' tables with their sigmas calibrated against each other (module doc),
    and per camera the median factor of each series. With fewer than two cameras the tables
    are returned as they are."""
    use, new = {}, {}
    for p, ct in top.items():
        tab = ct.table
        if not all(c in tab for c in ("sigma_cg_lateral_ft", "sigma_phase_deg")):
            continue
        tab = new[p] = tab.assign(sigma_base_ft=tab.sigma_base_px * tab.range_ft
                                  / Camera.from_spec(ct.spec).f_px)
        d = tab[(tab.status == "ok") & np.isfinite(tab.t_s) & np.isfinite(tab.alpha_t_deg)
                & np.isfinite(tab.sigma_alpha_deg)].sort_values("t_s")
        if len(d) >= 20:
            use[p] = d
    if len(use) < 2:
        return dict(top), {}
    factors: dict[str, dict] = {p: {} for p in use}
    for name, sig_col, scaled in SERIES:
        vals, sigs = {}, {}
        for p, d in use.items():
            t = d.t_s.to_numpy(float)
            vals[p] = _on_grid(t, _series(d, name), grid)
            sigs[p] = _on_grid(t, d[[sig_col]].to_numpy(float), grid)[:, 0]
        across = None
        if name == "ray":
            vals, across = _rays(vals, {p: top[p].spec.pose.position_ft for p in use})
        kc = hat_variances(grid, vals, sigs, block_s, across)
        for p in use:
            k, c0 = kc[p]
            s0 = new[p][sig_col].to_numpy(float)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.sqrt(k**2 + (c0 / s0) ** 2)
            for c in scaled:
                new[p][c] = new[p][c].to_numpy(float) * ratio
            factors[p][name] = {"k": round(k, 3), "floor": float(f"{c0:.4g}")}
    out = dict(top)
    for p, tab in ((p, new[p]) for p in use):
        out[p] = replace(top[p], table=tab.drop(columns="sigma_base_ft"))
    return out, factors



def correlation_time_s(top: dict[str, ClipTrack], grid: np.ndarray) -> float:
    """Correlation time (s) of the cameras' c.g. errors: the lag at which the
    autocorrelation of two cameras' difference on the grid first falls to 1/e, median over
    the pairs (the difference holds no motion, only the two errors). NaN with fewer than
    two cameras."""
    series = {}
    for p, ct in top.items():
        tab = ct.table
        if "cg_x_ft" not in tab:
            continue
        d = tab[(tab.status == "ok") & np.isfinite(tab.t_s)].sort_values("t_s")
        if len(d) >= 20:
            series[p] = _on_grid(d.t_s.to_numpy(float), _series(d, "cg"), grid)
    out = []
    names = list(series)
    dt = float(np.median(np.diff(grid))) if len(grid) > 1 else 0.01
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            x = series[a] - series[b]
            ok = np.all(np.isfinite(x), axis=1)
            x = x[ok] - x[ok].mean(axis=0)
            n = len(x)
            if n < 50:
                continue
            var = float(np.mean(x ** 2))
            lag = n // 2
            for k in range(1, n // 2):
                if float(np.mean(x[:-k] * x[k:])) / var <= np.exp(-1.0):
                    lag = k
                    break
            out.append(lag * dt)
    return float(np.median(out)) if out else float("nan")
