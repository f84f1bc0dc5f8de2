"""Eq. (2)'s check of the fitted C_dyn: the slow mode's growth read off the track.

Near terminal speed the motion is the slow mode, ξ ≈ K2 exp(λ2 x + iφ2' x) (Jaffe's Eq. 2):
ln α_t grows linearly in the distance flown. Its slope λ2 fixes one combination of C_dyn and
C_Lα (ζ + ψ), so C_dyn follows from it only given C_Lα. Evaluated with the fit's C_Lα (from the
swerve) it is an independent, closed-form check of the fitted C_dyn; evaluated with the
table's C_Lα it shows what the paper's reading would have said of a body off the table.

The slow mode's exponent is the simulator's model linearised at the mean speed
(`closed_form.linear_modes`: Eq. 1 plus the weight turning the path), which matches the 6-DOF
to 0.005 in C_dyn on clean drops at 0.65-2.61 rps (tests/test_match_eq2.py); Eq. (1) as printed
leaves the weight out and is 0.003-0.08 off there. The slope's sigma comes from 0.5-s block means of the
residuals, as for the precession rate (`fuse.paper`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from annulus.fuse.paper import MIN_ALPHA_DEG, block_slope
from annulus.physics.closed_form import linear_modes
from annulus.world.registry import WORLD, Model

T_FROM_S = 3.0          # about 90 % of terminal speed (WORLD.md)
CDYN_BRACKET = (-20.0, 20.0)


def growth_per_ft(t_s: np.ndarray, alpha_deg: np.ndarray, speed_fps: np.ndarray,
                  t_from_s: float = T_FROM_S) -> tuple[float, float, float] | None:
    """(λ2 per ft, its sigma, mean speed) from ln α_t against the distance flown, t >= t_from;
    None with fewer than 50 usable samples."""
    ok = (t_s >= t_from_s) & np.isfinite(alpha_deg) & (alpha_deg >= MIN_ALPHA_DEG) \
        & np.isfinite(speed_fps)
    if ok.sum() < 50:
        return None
    t, v = t_s[ok], speed_fps[ok]
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    lam, sig = block_slope(x, np.log(np.radians(alpha_deg[ok])), t)
    return lam, sig, float(v.mean())


def slow_growth(model: Model, p_rps: float, V_fps: float, Cdyn: float, CLalpha: float,
                Cmalpha: float, density: float = WORLD.density_slug_ft3) -> float:
    """The slow mode's growth exponent (per ft) of the linearised model."""
    return float(linear_modes(model, 2 * math.pi * p_rps, Cdyn, Cmalpha=Cmalpha,
                              CLalpha=CLalpha, V_fps=V_fps, density=density)[0].real)


def cdyn_from_growth(model: Model, p_rps: float, V_fps: float, lam: float, CLalpha: float,
                     Cmalpha: float, density: float = WORLD.density_slug_ft3) -> float:
    """The C_dyn whose slow mode grows at `lam` per ft, given C_Lα and C_mα (nan if none)."""
    def f(c):
        return slow_growth(model, p_rps, V_fps, c, CLalpha, Cmalpha, density) - lam
    lo, hi = CDYN_BRACKET
    if f(lo) * f(hi) > 0:
        return math.nan
    return float(brentq(f, lo, hi, xtol=1e-7))


def eq2_check(data, fit) -> dict | None:
    """Eq. (2)'s C_dyn from a drop's measured growth (`DropData`), with the fitted C_Lα and
    C_mα and with the table's C_Lα; None when the track is too short or has no speed."""
    if data.speed_fps is None:
        return None
    g = growth_per_ft(data.t_s, np.abs(data.xi_deg), np.asarray(data.speed_fps, float))
    if g is None:
        return None
    lam, s_lam, V = g
    m, p = data.model, data.p_rps
    cla, s_cla = fit.value("CLalpha"), fit.sigma("CLalpha")
    cma = fit.value("Cmalpha")
    c_fit = cdyn_from_growth(m, p, V, lam, cla, cma)
    c_tab = cdyn_from_growth(m, p, V, lam, float(m.CLalpha), cma)
    # sigma: the growth's and the fitted C_Lα's, by finite differences
    d_lam = (cdyn_from_growth(m, p, V, lam + s_lam, cla, cma) - c_fit) if s_lam > 0 else 0.0
    d_cla = (cdyn_from_growth(m, p, V, lam, cla + s_cla, cma) - c_fit) if s_cla > 0 else 0.0
    return {"t_from_s": T_FROM_S, "growth_per_ft": lam, "sigma_growth_per_ft": s_lam,
            "mean_speed_fps": V,
            "growth_fitted_model_per_ft": slow_growth(m, p, V, fit.value("Cdyn"), cla, cma),
            "C_dyn": c_fit, "sigma_C_dyn": math.hypot(d_lam, d_cla),
            "C_dyn_table_C_Lalpha": c_tab, "C_Lalpha_used": cla,
            "C_Lalpha_table": float(m.CLalpha)}
