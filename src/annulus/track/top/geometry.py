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


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    c = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    return math.acos(max(-1.0, min(1.0, c)))


def _pose(cam: Camera, e: np.ndarray, radius_ft: float):
    return circle_poses(cam, ellipse_to_conic(*e), radius_ft)


def _ellipse_normal(sols, e, sig, ref):
    """Normal nearest ref among an ellipse's pose candidates `sols` (`_pose`), with a 1-sigma
    angle from the ellipse's sigmas.

    The tilt from the line of sight follows b/a = cos(tilt), so
    sigma_tilt = sigma(b/a) / sin(tilt), floored where b/a is flat near zero tilt."""
    if not sols:
        return None, None, math.inf
    c, n = min(sols, key=lambda s: _angle(s[1], ref))
    a, b = e[2], e[3]
    sa = sig[2] if np.isfinite(sig[2]) else 0.05
    sb = sig[3] if np.isfinite(sig[3]) else 0.05
    s_ratio = math.hypot(sb / a, b * sa / a**2)
    tilt = math.acos(min(1.0, b / a))
    floor = math.sqrt(2.0 * s_ratio)
    return c, n, min(s_ratio / max(math.sin(tilt), 1e-12), floor)


def _centred(cam: Camera, sols, se, inner, si):
    """The outer circle's pose candidates with their centre moved across the line of sight
    to the weighted mean of the outer and inner circles' centres (each ellipse's centre
    sigma; the range stays the outer circle's, the better measured), and the combined
    centre's 1-sigma in px. `inner`: the inner circle's pose candidates (empty without it). A line along one edge (a mesh line of the net) pulls that
    edge's centre alone; the light's offset is taken from the better-known centre."""
    s_o = math.hypot(se[0], se[1]) if np.all(np.isfinite(se[:2])) else 0.05
    if not (inner and np.all(np.isfinite(si[:2]))):
        return sols, s_o
    s_i = math.hypot(si[0], si[1])
    if not s_i > 0 or not s_o > 0:
        return sols, s_o
    w = s_o**2 / (s_o**2 + s_i**2)   # the inner centre's weight
    out = []
    for c, n in sols:
        ci = min(inner, key=lambda x: _angle(x[1], n))[0]
        los = (c - cam.C) / np.linalg.norm(c - cam.C)
        d = ci - c
        out.append((c + w * (d - (d @ los) * los), n))
    return out, s_o * s_i / math.hypot(s_o, s_i)


def frame_attitude(meas: pd.DataFrame, cam: Camera, model: Model) -> pd.DataFrame:
    """Per-frame base centre, range and the two axis estimates in B.

    Adds columns base_x_ft, base_y_ft, base_z_ft, range_ft, nl_x/y/z (axis from the light),
    ne_x/y/z (axis from the ellipses), sig_nl_rad, sig_ne_rad, yb_x/y/z (fiducial direction),
    base_u_px, base_v_px (the image of the circle's centre from the conic pose, not the
    ellipse's centre), sig_base_px (its 1-sigma from the edge fits, per axis), ft_per_px
    (across the line of sight at the base's range), sig_range_ft (from the outer ellipse's
    size) and los_lateral (the horizontal part of the unit line of sight, which turns a range
    error into a lateral one).
    """
    R_out = WORLD.annulus_outer_radius_in * IN_FT
    R_in = WORLD.annulus_inner_radius_in * IN_FT
    L = model.light_depth_in * IN_FT
    n = len(meas)
    out = {k: np.full(n, np.nan) for k in (
        "base_x_ft", "base_y_ft", "base_z_ft", "range_ft", "nl_x", "nl_y", "nl_z", "ne_x",
        "ne_y", "ne_z", "sig_nl_rad", "sig_ne_rad", "yb_x", "yb_y", "yb_z", "base_u_px",
        "base_v_px", "sig_base_px", "ft_per_px", "sig_range_ft", "los_lateral")}
    sig_cols = ["sig_" + c for c in ELLIPSE]
    sig_in = ["sig_in_" + c for c in ELLIPSE]
    have_inner = all(c in meas for c in INNER)
    for i, row in enumerate(meas.itertuples(index=False)):
        r = row._asdict()
        e = np.array([r[c] for c in ELLIPSE], float)
        if not np.all(np.isfinite(e)) or e[3] <= 0:
            continue
        sols = _pose(cam, e, R_out)
        if not sols:
            continue
        se = np.array([r.get(s, np.nan) for s in sig_cols], float)
        ei = np.array([r[c] for c in INNER], float) if have_inner else np.full(5, np.nan)
        si = np.array([r.get(s, np.nan) for s in sig_in], float)
        # (each circle's two poses once: the centre and the ellipse's axis both use them)
        inner = _pose(cam, ei, R_in) if np.all(np.isfinite(ei)) and ei[3] > 0 else []
        outer = sols
        sols, s_c = _centred(cam, sols, se, inner, si)
        # Pick the candidate the light agrees with (the light's axis is unambiguous).
        light = np.array([r.get("light_x_px", np.nan), r.get("light_y_px", np.nan)], float)
        nl = None
        if np.all(np.isfinite(light)):
            cands = [(c, nn, light_axis(cam, c, light, L)) for c, nn in sols]
            cands = [x for x in cands if x[2] is not None]
            if cands:
                c, n0, nl = min(cands, key=lambda x: _angle(x[1], x[2]))
        if nl is None:
            c, n0 = sols[0]  # ambiguous without the light; the ellipse estimate stays unused
        ref = nl if nl is not None else n0
        _, ne, sne = _ellipse_normal(outer, e, se, ref)
        if np.all(np.isfinite(ei)) and ei[3] > 0:
            _, ni, sni = _ellipse_normal(inner, ei, si, ref)
            if ni is not None and ne is not None and np.isfinite(sni) and sni > 0:
                w1, w2 = 1 / sne**2, 1 / sni**2
                ne = (w1 * ne + w2 * ni) / np.linalg.norm(w1 * ne + w2 * ni)
                sne = 1 / math.sqrt(w1 + w2)
        rng = float(np.linalg.norm(c - cam.C))
        out["base_x_ft"][i], out["base_y_ft"][i], out["base_z_ft"][i] = c
        out["range_ft"][i] = rng
        out["base_u_px"][i], out["base_v_px"][i] = cam.project(c)
        out["sig_base_px"][i] = s_c / math.sqrt(2.0)
        out["ft_per_px"][i] = rng / cam.f_px
        sa = se[2] if np.isfinite(se[2]) else 0.05
        out["sig_range_ft"][i] = rng * sa / e[2]
        out["los_lateral"][i] = math.hypot(*(c - cam.C)[:2]) / rng
        if nl is not None:
            out["nl_x"][i], out["nl_y"][i], out["nl_z"][i] = nl
            sl = math.hypot(r.get("sig_light_px", 0.05), s_c)
            out["sig_nl_rad"][i] = sl * rng / (cam.f_px * L)
        if ne is not None:
            out["ne_x"][i], out["ne_y"][i], out["ne_z"][i] = ne
            out["sig_ne_rad"][i] = sne
        fid = r.get("fid_deg", np.nan)
        axis = nl if nl is not None else ne
        if np.isfinite(fid) and axis is not None:
            c_img = cam.project(c)
            step = 0.5 * e[2] * np.array([math.cos(math.radians(fid)),
                                          math.sin(math.radians(fid))])
            P = plane_point(cam, c_img + step, c, axis)
            if P is not None:
                y = P - c
                y -= (y @ axis) * axis
                y /= np.linalg.norm(y)
                out["yb_x"][i], out["yb_y"][i], out["yb_z"][i] = y
    return meas.assign(**out)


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
