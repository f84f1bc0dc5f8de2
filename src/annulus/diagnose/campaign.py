"""Campaign level: does C_dyn depend on the roll rate, and does a Magnus moment explain it?

A Magnus moment C_mpα (p d/V) adds to the damping moment, so a single drop cannot tell it
from C_dyn: it only shows as drops of one model at different roll rates needing different
C_dyn under the baseline. Two tests, on drops of one model:

- the baseline's C_dyn of each drop (its own fit) against p: weighted least-squares slope
  and its significance. The sigmas are the conditional ones (C_Lα at its prior mean): the
  prior's uncertainty is common to all drops and cannot make their C_dyn differ;
- a joint fit of all drops, with shared C_dyn, C_mα, C_Lα (under its prior) and each drop's
  own release tilt and measured roll rate, with and without a shared C_mpα: ΔBIC and the
  held-out check (fit all drops but one, predict the one left out, for every drop).

``magnus`` is named when the ΔBIC is at least `select.BIC_MIN` and leaving each drop out in
turn the Magnus fit predicts it better on average than the baseline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from annulus.diagnose.channels import delta_bic
from annulus.diagnose.extensions import NEUTRAL, Extension
from annulus.diagnose.inputs import DiagnosisInput
from annulus.diagnose.select import BIC_MIN, HELD_MAX
from annulus.diagnose.xifit import CLALPHA_SIGMA, XiFit, model_xi
from annulus.match.forward import STEPS, residuals
from annulus.match.problem import SCALE
from annulus.match.uncertainty import safe_inverse

SHARED = ("Cdyn", "Cmalpha", "CLalpha")
OWN = ("alpha0_x_deg", "alpha0_y_deg")
MAGNUS = Extension("magnus", ("Cmpalpha",), {"Cmpalpha": 5e-4}, {"Cmpalpha": 0.005},
                   sim=lambda th: {"Cmpalpha": th["Cmpalpha"]})
NONE = Extension("none")


@dataclass(frozen=True)
class CampaignFit:
    theta: dict[str, float]           # shared
    own: tuple[dict[str, float], ...]
    chi2: float
    n: int
    sigma: dict[str, float]
    tau: float


def _fit(inps: list[DiagnosisInput], starts: list[dict], ext: Extension,
         max_nfev: int = 40) -> CampaignFit:
    shared = list(SHARED + ext.names)
    nd = len(inps)
    prior = (inps[0].model.CLalpha, CLALPHA_SIGMA)

    def thetas(x):
        sh = dict(zip(shared, x[: len(shared)]))
        out = []
        for j in range(nd):
            th = dict(NEUTRAL, **starts[j])
            th.update(sh)
            th.update(zip(OWN, x[len(shared) + 2 * j: len(shared) + 2 * j + 2]))
            out.append(th)
        return out

    def drop_r(j, th):
        return residuals(inps[j].data, model_xi(inps[j], th, ext))

    cache = {}

    def data_r(x):
        k = x.tobytes()
        if k not in cache:
            cache.clear()
            cache[k] = [drop_r(j, th) for j, th in enumerate(thetas(x))]
        return cache[k]

    def fun(x):
        r = data_r(x)
        return np.concatenate(r + [[(x[shared.index("CLalpha")] - prior[0]) / prior[1]]])

    def jac(x):
        r0 = data_r(x)
        ths = thetas(x)
        sizes = [len(r) for r in r0]
        J = np.zeros((sum(sizes) + 1, len(x)))
        off = np.concatenate([[0], np.cumsum(sizes)])
        names = shared + [k for _ in range(nd) for k in OWN]
        for i, name in enumerate(names):
            h = STEPS.get(name) or ext.steps[name]
            drops = range(nd) if i < len(shared) else [(i - len(shared)) // 2]
            for j in drops:
                th = dict(ths[j])
                th[name] += h
                J[off[j]:off[j + 1], i] = (drop_r(j, th) - r0[j]) / h
        J[-1, shared.index("CLalpha")] = 1 / prior[1]
        return J

    x0 = np.array([starts[0][k] for k in shared]
                  + [s[k] for s in starts for k in OWN])
    scale = np.array([SCALE.get(k) or ext.scales[k] for k in shared] + [0.5] * (2 * nd))
    sol = least_squares(fun, x0, jac=jac, method="lm", x_scale=scale, ftol=1e-7, xtol=1e-7,
                        max_nfev=max_nfev)
    r = np.concatenate(data_r(sol.x))
    J = jac(sol.x)
    s2 = float(r @ r) / max(len(r) - len(x0), 1)
    tau = float(np.mean([_tau(rr) for rr in data_r(sol.x)]))
    info = J[:-1].T @ J[:-1] / (s2 * tau)
    info[shared.index("CLalpha"), shared.index("CLalpha")] += 1 / prior[1] ** 2
    cov = safe_inverse(info)
    ths = thetas(sol.x)
    return CampaignFit({k: float(v) for k, v in zip(shared, sol.x)},
                       tuple({k: th[k] for k in OWN} for th in ths), float(r @ r), len(r),
                       {k: float(math.sqrt(max(cov[i, i], 0))) for i, k in enumerate(shared)},
                       tau)


def _tau(r: np.ndarray) -> float:
    from annulus.diagnose.channels import noise_time

    h = len(r) // 2
    return noise_time(np.stack([r[:h], r[h:]]))


def _start(fits: list[XiFit], ext: Extension) -> list[dict]:
    c = {k: float(np.median([f.theta[k] for f in fits])) for k in SHARED}
    if ext.names:
        c["Cmpalpha"] = 0.0
    return [dict(f.theta, **c) for f in fits]


def diagnose_campaign(inps: list[DiagnosisInput], fits: list[XiFit]) -> dict:
    """The campaign's test for `magnus`. `fits` are the drops' baseline fits
    (`Diagnosis.baseline`). Returns a JSON-ready dict with named_cause."""
    if len(inps) < 2 or len({round(i.data.p_rps, 2) for i in inps}) < 2:
        return {"named_cause": "none", "evidence": "a campaign test needs drops at two or "
                                                  "more roll rates"}
    p = np.array([i.data.p_rps for i in inps])
    cd = np.array([f.cdyn_given_clalpha[0] for f in fits])
    sd = np.array([max(f.cdyn_given_clalpha[1], 1e-6) for f in fits])
    w = 1 / sd ** 2
    A = np.column_stack([np.ones_like(p), p - np.average(p, weights=w)])
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    c = cov @ A.T @ (w * cd)
    slope, s_slope = float(c[1]), float(math.sqrt(cov[1, 1]))
    base = _fit(inps, _start(fits, NONE), NONE)
    mag = _fit(inps, _start(fits, MAGNUS), MAGNUS)
    n = base.n
    tau = min(base.tau, mag.tau)
    dbic = delta_bic(base.chi2, mag.chi2, n, tau, 1)
    held = _leave_one_out(inps, fits) if dbic >= BIC_MIN else math.nan
    named = "magnus" if dbic >= BIC_MIN and held < HELD_MAX else "none"
    ev = (f"Baseline C_dyn changes with roll rate by {slope:+.4f} +- {s_slope:.4f} per rps "
          f"({abs(slope) / s_slope:.1f} sigma) over p = {p.min():.2f}-{p.max():.2f} rps; a "
          f"shared Magnus moment C_mpalpha = {mag.theta['Cmpalpha']:.4f} +- "
          f"{mag.sigma['Cmpalpha']:.4f} gains delta BIC {dbic:.1f}")
    ev += (f", and predicts each drop left out with RMS ratio {held:.2f} against the "
           "baseline." if math.isfinite(held) else ".")
    return {
        "named_cause": named,
        "cdyn_vs_roll": {"slope_per_rps": slope, "sigma": s_slope,
                         "drops": [{"p_rps": float(pp), "C_dyn": float(v), "sigma": float(s)}
                                   for pp, v, s in zip(p, cd, sd)]},
        "baseline": {"C_dyn": base.theta["Cdyn"], "C_dyn_sigma": base.sigma["Cdyn"],
                     "C_malpha": base.theta["Cmalpha"]},
        "extended": {"effect": "magnus", "C_mpalpha": mag.theta["Cmpalpha"],
                     "C_mpalpha_sigma": mag.sigma["Cmpalpha"], "C_dyn": mag.theta["Cdyn"],
                     "C_dyn_sigma": mag.sigma["Cdyn"], "C_malpha": mag.theta["Cmalpha"]},
        "gain": {"delta_bic": dbic, "rms_ratio": math.sqrt(mag.chi2 / base.chi2),
                 "held_out_ratio": held},
        "evidence": ev,
    }


def _leave_one_out(inps, fits) -> float:
    ratios = []
    for j in range(len(inps)):
        rest = [i for k, i in enumerate(inps) if k != j]
        rf = [f for k, f in enumerate(fits) if k != j]
        if len({round(i.data.p_rps, 2) for i in rest}) < 2:
            continue
        b = _fit(rest, _start(rf, NONE), NONE, max_nfev=20)
        m = _fit(rest, _start(rf, MAGNUS), MAGNUS, max_nfev=20)
        rms = []
        for sh, ext in ((b.theta, NONE), (m.theta, MAGNUS)):
            th = dict(NEUTRAL, **fits[j].theta)
            th.update(sh)
            own = _own_only(inps[j], th, ext)
            rms.append(own)
        ratios.append(rms[1] / rms[0])
    return float(np.mean(ratios)) if ratios else math.nan


def _own_only(inp: DiagnosisInput, th: dict, ext: Extension) -> float:
    """RMS of a drop predicted with given shared coefficients, its own release tilt
    refitted (the one thing a left-out drop is allowed to set)."""
    from annulus.diagnose.xifit import fit_xi

    return fit_xi(inp, th, ext, hold=SHARED + ext.names, max_nfev=15).rms_deg
