"""The renderer's truth against what the analysis made of its footage: how far a camera's
track, a fused drop and a fit are from it. Only tests and benchmarks call this; nothing
under track, fuse, match, diagnose, pipeline or cli may import it (a test checks).

- `track_errors`, `sigma_honesty`: one camera's track against truth/<profile>.csv and the
  trajectory (issue 3's numbers);
- `fused_errors`, `fused_honesty`: a fused drop (`annulus.fuse.FusedDrop`) against
  truth/trajectory.csv (issue 4's);
- `fit_score`: a fit (`annulus.match.FitResult`) of a clean drop against the description's
  coefficients (issue 5's bars, below).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pandas as pd

RANGE_BINS_FT = (0, 100, 200, 300, 400, 500)


def _wrap(d) -> np.ndarray:
    return (np.asarray(d, float) + 180.0) % 360.0 - 180.0


def _rms(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")


def z_stats(err, sig) -> tuple[float, float]:
    """How honest sigmas are: RMS of error / sigma (1 if honest) and the fraction of samples
    within 1 sigma (0.68 for Gaussian errors), over the finite pairs."""
    z = np.asarray(err, float) / np.asarray(sig, float)
    z = z[np.isfinite(z)]
    if not len(z):
        return float("nan"), float("nan")
    return float(np.sqrt(np.mean(z**2))), float(np.mean(np.abs(z) < 1.0))


def cg_truth(trajectory: pd.DataFrame, t: np.ndarray) -> np.ndarray:
    """The true c.g. (n, 3) in B at times t from the truth folder's trajectory.csv."""
    tt = trajectory.t_s.to_numpy()
    return np.column_stack([np.interp(t, tt, trajectory[c].to_numpy())
                            for c in ("x_ft", "y_ft", "z_ft")])


def sigma_honesty(track: pd.DataFrame, truth: pd.DataFrame, trajectory: pd.DataFrame,
                  t_min: float = 2.0) -> dict:
    """z statistics (`z_stats`) of a top camera's sigmas against the truth over ok frames
    from t_min on: alpha_t, phase (alpha_t >= 3 deg), the base centre's image (both axes
    pooled) and the c.g. across the line of sight (x and y pooled)."""
    m = track.merge(truth, on="frame", suffixes=("", "_true"))
    d = m[(m.status == "ok") & (m.t_s_true >= t_min)]
    big = d.alpha_t_deg_true >= 3.0
    cg = cg_truth(trajectory, d.t_s_true.to_numpy())
    e_px = np.concatenate([d.base_u_px - d.base_x_px, d.base_v_px - d.base_y_px])
    e_cg = np.concatenate([d.cg_x_ft - cg[:, 0], d.cg_y_ft - cg[:, 1]])
    out = {}
    for name, err, sig in (
            ("alpha", d.alpha_t_deg - d.alpha_t_deg_true, d.sigma_alpha_deg),
            ("phase", _wrap((d.phase_deg - d.phase_deg_true)[big].to_numpy()),
             d.sigma_phase_deg[big]),
            ("base_px", e_px, np.tile(d.sigma_base_px.to_numpy(), 2)),
            ("cg", e_cg, np.tile(d.sigma_cg_lateral_ft.to_numpy(), 2))):
        out[f"{name}_z_rms"], out[f"{name}_in_1sigma"] = z_stats(err, sig)
    out["base_px_rms"] = _rms(e_px)
    out["cg_rms_in"] = 12 * _rms(e_cg)
    return out


def track_errors(track: pd.DataFrame, truth: pd.DataFrame, t_min: float = 2.0) -> dict:
    """Errors of a track table against a truth table (joined on frame), over ok frames from
    t_min on: alpha_t, phase (where alpha_t >= 3 deg), range, roll rate, frame time."""
    m = track.merge(truth, on="frame", suffixes=("", "_true"))
    ok = (m.status == "ok") & (m.t_s_true >= t_min)
    d = m[ok]
    out: dict = {"n_ok": int(ok.sum()), "n_frames": len(track)}
    out["alpha_rms_deg"] = _rms(d.alpha_t_deg - d.alpha_t_deg_true)
    out["alpha_light_rms_deg"] = _rms(d.alpha_light_deg - d.alpha_t_deg_true)
    out["alpha_ellipse_rms_deg"] = _rms(d.alpha_ellipse_deg - d.alpha_t_deg_true)
    out["alpha_max_err_deg"] = float(np.nanmax(np.abs(d.alpha_t_deg - d.alpha_t_deg_true))) \
        if len(d) else float("nan")
    # how honest the sigmas are: RMS of the errors over the stated sigmas (1 if honest)
    out["alpha_z_rms"] = _rms((d.alpha_t_deg - d.alpha_t_deg_true) / d.sigma_alpha_deg)
    out["alpha_light_z_rms"] = _rms((d.alpha_light_deg - d.alpha_t_deg_true)
                                    / d.sigma_light_deg)
    out["alpha_ellipse_z_rms"] = _rms((d.alpha_ellipse_deg - d.alpha_t_deg_true)
                                      / d.sigma_ellipse_deg)
    big = d.alpha_t_deg_true >= 3.0
    out["phase_rms_deg"] = _rms(_wrap((d.phase_deg - d.phase_deg_true)[big].to_numpy()))
    out["range_rms_pct"] = _rms(100 * (d.range_ft / d.range_ft_true - 1))
    # roll rate: slope of unwrapped roll over the segment, measured against true
    if len(d) > 10:
        t = d.t_s.to_numpy()
        r = np.unwrap(np.radians(d.roll_deg.to_numpy()))
        rt = np.unwrap(np.radians(d.roll_deg_true.to_numpy()))
        good = np.isfinite(r)
        out["roll_rate_err_pct"] = float(100 * (np.polyfit(t[good], r[good], 1)[0]
                                                / np.polyfit(t, rt, 1)[0] - 1))
        out["roll_rms_deg"] = _rms(_wrap(np.degrees(r - rt)))
    all_t = track.merge(truth, on="frame", suffixes=("", "_true"))
    out["time_max_err_ms"] = float(1e3 * np.nanmax(np.abs(all_t.t_s - all_t.t_s_true)))
    bins = {}
    for lo, hi in itertools.pairwise(RANGE_BINS_FT):
        s = (d.range_ft_true >= lo) & (d.range_ft_true < hi)
        if s.any():
            bins[f"{lo}-{hi} ft"] = (int(s.sum()), _rms((d.alpha_t_deg - d.alpha_t_deg_true)[s]))
    out["alpha_rms_by_range"] = bins
    return out


def truth_on(traj: pd.DataFrame, t: np.ndarray) -> pd.DataFrame:
    """The truth trajectory (trajectory.csv) interpolated to times t; angles unwrapped first."""
    tt = traj.t_s.to_numpy()
    out = {"t_s": t}
    for c in ("x_ft", "y_ft", "z_ft", "speed_fps", "alpha_t_deg", "p_rps"):
        out[c] = np.interp(t, tt, traj[c].to_numpy())
    for c in ("phase_deg", "roll_deg"):
        un = np.degrees(np.unwrap(np.radians(traj[c].to_numpy())))
        out[c] = _wrap(np.interp(t, tt, un))
        out[c + "_unwrapped"] = np.interp(t, tt, un)
    return pd.DataFrame(out)


def fused_errors(fd, truth_dir: str | Path, cmalpha_true: float, t_min: float = 2.0) -> dict:
    """Errors of a fused drop against truth/ (trajectory.csv).

    alpha_t RMS for t >= t_min; speed errors at the stations and along the track (t >= 1 s);
    the distance flown against the true drop (release height - z); the precession and roll
    rates over the paper's window against the truth's own; Eq. (2)'s C_malpha against the
    true C_malpha."""
    traj = pd.read_csv(Path(truth_dir) / "trajectory.csv")
    f = fd.table
    tr = truth_on(traj, f.t_s.to_numpy())
    z0 = float(traj.z_ft.iloc[0])
    out: dict = {}
    late = (f.t_s >= t_min).to_numpy() & np.isfinite(f.alpha_t_deg.to_numpy())
    da = f.alpha_t_deg.to_numpy() - tr.alpha_t_deg.to_numpy()
    out["alpha_rms_deg"] = _rms(da[late])
    out["alpha_max_err_deg"] = float(np.nanmax(np.abs(da[late]))) if late.any() else math.nan
    out["alpha_mean_err_deg"] = float(np.nanmean(da[late])) if late.any() else math.nan
    big = late & (tr.alpha_t_deg.to_numpy() >= 3.0)
    out["phase_rms_deg"] = _rms(_wrap(f.phase_deg.to_numpy() - tr.phase_deg.to_numpy())[big])
    out["n_alpha"] = int(late.sum())
    if fd.trajectory is not None:
        t = np.arange(1.0, float(traj.t_s.iloc[-1]), 0.01)
        tt = truth_on(traj, t)
        ev = 100 * (fd.trajectory.speed(t) / tt.speed_fps.to_numpy() - 1)
        out["speed_max_err_pct"] = float(np.max(np.abs(ev)))
        out["speed_rms_err_pct"] = _rms(ev)
        t0 = np.arange(0.0, float(traj.t_s.iloc[-1]), 0.01)
        t0t = truth_on(traj, t0)
        ex = fd.trajectory.distance(t0) - (z0 - t0t.z_ft.to_numpy())
        out["x_max_err_ft"] = float(np.max(np.abs(ex)))
        st = {}
        for p, s in fd.stations.items():
            v = float(np.interp(s.t_s, traj.t_s, traj.speed_fps))
            st[p] = {"t_s": s.t_s,
                     "station_speed_err_pct": 100 * (s.speed_fps / v - 1),
                     "fit_speed_err_pct": 100 * (float(fd.trajectory.speed(s.t_s)) / v - 1),
                     "z_err_ft": s.z_ft - float(np.interp(s.t_s, traj.t_s, traj.z_ft)),
                     "sigma_speed_pct": 100 * s.sigma_speed_fps / v}
        out["stations"] = st
    if fd.paper is not None:
        p = fd.paper
        w = (traj.t_s >= p.t_from_s) & (traj.t_s <= p.t_to_s)
        ph = np.unwrap(np.radians(traj.phase_deg[w].to_numpy()))
        rate = np.polyfit(traj.t_s[w], ph, 1)[0] / (2 * math.pi)
        out["precession_rps"] = p.precession_rps
        out["precession_true_rps"] = float(rate)
        out["precession_err_pct"] = 100 * (p.precession_rps / rate - 1)
        out["roll_rps"] = p.roll_rps
        out["roll_err_pct"] = 100 * (p.roll_rps / float(traj.p_rps[w].mean()) - 1)
        out["cmalpha_eq2"] = p.cmalpha_eq2
        out["cmalpha_err_pct"] = 100 * (p.cmalpha_eq2 / cmalpha_true - 1)
        out["cmalpha_paper_way_err_pct"] = 100 * (p.cmalpha_eq2_paper / cmalpha_true - 1)
    return out


def fused_honesty(fd, truth_dir: str | Path, t_min: float = 2.0) -> dict:
    """z statistics (`z_stats`) of the fused track's sigmas against
    truth/ from t_min on: alpha_t, phase (alpha_t >= 3 deg) and the c.g. across the vertical
    (x and y pooled)."""
    traj = pd.read_csv(Path(truth_dir) / "trajectory.csv")
    f = fd.table
    tr = truth_on(traj, f.t_s.to_numpy())
    late = (f.t_s >= t_min).to_numpy() & np.isfinite(f.alpha_t_deg.to_numpy())
    big = late & (tr.alpha_t_deg.to_numpy() >= 3.0)
    out = {}
    for name, err, sig in (
            ("alpha", (f.alpha_t_deg - tr.alpha_t_deg)[late], f.sigma_alpha_deg[late]),
            ("phase", _wrap(f.phase_deg.to_numpy() - tr.phase_deg.to_numpy())[big],
             f.sigma_phase_deg.to_numpy()[big]),
            ("cg", np.concatenate([(f.cg_x_ft - tr.x_ft)[late], (f.cg_y_ft - tr.y_ft)[late]]),
             np.tile(f.sigma_cg_lateral_ft.to_numpy()[late], 2))):
        out[f"{name}_z_rms"], out[f"{name}_in_1sigma"] = z_stats(err, sig)
    return out


CDYN_TOL = 0.005
CMALPHA_TOL = 0.03
K_SIGMA = 2.0


def fit_score(fit, cdyn_true: float, cmalpha_true: float) -> dict:
    """The fit's numbers against the truth and whether each bar is met. For a clean drop
    (no effect, the models table's coefficients) rendered from a description:

    - C_dyn within `CDYN_TOL` of the truth with C_Lα at the models table's value, the
      prior's mean (`FitResult.cdyn_given_clalpha`: the fit's C_dyn moved along the data's
      C_Lα-C_dyn degeneracy to C_Lα = the prior mean; here the table value is also the
      truth);
    - the truth inside the fit's 2-sigma interval of C_dyn (the reported, marginal C_dyn,
      C_Lα free under its prior, whose sigma carries the C_Lα uncertainty);
    - C_mα within `CMALPHA_TOL` (relative) of the truth. Without the nonlinear static term
      (k2 = 0) the simulator's C_mα is one constant, so the fit's value (which holds k2 at
      0) is to be compared with the description's, that is the table's, value directly.
    """
    cd = fit.params["Cdyn"]
    cond = fit.cdyn_given_clalpha
    cma = fit.params["Cmalpha"]
    err = cd.value - cdyn_true
    cerr = cond["value"] - cdyn_true
    cma_pct = 100.0 * (cma.value / cmalpha_true - 1.0)
    out = {
        "cdyn_true": cdyn_true,
        "cdyn": cd.value, "cdyn_sigma": cd.sigma, "cdyn_err": err,
        "cdyn_z": err / cd.sigma if cd.sigma > 0 else math.inf,
        "cdyn_cond": cond["value"], "cdyn_cond_sigma": cond["sigma"], "cdyn_cond_err": cerr,
        "cdyn_cond_z": cerr / cond["sigma"] if cond["sigma"] > 0 else math.inf,
        "clalpha": fit.params["CLalpha"].value, "clalpha_sigma": fit.params["CLalpha"].sigma,
        "clalpha_prior": fit.clalpha_prior[0] if fit.clalpha_prior else math.nan,
        "cmalpha_true": cmalpha_true, "cmalpha": cma.value, "cmalpha_sigma": cma.sigma,
        "cmalpha_err_pct": cma_pct,
        "p_rps": fit.p_rps, "s2": fit.s2, "tau": fit.tau, "rms_deg": fit.rms_deg, "n": fit.n,
        "converged": fit.converged,
    }
    out["pass_cdyn"] = abs(cerr) <= CDYN_TOL
    out["pass_2sigma"] = abs(err) <= K_SIGMA * cd.sigma
    out["pass_cmalpha"] = abs(cma_pct) <= 100.0 * CMALPHA_TOL
    out["pass"] = bool(out["pass_cdyn"] and out["pass_2sigma"] and out["pass_cmalpha"]
                       and fit.converged)
    return out
