"""The four overhead cameras fused: a common grid, the check of each camera against the
others, the combination, the c.g.'s lateral path, and alpha_t, phase and roll against the
fused flight path.

Each camera's per-frame axis (gnomonic tilt, `fuse.axes`) is fitted locally (quadratic over
+-`AXIS_HALF_S`) onto a 100-Hz grid. The cameras are checked against each other and an
offset camera excluded (`fuse.consensus.check_cameras`); each kept camera's error on the grid
is its stated sigma plus what the cameras' mutual differences show (`error_scales`), and the
kept cameras are combined by inverse variance with rejection (`combine`). The lateral path
is a local cubic over +-`PATH_HALF_S` through all kept cameras' c.g. positions; its slope is
the lateral velocity, which with the fitted speed gives the flight path's direction.

The lateral velocity is the swerve: the lift turns with the precession, so the path's
direction circles at the precession rate (0.53 Hz at drop 16), about 0.1 alpha_t across
it, and alpha_t is measured against it. A local quadratic's slope (the same as a line's for a
symmetric window) shrinks a sinusoid's by (omega h)^2 / 10: 2.5 % at +-0.15 s and drop 16's
precession, which turns xi by about 0.14 deg, more as the speed rises, and so biases the
fit's C_Lalpha (-0.005 per rad noise-free) and with it C_dyn (-0.002 at 1.32 rps, -0.007 at
2.61 rps). A cubic's slope is exact to third order: over +-0.25 s the bias is under 0.0004
in C_dyn and the slope's noise 1.2 times the quadratic's over +-0.15 s; on the rendered
drop 16 (benchmarks/match_rendered.py) the lateral velocity's error against truth falls from
0.019 to 0.004 ft/s RMS.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from annulus.fuse.axes import axis_of, camera_samples, local_fit, noise_scale
from annulus.fuse.calibrate import calibrate_tracks, correlation_time_s
from annulus.fuse.consensus import check_cameras, combine, error_scales
from annulus.fuse.trajectory import TrajectoryFit
from annulus.track.run import ClipTrack
from annulus.world.registry import Model

FUSED_COLUMNS = ["t_s", "x_ft", "speed_fps", "alpha_t_deg", "sigma_alpha_deg", "phase_deg",
                 "roll_deg", "p_rps", "n_cameras", "sigma_phase_deg", "cg_x_ft", "cg_y_ft",
                 "cg_z_ft", "sigma_cg_lateral_ft"]
GRID_DT_S = 0.01
AXIS_HALF_S = 0.03      # local fit of each camera's axis: +-3 frames at 100 fps
PATH_HALF_S = 0.25      # local fit of the c.g.'s lateral path (the velocity's direction)
PATH_DEG = 3            # ... a cubic: the swerve's slope without the quadratic's loss
ROLL_HALF_S = 0.03
P_HALF_S = 0.25


def _roll(grid: np.ndarray, samples: dict[str, pd.DataFrame], tilt: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Fused roll angle (deg, wrapped) and roll rate p (rps) on the grid.

    The roll angle (docs/physics.md) is measured after carrying the body back to upright by
    the minimal rotation, so while the axis cones its rate is not p: with the axis at tilt
    theta and azimuth psi, p = d(roll)/dt + (1 - cos theta) dpsi/dt."""
    cs = np.zeros(len(grid))
    sn = np.zeros(len(grid))
    for s in samples.values():
        s = s[np.isfinite(s.roll_deg)]
        if len(s) < 10:
            continue
        r = np.degrees(np.unwrap(np.radians(s.roll_deg.to_numpy())))
        val, *_ = local_fit(s.t_s.to_numpy(), r, np.ones(len(s)), grid, ROLL_HALF_S, deg=1,
                            min_pts=3)
        ok = np.isfinite(val)
        cs[ok] += np.cos(np.radians(val[ok]))
        sn[ok] += np.sin(np.radians(val[ok]))
    roll = np.degrees(np.arctan2(sn, cs))
    roll[(cs == 0) & (sn == 0)] = np.nan
    ok = np.isfinite(roll)
    p = np.full(len(grid), np.nan)
    if ok.sum() > 10:
        un = np.degrees(np.unwrap(np.radians(roll[ok])))
        _, _, slope, _ = local_fit(grid[ok], un, np.ones(ok.sum()), grid, P_HALF_S, deg=1)
        tok = np.all(np.isfinite(tilt), axis=1)
        geo = np.zeros(len(grid))
        if tok.sum() > 10:
            psi = np.unwrap(np.arctan2(tilt[tok, 1], tilt[tok, 0]))
            _, _, dpsi, _ = local_fit(grid[tok], psi, np.ones(tok.sum()), grid, P_HALF_S,
                                      deg=2)
            theta = np.arctan(np.hypot(tilt[:, 0], tilt[:, 1]))
            geo = np.nan_to_num((1 - np.cos(theta)) * dpsi) / (2 * np.pi)
        p = slope / 360.0 + geo
    return roll, p


def overhead_stage(top: dict[str, ClipTrack], model: Model, notes: list):
    """Grid, per-camera tilts, consensus check, fused tilt and lateral path (a dict), or None
    without usable frames. Cameras with too few frames are noted and left out."""
    samples = {}
    for p, ct in top.items():
        s = camera_samples(ct.table, model)
        if len(s) < 10:
            notes.append(f"{p}: fewer than 10 usable frames, not used")
            continue
        samples[p] = s
    if not samples:
        return None
    t_lo = min(s.t_s.min() for s in samples.values())
    t_hi = max(s.t_s.max() for s in samples.values())
    grid = np.round(np.arange(math.ceil(t_lo / GRID_DT_S), math.floor(t_hi / GRID_DT_S) + 1)
                    * GRID_DT_S, 6)
    tilts, sigs, scales = {}, {}, {}
    for p, s in samples.items():
        t = s.t_s.to_numpy()
        a = s[["ax", "ay"]].to_numpy()
        sig = s.sig_a.to_numpy()
        k = max(noise_scale(t, a, sig), 1.0)
        scales[p] = k
        A, S, _, _ = local_fit(t, a, sig * k, grid, AXIS_HALF_S, deg=2)
        tilts[p], sigs[p] = A, S[:, 0]
    kept, bias = check_cameras(grid, tilts)
    eff = error_scales(grid, {p: tilts[p] for p in kept}, {p: sigs[p] for p in kept})
    A_f, S_f, n_used = combine({p: tilts[p] for p in kept}, eff)
    # each camera's own sigmas calibrated against the others' (`fuse.calibrate`); the
    # lateral path through all kept cameras' c.g. positions, weighted by them
    top, factors = calibrate_tracks(top, grid)
    parts, cg_cams, cg_sigs = [], {}, {}
    for p in kept:
        s = samples[p]
        t = s.t_s.to_numpy()
        xy = s[["cg_x", "cg_y"]].to_numpy()
        tab = top[p].table
        if p in factors and "sigma_cg_lateral_ft" in tab:
            sp = s[["frame"]].merge(tab[["frame", "sigma_cg_lateral_ft"]], on="frame",
                                    how="left").sigma_cg_lateral_ft.to_numpy(float)
            sp = np.where(np.isfinite(sp) & (sp > 0), sp, np.nanmedian(sp))
        else:
            sp = np.full(len(t), noise_scale(t, xy, np.full(len(t), 0.01), half_s=0.1) * 0.01)
        parts.append((t, xy, np.maximum(sp, 1e-5)))
        cg_cams[p] = local_fit(t, xy, np.maximum(sp, 1e-5), grid, AXIS_HALF_S, deg=2)[0]
        cg_sigs[p] = np.interp(grid, t, np.maximum(sp, 1e-5))
    tp = np.concatenate([q[0] for q in parts])
    xyp = np.concatenate([q[1] for q in parts])
    sp = np.concatenate([q[2] for q in parts])
    L, SL, VL, SVL = local_fit(tp, xyp, sp, grid, PATH_HALF_S, deg=PATH_DEG, min_pts=8)
    # the c.g.'s position itself: the cameras' combined as the tilts are (a path fitted over
    # +-PATH_HALF_S would carry its smoothing's bias), each by its calibrated sigma
    CG, SCG, _ = combine(cg_cams, cg_sigs)
    return {"samples": samples, "grid": grid, "tilts": tilts, "sigs": sigs, "eff_sigs": eff,
            "scales": scales, "kept": kept, "tracks": top, "sigma_factors": factors,
            "cg_corr_s": correlation_time_s({p: top[p] for p in kept}, grid), "bias": bias, "tilt": A_f, "sigma_tilt": S_f, "n_used": n_used,
            "lateral": L, "sigma_lateral": SL[:, 0], "v_lateral": VL, "cg": CG,
            "sigma_cg": SCG,
            "sigma_v_lateral": SVL[:, 0]}


def fused_table(ts, traj: TrajectoryFit | None) -> pd.DataFrame:
    """The fused table on the grid: `FUSED_COLUMNS` plus tilt_x, tilt_y (rad), vx_fps, vy_fps
    and z_ft. alpha_t and phase are the fused axis against the path whose lateral velocity is
    the lateral fit's slope and whose speed is the fitted fall's."""
    if ts is None:
        grid = np.arange(0.0, 9.0, GRID_DT_S) if traj is not None else np.empty(0)
        out = pd.DataFrame({"t_s": grid})
        for c in FUSED_COLUMNS[1:]:
            out[c] = np.nan
        if traj is not None:
            out["x_ft"], out["speed_fps"] = traj.distance(grid), traj.speed(grid)
        out["n_cameras"] = 0
        return out
    grid = ts["grid"]
    A = ts["tilt"]
    xb = axis_of(np.nan_to_num(A))
    V = traj.speed(grid) if traj is not None else np.full(len(grid), np.nan)
    vh = ts["v_lateral"]
    vh = np.where(np.isfinite(vh), vh, 0.0)
    vz = -np.sqrt(np.maximum(V ** 2 - (vh ** 2).sum(1), 1e-6))
    v = np.column_stack([vh, vz])
    vhat = v / np.linalg.norm(v, axis=1, keepdims=True)
    c = np.einsum("ij,ij->i", xb, vhat)
    perp = xb - c[:, None] * vhat
    alpha = np.degrees(np.arctan2(np.linalg.norm(perp, axis=1), c))
    phase = np.degrees(np.arctan2(perp[:, 1], perp[:, 0]))
    bad = ~np.all(np.isfinite(A), axis=1)
    alpha[bad] = np.nan
    phase[bad] = np.nan
    cos2 = xb[:, 2] ** 2
    sig_path = np.nan_to_num(ts["sigma_v_lateral"]) / np.maximum(V, 1.0)
    sig = np.degrees(np.hypot(ts["sigma_tilt"] * cos2, sig_path))
    roll, p = _roll(grid, {k: ts["samples"][k] for k in ts["kept"]}, A)
    with np.errstate(divide="ignore", invalid="ignore"):
        sig_phase = np.degrees(np.radians(sig) / np.sin(np.radians(alpha)))
    z = traj.height(grid) if traj is not None else np.full(len(grid), np.nan)
    return pd.DataFrame({
        "t_s": grid,
        "x_ft": traj.distance(grid) if traj is not None else np.nan,
        "speed_fps": V, "alpha_t_deg": alpha, "sigma_alpha_deg": sig, "phase_deg": phase,
        "roll_deg": roll, "p_rps": p, "n_cameras": ts["n_used"].astype(int),
        "tilt_x": A[:, 0], "tilt_y": A[:, 1], "vx_fps": ts["v_lateral"][:, 0],
        "vy_fps": ts["v_lateral"][:, 1],
        "z_ft": z, "sigma_phase_deg": sig_phase, "cg_x_ft": ts["cg"][:, 0],
        "cg_y_ft": ts["cg"][:, 1], "cg_z_ft": z, "sigma_cg_lateral_ft": ts["sigma_cg"],
    })
