"""Campaign fit: several drops of one model with shared aerodynamic coefficients.

The paper's summary (Jaffe 1971, Fig. 8) lists one C_dyn per drop, each read by eye. Here
C_dyn, C_mα and C_Lα are common to all drops of a model, and each drop keeps its own release
conditions (tilt and coning) and its measured roll rate. Drops at different roll rates also
break the single drop's C_Lα-C_dyn degeneracy: the slow mode's growth (Eq. 1) fixes
C_Lα(1 + r) - (m d²/I) C_dyn (1 - r), and r = P/(P² - 4M)^½ changes with p, so two roll rates
give two different combinations.

The covariance is the single-drop one (uncertainty.py) drop by drop: each drop's information
is scaled by its own s² τ, the informations are summed, and the priors (C_Lα, each p) added.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from annulus.match.fit import (
    Estimate,
    FitResult,
    fit_drop,
    json_num,
    reported_values,
    table_priors,
)
from annulus.match.forward import (
    CARRIED,
    COEFFS,
    ICS,
    NAMES,
    STEPS,
    DropData,
    all_residuals,
    solve_ics,
)
from annulus.match.problem import SCALE
from annulus.match.uncertainty import correlation, safe_inverse, scaled_information
from annulus.world.registry import Model


@dataclass(frozen=True)
class CampaignResult:
    """Shared coefficients of a model from several drops.

    Attributes
    ----------
    model : str
    params : dict of str to Estimate
        Cdyn, Cmalpha, CLalpha.
    names, correlation : tuple, ndarray
        Correlation of the shared coefficients.
    drops : tuple of dict
        Per drop: p_rps, params (alpha0_deg, phase0_deg, cone_deg, cone_az_deg as Estimate),
        rms_deg, n, s2, tau.
    converged : bool
    fixed : dict
    not_identifiable : dict
    clalpha_prior : tuple
    singles : tuple of FitResult
        The drops fitted one at a time (the starting point).
    """

    model: str
    params: dict[str, Estimate]
    names: tuple[str, ...]
    correlation: np.ndarray
    drops: tuple[dict, ...]
    converged: bool
    fixed: dict[str, float]
    not_identifiable: dict[str, str]
    clalpha_prior: tuple[float, float]
    singles: tuple[FitResult, ...] = field(default=(), repr=False)

    def value(self, name: str) -> float:
        return self.params[name].value

    def sigma(self, name: str) -> float:
        return self.params[name].sigma

    def to_json(self) -> dict:
        est = lambda e: {"value": json_num(e.value), "sigma": json_num(e.sigma)}
        return {
            "model": self.model,
            "params": {k: est(e) for k, e in self.params.items()},
            "correlation": {"names": list(self.names),
                            "matrix": [[json_num(v) for v in row] for row in self.correlation]},
            "drops": [{"p_rps": d["p_rps"], "rms_deg": json_num(d["rms_deg"]), "n": d["n"],
                       "s2": json_num(d["s2"]), "tau_frames": json_num(d["tau"]),
                       "params": {k: est(e) for k, e in d["params"].items()}}
                      for d in self.drops],
            "rms_deg": json_num(float(np.sqrt(np.mean([d["rms_deg"] ** 2 for d in self.drops])))),
            "n": int(sum(d["n"] for d in self.drops)),
            "converged": bool(self.converged),
            "fixed": {k: json_num(v) for k, v in self.fixed.items()},
            "not_identifiable": dict(self.not_identifiable),
            "clalpha_prior": {"mean": self.clalpha_prior[0], "sigma": self.clalpha_prior[1]},
        }


NC = len(COEFFS)


class _Campaign:
    """x = the shared COEFFS + [alpha0_x, alpha0_y, cone_x, cone_y] per drop. `priors`:
    Gaussian rows {coefficient: [(mean, sigma), ...]} (the table's, and each drop's fall)."""

    def __init__(self, datas: list[DropData], priors: dict[str, list[tuple[float, float]]]):
        self.datas, self.priors = datas, priors
        self.prior = priors["CLalpha"][0]
        self._cache: tuple[bytes, list[np.ndarray]] | None = None

    def theta(self, x: np.ndarray, j: int) -> dict[str, float]:
        own = x[NC + 4 * j: NC + 4 + 4 * j]
        return dict(zip(COEFFS, map(float, x[:NC])), **dict(zip(ICS, map(float, own))),
                    p_rps=self.datas[j].p_rps)

    def drop_residuals(self, x: np.ndarray) -> list[np.ndarray]:
        key = x.tobytes()
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, [all_residuals(d, self.theta(x, j))
                                 for j, d in enumerate(self.datas)])
        return self._cache[1]

    def _rows(self) -> list[tuple[int, float, float]]:
        return [(COEFFS.index(k), mu, sg) for k, g in self.priors.items() for mu, sg in g]

    def fun(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate(self.drop_residuals(x)
                              + [[(x[i] - mu) / sg for i, mu, sg in self._rows()]])

    def drop_jacobian(self, x: np.ndarray, j: int, names: list[str]) -> np.ndarray:
        """Forward differences of drop j's residuals over `names` (of CARRIED)."""
        d, th = self.datas[j], self.theta(x, j)
        r0 = self.drop_residuals(x)[j]
        J = np.empty((len(r0), len(names)))
        for c, k in enumerate(names):
            t2 = dict(th)
            t2[k] += STEPS[k]
            J[:, c] = (all_residuals(d, t2) - r0) / STEPS[k]
        return J

    def jac(self, x: np.ndarray) -> np.ndarray:
        rows = []
        for j in range(len(self.datas)):
            Jj = self.drop_jacobian(x, j, list(NAMES))
            block = np.zeros((Jj.shape[0], len(x)))
            block[:, :NC] = Jj[:, :NC]
            block[:, NC + 4 * j: NC + 4 + 4 * j] = Jj[:, NC:]
            rows.append(block)
        pr = self._rows()
        prior_rows = np.zeros((len(pr), len(x)))
        for r, (i, _, sg) in enumerate(pr):
            prior_rows[r, i] = 1.0 / sg
        return np.vstack(rows + [prior_rows])


def fit_campaign(tracks: list[pd.DataFrame | DropData], model: str | Model | None = None,
                 p_rps: list[float | None] | None = None, *,
                 clalpha_prior: tuple[float, float] | None = None,
                 max_nfev: int = 30) -> CampaignResult:
    """Fit shared C_dyn, C_mα, C_Lα and C_D to several drops of one model (each drop's
    complex yaw, and its c.g.'s path and fall where its track has them).

    Parameters
    ----------
    tracks : list of DataFrame or DropData
        Fused tracks (see `fit.fit_drop`).
    model : str or Model
        Required with DataFrames.
    p_rps : list, optional
        Measured roll rate per drop (None entries: from the track).
    clalpha_prior : (mean, sigma), optional
        Default (table value, `fit.PRIOR_REL` of it).
    max_nfev : int
        Budget of the joint Levenberg-Marquardt stage.

    Returns
    -------
    CampaignResult
    """
    p_rps = p_rps or [None] * len(tracks)
    datas = [t if isinstance(t, DropData) else DropData.from_track(t, model, p)
             for t, p in zip(tracks, p_rps)]
    if len({d.model.id for d in datas}) != 1:
        raise ValueError("a campaign is one model's drops")
    m = datas[0].model
    table = table_priors(m, None, clalpha_prior)
    singles = [fit_drop(d, clalpha_prior=table["CLalpha"]) for d in datas]
    # each drop's path weighted as its own fit found; each drop's fall a row on the shared C_D
    datas = [replace(d, path_weight=s.channels.get("lateral_path", {}).get("weight") or 1.0)
             for d, s in zip(datas, singles)]
    priors = {k: [v] for k, v in table.items()}
    priors["CD"] += [d.cd_fall for d in datas if d.cd_fall is not None]
    # Shared start: the singles' coefficient estimates combined by their information.
    F = np.zeros((NC, NC))
    b = np.zeros(NC)
    for s in singles:
        Fi = safe_inverse(s.cov_internal[:NC, :NC])
        F += Fi
        b += Fi @ np.array([s.theta[k] for k in COEFFS])
    c0 = np.linalg.solve(F, b)
    coeffs = dict(zip(COEFFS, map(float, c0)))
    x0 = list(c0)
    for d in datas:
        ics, _ = solve_ics(d, coeffs)
        x0 += [ics[k] for k in ICS]
    prob = _Campaign(datas, priors)
    scale = np.array([SCALE[k] for k in COEFFS] + [SCALE[k] for k in ICS] * len(datas))
    sol = least_squares(prob.fun, np.array(x0), jac=prob.jac, method="lm", x_scale=scale,
                        ftol=1e-6, xtol=1e-6, gtol=1e-10, max_nfev=max_nfev)
    return _summarize(prob, sol.x, bool(sol.success), singles)


def _summarize(prob: _Campaign, x: np.ndarray, converged: bool,
               singles: list[FitResult]) -> CampaignResult:
    datas, prior = prob.datas, prob.prior
    D = len(datas)
    # Global parameter order: shared NC, then per drop its 4 ICs and p.
    npar = NC + 5 * D
    info = np.zeros((npar, npar))
    prior_info = np.zeros(npar)
    for i, _, sg in prob._rows():
        prior_info[i] += 1.0 / sg ** 2
    stats = []
    for j, d in enumerate(datas):
        Jj = prob.drop_jacobian(x, j, list(CARRIED))
        r = prob.drop_residuals(x)[j]
        n_xi = 2 * d.n
        Fj, s2, tau = scaled_information(Jj[:n_xi], r[:n_xi], NC + 4 * D)
        if len(r) > n_xi:  # the path: its own s² τ
            Fj = Fj + scaled_information(Jj[n_xi:], r[n_xi:], NC + 4 * D)[0]
        idx = list(range(NC)) + list(range(NC + 5 * j, NC + 5 + 5 * j))
        info[np.ix_(idx, idx)] += Fj
        if d.p_sigma_rps > 0:
            prior_info[NC + 4 + 5 * j] = 1.0 / d.p_sigma_rps ** 2
        else:  # exact p: pin it
            prior_info[NC + 4 + 5 * j] = 1e30
        rms = float(np.sqrt(np.mean((r[:n_xi] * np.tile(d.sigma_deg, 2)) ** 2)))
        stats.append((idx, rms, s2, tau))
    cov = safe_inverse(info + np.diag(prior_info))
    drops = []
    for j, (idx, rms, s2, tau) in enumerate(stats):
        th = prob.theta(x, j)
        vals, crep = reported_values(th, cov[np.ix_(idx, idx)])
        sig = np.sqrt(np.clip(np.diag(crep), 0, None))
        names = ("alpha0_deg", "phase0_deg", "cone_deg", "cone_az_deg")
        drops.append({"p_rps": datas[j].p_rps, "n": datas[j].n, "rms_deg": rms, "s2": s2,
                      "tau": tau, "params": {k: Estimate(float(v), float(s))
                                             for k, v, s in zip(names, vals[NC:], sig[NC:])}})
    c3 = cov[:NC, :NC]
    params = {k: Estimate(float(x[i]), float(math.sqrt(c3[i, i]))) for i, k in enumerate(COEFFS)}
    notes = {}
    share = c3[2, 2] / prior[1] ** 2
    if share > 0.5:
        notes["CLalpha"] = f"set by its prior, not by the data ({share:.0%} of its variance)"
    for k in ("Cdyn", "Cmalpha"):
        if not params[k].sigma <= 0.5 * abs(params[k].value):
            notes[k] = f"relative sigma {params[k].sigma / max(abs(params[k].value), 1e-12):.2f}"
    m = datas[0].model
    fixed = {"Cmpalpha": 0.0, "Clp": 0.0}
    return CampaignResult(m.id, params, COEFFS, correlation(c3), tuple(drops), converged,
                          fixed, notes, prior, tuple(singles))
