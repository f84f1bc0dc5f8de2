"""How far a fused drop is from the renderer's truth: the numbers issue 4 bounds.

Only benchmarks and tests call this; the analysis never reads truth.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from annulus.fuse.fuse import FusedDrop
from annulus.track.accuracy import z_stats


def _wrap(d):
    return (np.asarray(d, float) + 180.0) % 360.0 - 180.0


def _rms(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if len(x) else math.nan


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


def compare(fd: FusedDrop, truth_dir: str | Path, cmalpha_true: float, t_min: float = 2.0
            ) -> dict:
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


def fused_honesty(fd: FusedDrop, truth_dir: str | Path, t_min: float = 2.0) -> dict:
    """z statistics (`annulus.track.accuracy.z_stats`) of the fused track's sigmas against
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
