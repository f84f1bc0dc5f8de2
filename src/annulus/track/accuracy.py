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
