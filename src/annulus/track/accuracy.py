"""How far one camera's track is from the renderer's truth: the numbers issue 3 asks for.

Only benchmarks and tests call this; the analysis never reads truth.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

RANGE_BINS_FT = (0, 100, 200, 300, 400, 500)


def _wrap(d: np.ndarray) -> np.ndarray:
    return (d + 180.0) % 360.0 - 180.0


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


def compare(track: pd.DataFrame, truth: pd.DataFrame, t_min: float = 2.0) -> dict:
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
