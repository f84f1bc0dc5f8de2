"""Do the top cameras agree on the coefficients? Each camera's own fit against the others.

An error that lies along the model's own directions (a slow drift in one camera's alpha_t
scale, its weave, its range) is absorbed into the fitted coefficients and never shows in the
residuals, so no residual-based sigma (s² τ) can see it. Each top camera is an independent
measurement of the same drop: fitted alone (its complex yaw and its c.g. path, with the fused
roll rate and fall), the cameras' coefficients scatter by their errors of every kind. Their
Birge ratio about the weighted mean, R = √(χ²/(K - 1)), says whether the claimed sigmas hold:
where R > 1 the fused fit's sigmas are scaled by R (as the Particle Data Group scales a
combination of inconsistent measurements). With four cameras R has three degrees of freedom,
so the scaling is conservative: honest sigmas are widened by 12 % on average (by more
than nothing in 39 % of drops).

Assumes the cameras' errors are independent. An error common to every camera (a bias that
all the edge readers share) does not show here.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd

from annulus.errors import InputError
from annulus.match.fit import Estimate, FitResult, fit_drop, json_num
from annulus.match.forward import DropData

COEFFS = ("Cdyn", "CLalpha", "CD", "Cmalpha")
MIN_CAMERAS = 3


def camera_fits(tracks: dict[str, pd.DataFrame], fused: DropData) -> dict[str, FitResult]:
    """Each top camera's track (tracks/*.csv columns) fitted alone, with the fused drop's roll
    rate, fall and path correlation; cameras too short to fit are left out."""
    out = {}
    for name, tr in tracks.items():
        try:
            d = DropData.from_track(tr, fused.model, fused.p_rps, p_sigma_rps=fused.p_sigma_rps,
                                    cd_fall=fused.cd_fall, path_corr_s=fused.path_corr_s)
        except InputError:
            continue
        out[name] = fit_drop(d)
    return out


def consistency(fits: dict[str, FitResult]) -> dict:
    """Per coefficient: the cameras' values and sigmas, their weighted mean, χ², degrees of
    freedom and Birge ratio (nan with fewer than `MIN_CAMERAS`)."""
    out = {}
    for k in COEFFS:
        v = np.array([f.value(k) for f in fits.values()])
        s = np.array([f.sigma(k) for f in fits.values()])
        ok = np.isfinite(v) & np.isfinite(s) & (s > 0)
        row = {"cameras": {c: {"value": json_num(a), "sigma": json_num(b)}
                           for c, a, b in zip(fits, v, s)}}
        if ok.sum() >= MIN_CAMERAS:
            w = 1.0 / s[ok] ** 2
            mean = float(np.sum(w * v[ok]) / w.sum())
            chi2 = float(np.sum(w * (v[ok] - mean) ** 2))
            dof = int(ok.sum() - 1)
            row.update(mean=mean, chi2=chi2, dof=dof, birge=math.sqrt(chi2 / dof))
        else:
            row.update(mean=math.nan, chi2=math.nan, dof=0, birge=math.nan)
        out[k] = row
    return out


def scaled(fit: FitResult, cons: dict) -> FitResult:
    """The fit with each coefficient's sigma scaled by its cameras' Birge ratio where that
    exceeds 1, and the check kept in `channels["camera_consistency"]`."""
    params = dict(fit.params)
    for k, row in cons.items():
        b = row["birge"]
        if k in params and math.isfinite(b) and b > 1.0:
            params[k] = Estimate(params[k].value, params[k].sigma * b)
    summary = {k: {"birge": json_num(r["birge"]), "chi2": json_num(r["chi2"]), "dof": r["dof"],
                   "cameras": r["cameras"]} for k, r in cons.items()}
    return replace(fit, params=params,
                   channels={**fit.channels, "camera_consistency": summary})
