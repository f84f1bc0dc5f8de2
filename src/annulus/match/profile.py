"""Profile likelihood of C_dyn: refit everything else at a grid of fixed C_dyn values.

Where the covariance is a local, linear statement, the profile shows the actual shape of the
misfit along C_dyn, including the C_Lα-C_dyn trade (C_Lα is refitted under its prior at
each point; for a fit that held C_Lα the profile is conditional on it, and the prior's share
of C_dyn's sigma is in the fit's covariance only). The objective is the same one the covariance is built from: the data's chi-square
divided by s² τ (see uncertainty.py) plus the prior's, so for a linear problem the profile is a
parabola of curvature 1/σ² and its Δ = 1 interval is the 1-sigma interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from annulus.match.forward import CARRIED, DropData
from annulus.match.problem import Problem


@dataclass(frozen=True)
class Profile:
    """Δχ²(C_dyn) with the other parameters refitted; interval where Δχ² <= 1 (NaN where the
    profile does not reach 1 inside the grid)."""

    cdyn: np.ndarray
    delta_chi2: np.ndarray
    best: float
    lo: float
    hi: float

    @property
    def sigma(self) -> float:
        """Half-width of the Δχ² <= 1 interval."""
        return 0.5 * (self.hi - self.lo)

    def to_json(self) -> dict:
        f = lambda v: float(v) if math.isfinite(v) else None
        return {"cdyn": [float(v) for v in self.cdyn],
                "delta_chi2": [float(v) for v in self.delta_chi2],
                "best": f(self.best), "interval": [f(self.lo), f(self.hi)]}


def _crossing(x: np.ndarray, y: np.ndarray, level: float = 1.0) -> float:
    """First x where y, walking along x from x[0], rises through `level` (NaN if never)."""
    for i in range(1, len(x)):
        if y[i] >= level > y[i - 1]:
            return float(x[i - 1] + (level - y[i - 1]) * (x[i] - x[i - 1]) / (y[i] - y[i - 1]))
    return float("nan")


def profile_cdyn(data: DropData, fit, span_sigma: float = 3.0, n: int = 9,
                 max_nfev: int = 10) -> Profile:
    """Profile of C_dyn around a fit.

    Parameters
    ----------
    data : DropData
        The drop that was fitted.
    fit : FitResult
        Its fit (for the start, the free parameters, the prior and the s² τ scaling).
    span_sigma, n : float, int
        Grid of `n` C_dyn values over ±span_sigma of the fit's sigma.
    max_nfev : int
        Budget per refit (each starts from the covariance's conditional mean, so one or two
        iterations suffice).
    """
    free = [k for k in fit.free if k != "Cdyn"]
    prior = fit.priors or fit.clalpha_prior
    w = fit.channels.get("lateral_path", {}).get("weight")
    if w:
        data = replace(data, path_weight=w)
    c0, s0 = fit.theta["Cdyn"], fit.sigma("Cdyn")
    cov = fit.cov_internal
    ic = CARRIED.index("Cdyn")
    scale = fit.s2 * fit.tau

    def objective(prob: Problem, x: np.ndarray) -> float:
        d, p = prob.chi2(x)
        return d / scale + p

    base = Problem(data, fit.theta, free, prior)
    f0 = objective(base, base.x0())
    grid = c0 + s0 * np.linspace(-span_sigma, span_sigma, n)
    out = []
    for c in grid:
        th = dict(fit.theta)
        # Start at the conditional mean of the others given C_dyn = c (linear regression).
        for k in free:
            j = CARRIED.index(k)
            th[k] += cov[j, ic] / cov[ic, ic] * (c - c0)
        th["Cdyn"] = float(c)
        prob = Problem(data, th, free, prior)
        sol = prob.solve(max_nfev)
        out.append(objective(prob, sol.x))
    delta = np.array(out) - f0
    best, dbest = c0, 0.0
    if delta.min() < 0:  # a refit found a better optimum than the fit: measure from it
        k = int(np.argmin(delta))
        best, dbest = float(grid[k]), float(delta[k])
        delta = delta - dbest
    # Walk out from the optimum on each side; interpolate √Δ, which is linear in C_dyn for a
    # parabolic profile, so the crossing is exact in the linear case.
    x = np.append(grid, c0)
    y = np.sqrt(np.clip(np.append(delta, -dbest), 0, None))
    o = np.argsort(x)
    x, y = x[o], y[o]
    k = int(np.searchsorted(x, best))
    hi = _crossing(x[k:], y[k:])
    lo = _crossing(x[:k + 1][::-1], y[:k + 1][::-1])
    return Profile(grid, delta, best, lo, hi)
