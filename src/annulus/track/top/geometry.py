"""From one camera's image measurements to the body's attitude in B, with full perspective.

Input is the per-frame table of image measurements (outer and inner annulus ellipses, light,
fiducial angle, each with sigmas). Per frame:
- the outer circle's pose from its conic gives the base centre in B (range from size), and two
  candidate base normals; the light, which sits L forward of the base on the axis, picks one;
- alpha_light: the axis that puts the light on its pixel, given the base centre;
- alpha_ellipse: the axis from the ellipses' shapes alone (outer and inner circles combined);
- the fiducial's image direction, carried onto the base plane, gives y_b and so the roll.
The flight path is the c.g.'s own 3-D track (base centre moved L_cg along the axis),
differentiated locally; alpha_t, phase and roll follow WORLD.md's definitions.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.signal import savgol_coeffs, savgol_filter

from annulus.geometry.camera import Camera
from annulus.geometry.circle_pose import circle_poses, light_axis, plane_point
from annulus.geometry.conic import ellipse_to_conic
from annulus.physics.rigid import roll_angle
from annulus.world.registry import WORLD, Model

IN_FT = 1.0 / 12.0
ELLIPSE = ("cx_px", "cy_px", "a_px", "b_px", "theta_deg")
INNER = tuple("in_" + c for c in ELLIPSE)


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.sum(u * v, axis=-1)


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between unit vectors along the last axis (NaN where either is NaN)."""
    return np.arccos(np.clip(_dot(u, v), -1.0, 1.0))


def _nearest(cands: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Index (0 or 1) of the candidate (N, 2, 3) whose direction is nearest ref (N, 3): the
    first on a tie, and the second only where the first is no direction."""
    a = _angle(cands, ref[:, None, :])
    return (np.isnan(a[:, 0]) | (a[:, 1] < a[:, 0])).astype(int)


def _pick(cands: np.ndarray, k: np.ndarray) -> np.ndarray:
    return cands[np.arange(len(k)), k]


def _ellipse_sigma(e: np.ndarray, sig: np.ndarray) -> np.ndarray:
    """1-sigma angle of the circle's normal from an ellipse's sigmas (N, 5). The tilt from
    the line of sight follows b/a = cos(tilt), so sigma_tilt = sigma(b/a) / sin(tilt),
    floored where b/a is flat near zero tilt."""
    a, b = e[:, 2], e[:, 3]
    sa = np.where(np.isfinite(sig[:, 2]), sig[:, 2], 0.05)
    sb = np.where(np.isfinite(sig[:, 3]), sig[:, 3], 0.05)
    s_ratio = np.hypot(sb / a, b * sa / a**2)
    tilt = np.arccos(np.minimum(1.0, b / a))
    return np.minimum(s_ratio / np.maximum(np.sin(tilt), 1e-12), np.sqrt(2.0 * s_ratio))


def _columns(meas: pd.DataFrame, names, default=np.nan) -> np.ndarray:
    return np.column_stack([meas[c].to_numpy(float) if c in meas
                            else np.full(len(meas), default) for c in names])


def frame_attitude(meas: pd.DataFrame, cam: Camera, model: Model) -> pd.DataFrame:
    """Per-frame base centre, range and the two axis estimates in B.

    Adds columns base_x_ft, base_y_ft, base_z_ft, range_ft, nl_x/y/z (axis from the light),
    ne_x/y/z (axis from the ellipses), sig_nl_rad, sig_ne_rad, yb_x/y/z (fiducial direction),
    base_u_px, base_v_px (the image of the circle's centre from the conic pose, not the
    ellipse's centre), sig_base_px (its 1-sigma from the edge fits, per axis), ft_per_px
    (across the line of sight at the base's range), sig_range_ft (from the outer ellipse's
    size) and los_lateral (the horizontal part of the unit line of sight, which turns a range
    error into a lateral one). All frames at once: each step below is one array operation.
    """
    R_out = WORLD.annulus_outer_radius_in * IN_FT
    R_in = WORLD.annulus_inner_radius_in * IN_FT
    L = model.light_depth_in * IN_FT
    e = _columns(meas, ELLIPSE)
    se = _columns(meas, ["sig_" + c for c in ELLIPSE])
    ei = _columns(meas, INNER)
    si = _columns(meas, ["sig_in_" + c for c in ELLIPSE])
    light = _columns(meas, ("light_x_px", "light_y_px"))
    sig_light = _columns(meas, ("sig_light_px",), 0.05)[:, 0]
    fid = _columns(meas, ("fid_deg",))[:, 0]

    def poses(el, radius):
        ok = np.all(np.isfinite(el), axis=1) & (el[:, 3] > 0)
        c, nn, fine = circle_poses(cam, ellipse_to_conic(*np.where(ok[:, None], el, np.nan).T),
                                   radius)
        return c, nn, ok & fine

    # each circle's two poses: the outer gives the centre and range; the light, which sits
    # on the axis, tells its two candidate normals apart
    co, no, have = poses(e, R_out)
    ci, ni, have_in = poses(ei, R_in)
    # The centre moved across the line of sight to the weighted mean of the outer and inner
    # circles' centres (each ellipse's centre sigma; the range stays the outer circle's,
    # the better measured). A line along one edge (a mesh line of the net) pulls that
    # edge's centre alone; the light's offset is taken from the better-known centre.
    s_o = np.where(np.all(np.isfinite(se[:, :2]), axis=1), np.hypot(se[:, 0], se[:, 1]), 0.05)
    s_i = np.hypot(si[:, 0], si[:, 1])
    mix = have_in & np.all(np.isfinite(si[:, :2]), axis=1) & (s_i > 0) & (s_o > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(mix, s_o**2 / (s_o**2 + s_i**2), 0.0)
        s_c = np.where(mix, s_o * s_i / np.hypot(s_o, s_i), s_o)
    for j in range(2):
        cij = _pick(ci, _nearest(ni, no[:, j]))
        los = co[:, j] - cam.C
        los = los / np.linalg.norm(los, axis=1, keepdims=True)
        d = cij - co[:, j]
        moved = co[:, j] + w[:, None] * (d - _dot(d, los)[:, None] * los)
        co[:, j] = np.where(mix[:, None], moved, co[:, j])
    # the candidate the light agrees with (the light's axis is unambiguous); without the
    # light, the first, and the ellipse estimate stays unused
    nl2 = light_axis(cam, co, np.where(np.all(np.isfinite(light), axis=1)[:, None], light,
                                       np.nan)[:, None, :], L)
    a_l = _angle(no, nl2)
    has_l = np.isfinite(a_l).any(axis=1)
    k = np.where(has_l, (np.isnan(a_l[:, 0]) | (a_l[:, 1] < a_l[:, 0])).astype(int), 0)
    c, n0 = _pick(co, k), _pick(no, k)
    nl = np.where(has_l[:, None], _pick(nl2, k), np.nan)
    ref = np.where(has_l[:, None], nl, n0)
    # the axis from the ellipses' shapes: each circle's normal nearest ref, weighted by
    # its sigma
    ne, sne = _pick(no, _nearest(no, ref)), _ellipse_sigma(e, se)
    ni_, sni = _pick(ni, _nearest(ni, ref)), _ellipse_sigma(ei, si)
    both = have_in & np.isfinite(sni) & (sni > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        w1, w2 = 1 / sne**2, 1 / sni**2
        comb = w1[:, None] * ne + w2[:, None] * ni_
        ne = np.where(both[:, None], comb / np.linalg.norm(comb, axis=1, keepdims=True), ne)
        sne = np.where(both, 1 / np.sqrt(w1 + w2), sne)
    ne = np.where(have[:, None], ne, np.nan)
    rng = np.linalg.norm(c - cam.C, axis=1)
    uv = cam.project(c)
    sa = np.where(np.isfinite(se[:, 2]), se[:, 2], 0.05)
    # the fiducial's image direction carried onto the base plane gives y_b
    axis = np.where(has_l[:, None], nl, ne)
    step = 0.5 * e[:, 2:3] * np.column_stack([np.cos(np.radians(fid)), np.sin(np.radians(fid))])
    y = plane_point(cam, uv + step, c, axis) - c
    y = y - _dot(y, axis)[:, None] * axis
    y = y / np.linalg.norm(y, axis=1, keepdims=True)
    out = {"base_x_ft": c[:, 0], "base_y_ft": c[:, 1], "base_z_ft": c[:, 2], "range_ft": rng,
           "nl_x": nl[:, 0], "nl_y": nl[:, 1], "nl_z": nl[:, 2],
           "ne_x": ne[:, 0], "ne_y": ne[:, 1], "ne_z": ne[:, 2],
           "sig_nl_rad": np.where(has_l, np.hypot(sig_light, s_c) * rng / (cam.f_px * L),
                                  np.nan),
           "sig_ne_rad": sne, "yb_x": y[:, 0], "yb_y": y[:, 1], "yb_z": y[:, 2],
           "base_u_px": uv[:, 0], "base_v_px": uv[:, 1], "sig_base_px": s_c / math.sqrt(2.0),
           "ft_per_px": rng / cam.f_px, "sig_range_ft": rng * sa / e[:, 2],
           "los_lateral": np.hypot(*(c - cam.C)[:, :2].T) / rng}
    return meas.assign(**{k: np.where(have, v, np.nan) for k, v in out.items()})


def _smooth_derivative(t: np.ndarray, x: np.ndarray, window_s: float, order: int = 3
                       ) -> np.ndarray:
    """Local polynomial fit derivative over uniform-ish samples (Savitzky-Golay on the
    index); a run shorter than the window is fitted whole."""
    n = len(t)
    if n < order + 4:
        return np.gradient(x, t) if n > 1 else np.full(n, np.nan)
    dt = np.median(np.diff(t))
    w = int(round(window_s / dt)) | 1
    # at least order + 4 (odd), at most the run's length (odd): a short run (n = order + 4,
    # even) gets n - 1, still above the order
    w = min(max(order + 4 | 1, w), n - (1 - n % 2))
    return savgol_filter(x, w, order, deriv=1, delta=dt, mode="interp")


def _derivative_gain(t: np.ndarray, window_s: float, order: int = 3) -> float:
    """White-noise gain (1/s) of `_smooth_derivative`'s slope at the middle of a run."""
    tt = t[np.isfinite(t)]
    if len(tt) < order + 4:
        return 0.0
    dt = float(np.median(np.diff(tt)))
    w = max(int(round(window_s / dt)) | 1, order + 4 | 1)
    return float(np.sqrt(np.sum(savgol_coeffs(w, order, deriv=1, delta=dt) ** 2)))


def _runs(t: np.ndarray, good: np.ndarray) -> list[np.ndarray]:
    """Index runs of good samples with no gap longer than 1.5 frame periods."""
    idx = np.flatnonzero(good)
    if len(idx) < 2:
        return [idx] if len(idx) else []
    dt = np.median(np.diff(t[idx]))
    cut = np.flatnonzero((np.diff(idx) > 1) | (np.diff(t[idx]) > 1.5 * dt)) + 1
    return np.split(idx, cut)


def smooth_axes(t: np.ndarray, n: np.ndarray, sig: np.ndarray, window_s: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Local cubic (Savitzky-Golay) smoothing of unit-vector series along time, run by run.
    A cubic over 0.15 s passes the body's fastest motion (nutation, 2-3 Hz) with under 1%
    loss and cuts white per-frame noise about in half; sigmas shrink by the filter's gain."""
    n, sig = n.copy(), sig.copy()
    if window_s <= 0:
        return n, sig
    good = np.all(np.isfinite(n), axis=1) & np.isfinite(t)
    for run in _runs(t, good):
        dt = np.median(np.diff(t[run])) if len(run) > 1 else 1.0
        w = min(int(round(window_s / dt)) | 1, len(run) - (1 - len(run) % 2))
        if w < 7:
            continue
        for j in range(3):
            n[run, j] = savgol_filter(n[run, j], w, 3, mode="interp")
        n[run] /= np.linalg.norm(n[run], axis=1, keepdims=True)
        sig[run] *= _savgol_gains(len(run), w)
    return n, sig


def _savgol_gains(n: int, w: int) -> np.ndarray:
    """White-noise gain at each of n samples of a cubic Savitzky-Golay filter of window w
    (mode "interp"): sqrt of the hat matrix's diagonal, which at the first and last w // 2
    samples (one cubic fitted to the end window, evaluated off its centre) is up to twice
    the centre's."""
    g = np.full(n, math.sqrt(np.sum(savgol_coeffs(w, 3) ** 2)))
    x = np.arange(w) - (w - 1) / 2.0
    X = np.vander(x / max(w / 2.0, 1.0), 4, increasing=True)
    h = np.sqrt(np.einsum("ij,ji->i", X, np.linalg.pinv(X)))
    half = w // 2
    g[:half], g[n - half:] = h[:half], h[w - half:]
    return g


# fourth difference: white noise of sigma s gives s; the body's fastest motion (nutation,
# 2-3 Hz at 100 frames/s) passes with under 0.2 % of its amplitude
_D4 = np.array([1.0, -4.0, 6.0, -4.0, 1.0]) / math.sqrt(70.0)
_CHI2_MEDIAN = {1: 0.45494, 2: 2.0 * math.log(2.0)}


def calibrate_sigma(frames: np.ndarray, n: np.ndarray, sig: np.ndarray,
                    half_window: int = 75, dof: int = 2) -> np.ndarray:
    """Per-frame axis sigmas scaled to the scatter the series itself shows.

    The fit residuals behind `sig` miss part of the error (edge-model limits, texture, the
    saturated light's shape), so the scatter of the unsmoothed unit-vector series about its
    local trend (fourth difference over five consecutive frames, which the body's motion
    does not reach) is compared with it: the scale is the running median, over
    +-half_window frames, of |d4|^2 / sig^2 against that of a chi-square with 2 degrees of
    freedom (`dof`: 2 for a unit vector's or an image position's, 1 for a scalar's). Frames
    without five consecutive neighbours take the nearest scale; a series
    too short to tell keeps its sigmas."""
    sig = np.asarray(sig, float)
    good = np.all(np.isfinite(n), axis=1) & np.isfinite(sig) & (sig > 0)
    idx = np.flatnonzero(good)
    z2 = np.full(len(sig), np.nan)
    if len(idx) >= 5:
        fr = frames[idx]
        run = (fr[4:] - fr[:-4]) == 4
        j = np.flatnonzero(run) + 2   # centre of each run of five
        if len(j):
            d4 = sum(_D4[k] * n[idx[j - 2 + k]] for k in range(5))
            z2[idx[j]] = np.sum(d4**2, axis=1) / sig[idx[j]] ** 2
    have = np.flatnonzero(np.isfinite(z2))
    if len(have) < 20:
        return sig
    med = pd.Series(z2[have]).rolling(2 * half_window + 1, center=True, min_periods=10).median()
    k2 = med.to_numpy() / _CHI2_MEDIAN[dof]
    k2 = pd.Series(k2).bfill().ffill().to_numpy()
    scale = np.interp(np.arange(len(sig)), have, np.sqrt(np.maximum(k2, 1e-6)))
    return sig * scale


def flight_path_angles(att: pd.DataFrame, model: Model, window_s: float = 0.25,
                       smooth_s: float = 0.15, window_z_s: float = 1.0) -> pd.DataFrame:
    """alpha_light/ellipse/t (deg), sigma_alpha_deg, phase_deg, roll_deg against the c.g.'s
    3-D velocity. The per-frame sigmas of the two axis estimates are first scaled to their
    own scatter (`calibrate_sigma`; sig_nl_rad and sig_ne_rad are replaced), then the axes
    are smoothed over smooth_s (0: per-frame values). Frames without a base centre or time
    are left NaN."""
    d_cg = model.cg_to_base_ft
    ok = np.isfinite(att.base_x_ft.to_numpy()) & np.isfinite(att.t_s.to_numpy())
    t_all = att.t_s.to_numpy()
    frames = att.frame.to_numpy() if "frame" in att else np.arange(len(att))
    n_l = att[["nl_x", "nl_y", "nl_z"]].to_numpy()
    n_e = att[["ne_x", "ne_y", "ne_z"]].to_numpy()
    # the per-frame sigmas, scaled to the series' own scatter, go on to fusion as well; a
    # base cut by the picture's edge scatters otherwise than a whole one: each on its own
    groups = att.status.to_numpy() if "status" in att else np.zeros(len(att))
    sl0, se0 = att.sig_nl_rad.to_numpy(float).copy(), att.sig_ne_rad.to_numpy(float).copy()
    for g in np.unique(groups):
        sel = groups == g
        sl0[sel] = calibrate_sigma(frames[sel], n_l[sel], sl0[sel])
        se0[sel] = calibrate_sigma(frames[sel], n_e[sel], se0[sel])
    # the base centre's image and its range, each sigma scaled to its own series' scatter
    def own(col, series, dof):
        if col not in att:
            return np.full(len(att), np.nan)
        sig = att[col].to_numpy(float).copy()
        for g in np.unique(groups):
            sel = groups == g
            sig[sel] = calibrate_sigma(frames[sel], series[sel], sig[sel], dof=dof)
        return sig

    nan2 = np.full((len(att), 2), np.nan)
    sb_px = own("sig_base_px", att[["base_u_px", "base_v_px"]].to_numpy(float)
                if "base_u_px" in att else nan2, 2)
    s_rng = own("sig_range_ft", att[["range_ft"]].to_numpy(float), 1)
    att = att.assign(sig_nl_rad=sl0, sig_ne_rad=se0, sig_base_px=sb_px, sig_range_ft=s_rng)
    base = att[["base_x_ft", "base_y_ft", "base_z_ft"]].to_numpy()
    nl, sl = smooth_axes(t_all, n_l, att.sig_nl_rad.to_numpy(), smooth_s)
    ne, se = smooth_axes(t_all, n_e, att.sig_ne_rad.to_numpy(), smooth_s)
    wl = np.where(np.isfinite(sl) & np.all(np.isfinite(nl), 1), 1 / np.maximum(sl, 1e-9)**2, 0.0)
    we = np.where(np.isfinite(se) & np.all(np.isfinite(ne), 1), 1 / np.maximum(se, 1e-9)**2, 0.0)
    comb = np.nan_to_num(nl) * wl[:, None] + np.nan_to_num(ne) * we[:, None]
    norm = np.linalg.norm(comb, axis=1, keepdims=True)
    xb = np.where(norm > 0, comb / np.where(norm > 0, norm, 1), np.nan)
    sig = np.where(wl + we > 0, 1 / np.sqrt(np.maximum(wl + we, 1e-30)), np.nan)
    cg = base + d_cg * np.where(np.isfinite(xb), xb, np.array([0, 0, -1.0]))
    # the c.g. across the vertical: the base centre's image error at its range, the range's
    # error tilted by the line of sight, and the axis's error moved d_cg
    with np.errstate(divide="ignore"):
        s_ax = 1.0 / np.sqrt(np.where(np.isfinite(sl0), sl0**-2.0, 0.0)
                             + np.where(np.isfinite(se0), se0**-2.0, 0.0))
    ft_px = att.ft_per_px.to_numpy(float) if "ft_per_px" in att else np.nan
    los = att.los_lateral.to_numpy(float) if "los_lateral" in att else np.nan
    sig_cg = np.sqrt((sb_px * ft_px) ** 2 + (s_rng * los) ** 2 + (d_cg * s_ax) ** 2)
    v = np.full_like(cg, np.nan)
    idx = np.flatnonzero(ok)
    if len(idx) >= 2:
        t = att.t_s.to_numpy()[idx]
        # split at gaps so the derivative never spans missing stretches
        cuts = np.flatnonzero(np.diff(t) > 0.1) + 1
        for seg in np.split(np.arange(len(idx)), cuts):
            if len(seg) < 2:
                continue
            # The fall speed changes slowly but its range-based estimate is noisy (size to
            # 0.2% per frame); the sideways motion turns with the coning, so it gets the
            # short window.
            for j, w, o in ((0, window_s, 3), (1, window_s, 3), (2, window_z_s, 2)):
                v[idx[seg], j] = _smooth_derivative(t[seg], cg[idx[seg], j], w, o)
    speed = np.linalg.norm(v, axis=1)
    vhat = v / speed[:, None]
    # the flight path's direction errs by the lateral velocity's error over the speed: the
    # c.g.'s per-frame error through the derivative filter's white-noise gain
    sig = np.hypot(sig, sig_cg * _derivative_gain(t_all, window_s) / np.maximum(speed, 1.0))

    def alpha_phase(n):
        c = np.einsum("ij,ij->i", n, vhat)
        perp = n - c[:, None] * vhat
        return (np.degrees(np.arctan2(np.linalg.norm(perp, axis=1), c)),
                np.degrees(np.arctan2(perp[:, 1], perp[:, 0])))

    a_l, ph_l = alpha_phase(nl)
    a_e, ph_e = alpha_phase(ne)
    a_t, ph = alpha_phase(xb)
    yb = att[["yb_x", "yb_y", "yb_z"]].to_numpy()
    Rm = np.stack([xb, yb, np.cross(xb, yb)], axis=-1)
    with np.errstate(invalid="ignore"):
        roll = np.degrees(roll_angle(np.nan_to_num(Rm)))
    roll[~np.all(np.isfinite(yb), 1) | ~np.all(np.isfinite(xb), 1)] = np.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        sig_phase = np.degrees(sig / np.sin(np.radians(a_t)))
    return att.assign(cg_vx_fps=v[:, 0], cg_vy_fps=v[:, 1], cg_vz_fps=v[:, 2],
                      base_u_px=att.base_u_px if "base_u_px" in att else np.nan,
                      base_v_px=att.base_v_px if "base_v_px" in att else np.nan,
                      sigma_base_px=sb_px, cg_x_ft=cg[:, 0], cg_y_ft=cg[:, 1],
                      cg_z_ft=cg[:, 2], sigma_cg_lateral_ft=sig_cg, sigma_phase_deg=sig_phase,
                      alpha_light_deg=a_l, alpha_ellipse_deg=a_e, alpha_t_deg=a_t,
                      sigma_alpha_deg=np.degrees(sig), phase_deg=ph, roll_deg=roll,
                      phase_light_deg=ph_l, phase_ellipse_deg=ph_e,
                      sigma_light_deg=np.degrees(sl), sigma_ellipse_deg=np.degrees(se))
