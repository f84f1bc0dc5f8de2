"""The limit cycle a fitted nonlinear damping predicts.

With C_dyn(α) = C_dyn0 + c2 α² the slow (precession) mode's damping vanishes where
C_dyn(α) equals the neutral C_dyn of linear theory (paper Eq. (1): ζ + ψ = 0,
`physics.effects.neutral_cdyn`), evaluated with the fitted C_mα (at that amplitude, when a
nonlinear static term is fitted too), C_Lα and roll rate at terminal speed:
α_lc² = (C_dyn,neutral - C_dyn0) / c2. Its sigma is the fit's covariance carried through by
the delta method (forward differences in C_dyn0, c2, C_mα, C_Lα and whatever else is free).

The same amplitude from the fitted 6-DOF: the fitted model run on past the net (the air and
the gravity as in the building, so at terminal speed) until the mean α_t over 10 s changes by
under 1% from the 10 s before (`settled_amplitude_deg`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from annulus.diagnose.inputs import DiagnosisInput
from annulus.diagnose.xifit import XiFit, sim_of
from annulus.match.forward import STEPS
from annulus.physics.effects import neutral_cdyn
from annulus.physics.observables import attitude_angles
from annulus.physics.sixdof import SimParams, simulate

REACHED_FRAC = 0.9     # the drop reached the cycle when its alpha_t came within 10% of it
SETTLE_REL = 0.01
WINDOW_S = 10.0


def neutral_amplitude_deg(inp: DiagnosisInput, theta: dict[str, float], ext) -> float:
    """α (deg) at which C_dyn(α) is the slow mode's neutral C_dyn (NaN: no such α)."""
    c2 = theta.get("cdyn2", 0.0)
    if not c2:
        return math.nan
    sp = sim_of(inp, theta, ext, 1.0)
    a2 = math.nan
    cma0, k2 = sp.coeff("Cmalpha"), theta.get("cma2", 0.0)
    for _ in range(8):   # C_mα at the amplitude itself, when it depends on alpha
        cma = cma0 + k2 * (a2 if math.isfinite(a2) else 0.0)
        x = (neutral_cdyn(replace(sp, Cmalpha=cma)) - theta["Cdyn"]) / c2
        if not x > 0:
            return math.nan
        if math.isfinite(a2) and abs(x - a2) < 1e-9 * x:
            break
        a2 = x
        if not k2:
            break
    return math.degrees(math.sqrt(a2))


def amplitude_sigma_deg(inp: DiagnosisInput, fit: XiFit) -> float:
    """The neutral amplitude's sigma from the fit's covariance (delta method)."""
    if fit.cov is None:
        return math.nan
    a0 = neutral_amplitude_deg(inp, fit.theta, fit.ext)
    g = np.zeros(len(fit.free))
    for i, k in enumerate(fit.free):
        h = STEPS.get(k) or fit.ext.steps.get(k, 1e-4)
        th = dict(fit.theta)
        th[k] += h
        g[i] = (neutral_amplitude_deg(inp, th, fit.ext) - a0) / h
    v = float(g @ fit.cov @ g)
    return math.sqrt(v) if np.isfinite(v) and v >= 0 else math.nan


def settled_amplitude_deg(sp: SimParams, t_max_s: float = 480.0) -> float:
    """Mean α_t (deg) the 6-DOF settles on, run on past the net until its 10-s mean changes
    by under SETTLE_REL (NaN: not settled by t_max_s, or the run failed)."""
    T = 60.0
    while T <= t_max_s:
        try:
            traj = simulate(replace(sp, t_max_s=T), stop_at_net=False)
        except (ZeroDivisionError, FloatingPointError, ValueError):
            return math.nan
        t = np.arange(T - 2 * WINDOW_S, traj.t[-1], 0.02)
        _, v, R, _ = traj.states_at(t)
        wind = np.asarray(sp.wind_fps, float) if sp.wind_fps is not None else np.zeros(3)
        alpha, _ = attitude_angles(R, v - wind[None, :])
        a = np.degrees(alpha)
        if not np.all(np.isfinite(a)):
            return math.nan
        late = t >= T - WINDOW_S
        m1, m0 = float(a[late].mean()), float(a[~late].mean())
        if abs(m1 - m0) <= SETTLE_REL * max(m1, 1e-6):
            return m1
        T *= 2
    return math.nan


def limit_cycle(inp: DiagnosisInput, fit: XiFit) -> dict:
    """diagnosis.json's ``limit_cycle``: amplitude_deg, sigma_deg, reached,
    amplitude_deg_6dof, and the observed largest alpha_t."""
    amp = neutral_amplitude_deg(inp, fit.theta, fit.ext)
    sig = amplitude_sigma_deg(inp, fit)
    a = np.abs(inp.data.xi_deg)
    k = max(int(round(0.5 / max(float(np.median(np.diff(inp.data.t_s))), 1e-3))), 1)
    smooth = np.convolve(a, np.ones(k) / k, mode="valid") if len(a) > k else a
    seen = float(smooth.max()) if len(smooth) else math.nan
    sp = sim_of(inp, fit.theta, fit.ext, 1.0)
    six = settled_amplitude_deg(sp)
    return {"amplitude_deg": amp, "sigma_deg": sig,
            "reached": bool(math.isfinite(amp) and seen >= REACHED_FRAC * amp),
            "amplitude_deg_6dof": six, "max_alpha_seen_deg": seen,
            "how": "C_dyn0 + c2 alpha^2 equal to the slow mode's neutral C_dyn (Eq. 1, fitted "
                   "C_malpha, C_Lalpha and p at terminal speed); 6-DOF: the fitted model run "
                   "on past the net until its 10-s mean alpha_t settles"}
