"""A fit of a rendered drop against the renderer's truth: the bars of issue 5.

Only benchmarks and tests call this; the analysis never reads truth.

For a clean drop (no effect, the models table's coefficients) rendered from a description:

- C_dyn within `CDYN_TOL` of the truth with C_Lα at the models table's value, the prior's
  mean (`FitResult.cdyn_given_clalpha`: the fit's C_dyn moved along the data's C_Lα-C_dyn
  degeneracy to C_Lα = the prior mean; here the table value is also the truth);
- the truth inside the fit's 2-sigma interval of C_dyn (the reported, marginal C_dyn, C_Lα
  free under its prior, whose sigma carries the C_Lα uncertainty);
- C_mα within `CMALPHA_TOL` (relative) of the truth. Without the nonlinear static term
  (k2 = 0) the simulator's C_mα is one constant, so the fit's value (which holds k2 at 0)
  is to be compared with the description's, that is the table's, value directly.
"""

from __future__ import annotations

import math

from annulus.match.fit import FitResult

CDYN_TOL = 0.005
CMALPHA_TOL = 0.03
K_SIGMA = 2.0


def score(fit: FitResult, cdyn_true: float, cmalpha_true: float) -> dict:
    """The fit's numbers against the truth and whether each bar is met."""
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
