"""Output-error fit of the 6-DOF simulation to one drop's fused complex-yaw history.

The simulator (physics/sixdof.py) is run with trial coefficients and release conditions and
its ξ = α_t exp(i·phase) compared with the fused track's, frame by frame, over the whole data
segment; Levenberg-Marquardt minimises the σ-weighted squared residuals of ξ's components.
This replaces the paper's procedure (Jaffe 1971, Figs. 5-7: three simulated curves for
C_dyn = -0.05, -0.10, -0.15 and the closest picked by eye) with an estimate and its
uncertainty.

C_Lα and C_dyn
--------------
The slow mode of Eq. (1) grows as exp(-χ(ζ + ψ)) with ζ + ψ = C_Lα(1 + r) - (m d²/I) C_dyn
(1 - r), r = P/(P² - 4M)^½: from the complex yaw alone a drop at near-terminal speed
constrains this one combination, and C_Lα and C_dyn come out correlated at 0.999 or more. The
c.g.'s swerve separates them: the lift turns with the precession and the path circles with
it, by an amount proportional to C_Lα and hardly moved by C_dyn. So where the track has the
c.g.'s lateral path it is fitted too (`forward.path_residuals`), and C_D from the fall
(`forward.cd_from_fall`). C_D, C_Lα, C_mα and C_dyn are all free; the models table's values
enter only as weak Gaussian priors of half WORLD.md's range (`PRIOR_REL`: 3%, 15%, 5% of
nominal), so a body off the table is measured, not assumed. Each channel is weighted by its
own noise and correlation time: after a first solve the path's residuals are scaled so that
their s² τ equals the complex yaw's, and the fit is repeated. The conditional result, C_dyn
if C_Lα were exactly the table's, is reported beside it (`cdyn_given_clalpha`), with the
slope dC_dyn/dC_Lα of the yaw's degeneracy line, as a diagnostic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from annulus.match.eq2 import eq2_check
from annulus.match.forward import CARRIED, COEFFS, ICS, NAMES, DropData, jacobian, sim_params
from annulus.match.problem import Problem
from annulus.match.profile import profile_cdyn
from annulus.match.start import start_values
from annulus.match.uncertainty import (
    condition,
    correlation,
    polar_transform,
    safe_inverse,
    scaled_information,
)
from annulus.physics.sixdof import SimParams
from annulus.world.registry import Model

# the table's coefficients as priors: sigma = half WORLD.md's range, relative to nominal
PRIOR_REL = {"CD": 0.03, "CLalpha": 0.15, "Cmalpha": 0.05}
CLALPHA_PRIOR_SIGMA = 0.09   # PRIOR_REL's for the 60-deg models' C_Lα of -0.60
REPORTED = ("Cdyn", "Cmalpha", "CLalpha", "CD", "alpha0_deg", "phase0_deg", "cone_deg",
            "cone_az_deg")
REL_SIGMA_MAX = 0.5      # a coefficient with sigma above half its value is not identified
PRIOR_SHARE_MAX = 0.5    # ... nor one whose variance is more than half the prior's
CONDITION_MAX = 1e6      # information matrix (correlation form) condition number
S2_MAX = 1.5             # reduced chi-square above which the baseline model is in doubt


class Estimate(NamedTuple):
    value: float
    sigma: float


@dataclass(frozen=True)
class FitResult:
    """One drop's fit.

    Attributes
    ----------
    model : str
    params : dict of str to Estimate
        Reported parameters (`REPORTED`): coefficients per rad, angles in deg.
    names, correlation : tuple, ndarray
        Correlation matrix of the reported parameters, in `names` order.
    rms_deg : float
        RMS of the components of the complex-yaw residual ξ_obs - ξ_sim (equals the per-
        component noise sigma for a perfect fit).
    n : int
        Frames used.
    converged : bool
    fixed : dict
        What was held fixed, with its value.
    not_identifiable : dict of str to str
        Parameters the drop does not determine, and why.
    cdyn_given_clalpha : dict
        ``clalpha``, ``value``, ``sigma`` (C_dyn at C_Lα = the prior mean, noise only) and
        ``slope`` (dC_dyn/dC_Lα along the data's degeneracy). The value is the linear
        prediction along the slope (a refit with C_Lα held agrees to ~1e-5).
    s2, tau : float
        Covariance scaling: reduced chi-square, residual autocorrelation time (frames).
    condition : float
        Condition number of the data's information matrix in correlation form.
    clalpha_prior : tuple or None
    theta : dict
        Internal best-fit parameters (`forward.NAMES`).
    cov_internal : ndarray
        Covariance of `theta` in `forward.CARRIED` order (NAMES and p_rps).
    p_rps : float
    free : tuple of str
        The internal parameters that were fitted.
    warnings : tuple of str
        Doubts about the fit as a whole: no convergence, or residuals far above the stated
        noise (s² > S2_MAX: the noise is underestimated or the baseline model of WORLD.md
        does not describe the drop; the covariance is inflated by s² τ either way, but an
        unmodelled effect also biases the estimates).
    profile : object or None
        A `profile.Profile` of C_dyn, when asked for.
    """

    model: str
    params: dict[str, Estimate]
    names: tuple[str, ...]
    correlation: np.ndarray
    rms_deg: float
    n: int
    converged: bool
    fixed: dict[str, float]
    not_identifiable: dict[str, str]
    cdyn_given_clalpha: dict[str, float]
    s2: float
    tau: float
    condition: float
    clalpha_prior: tuple[float, float] | None
    theta: dict[str, float] = field(repr=False)
    cov_internal: np.ndarray = field(repr=False)
    p_rps: float = 0.0
    free: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    profile: Any = None
    priors: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    eq2: dict | None = None

    def value(self, name: str) -> float:
        return self.params[name].value

    def sigma(self, name: str) -> float:
        return self.params[name].sigma

    def sim_params(self, model: Model, t_end_s: float = 40.0) -> SimParams:
        """The simulation of the best fit."""
        return sim_params(model, self.p_rps, self.theta, t_end_s)

    def to_json(self) -> dict:
        """The content of fit.json (non-finite numbers as null)."""
        out = {
            "model": self.model,
            "params": {k: {"value": json_num(e.value), "sigma": json_num(e.sigma)}
                       for k, e in self.params.items()},
            "correlation": {"names": list(self.names),
                            "matrix": [[json_num(v) for v in row] for row in self.correlation]},
            "rms_deg": json_num(self.rms_deg),
            "n": int(self.n),
            "converged": bool(self.converged),
            "fixed": {k: json_num(v) for k, v in self.fixed.items()},
            "not_identifiable": dict(self.not_identifiable),
            "cdyn_given_clalpha": {k: json_num(v) for k, v in self.cdyn_given_clalpha.items()},
            "clalpha_prior": (None if self.clalpha_prior is None else
                              {"mean": self.clalpha_prior[0], "sigma": self.clalpha_prior[1]}),
            "priors": {k: {"mean": json_num(v[0]), "sigma": json_num(v[1])}
                       for k, v in self.priors.items()},
            "channels": self.channels,
            "covariance_scaling": {"method": "reduced chi-square x residual autocorrelation "
                                   "time (Geyer initial positive sequence)",
                                   "s2": json_num(self.s2), "tau_frames": json_num(self.tau)},
            "condition_number": json_num(self.condition),
            "warnings": list(self.warnings),
        }
        if self.eq2 is not None:
            out["eq2"] = {k: json_num(v) for k, v in self.eq2.items()}
        if self.profile is not None:
            out["profile_cdyn"] = self.profile.to_json()
        return out


def json_num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def table_priors(m: Model, cd_fall: tuple[float, float] | None = None,
                 clalpha_prior: tuple[float, float] | None = None
                 ) -> dict[str, tuple[float, float]]:
    """Gaussian priors {name: (mean, sigma)}: the table's C_D, C_Lα and C_mα with sigma
    `PRIOR_REL` of nominal (C_Lα's replaced by `clalpha_prior` if given), C_D's combined
    with the fall's measurement."""
    pri = {k: (float(getattr(m, k)), r * abs(float(getattr(m, k))))
           for k, r in PRIOR_REL.items()}
    if clalpha_prior is not None:
        pri["CLalpha"] = (float(clalpha_prior[0]), float(clalpha_prior[1]))
    if cd_fall is not None and np.all(np.isfinite(cd_fall)) and cd_fall[1] > 0:
        (m0, s0), (m1, s1) = pri["CD"], cd_fall
        w0, w1 = s0 ** -2, s1 ** -2
        pri["CD"] = ((w0 * m0 + w1 * m1) / (w0 + w1), (w0 + w1) ** -0.5)
    return pri


def fit_drop(track: pd.DataFrame | DropData, model: str | Model | None = None,
             p_rps: float | None = None, *, clalpha_prior: tuple[float, float] | None = None,
             fit_clalpha: bool = True, fit_nutation: bool = True, fit_cd: bool = True,
             start: dict[str, float] | None = None, max_nfev: int = 40,
             profile: bool = False) -> FitResult:
    """Fit C_dyn, C_mα, C_Lα, C_D and the release conditions of one drop.

    Parameters
    ----------
    track : DataFrame or DropData
        Fused track: t_s, alpha_t_deg, phase_deg, sigma_alpha_deg (and p_rps, speed_fps, the
        c.g.'s lateral path cg_x_ft, cg_y_ft, sigma_cg_lateral_ft).
    model : str or Model
        Required with a DataFrame.
    p_rps : float, optional
        Measured roll rate, held fixed (default: the track's median p_rps).
    clalpha_prior : (mean, sigma), optional
        Gaussian prior on C_Lα; default (table value, `PRIOR_REL` of it).
    fit_clalpha : bool
        False holds C_Lα at the prior mean; its prior sigma is still propagated into the
        covariance along the degeneracy (σ² = σ_cond² + (dC_dyn/dC_Lα · σ_prior)²), so
        C_dyn's sigma stays honest.
    fit_nutation : bool
        False holds the release coning (the K1 mode) at zero.
    fit_cd : bool
        False holds C_D at its prior's mean (the table's, with the fall's if measured).
    start : dict, optional
        Starting values of internal parameters (`forward.NAMES`) overriding the search.
    max_nfev : int
        Simulation budget of the Levenberg-Marquardt stage (each Jacobian costs one run per
        free parameter on top of that).
    profile : bool
        Also compute the profile likelihood of C_dyn (`profile.profile_cdyn`, ~1 s more).

    Returns
    -------
    FitResult
    """
    data = track if isinstance(track, DropData) else DropData.from_track(track, model, p_rps)
    m = data.model
    priors = table_priors(m, data.cd_fall, clalpha_prior)
    prior = priors["CLalpha"]
    theta = start_values(data, prior[0], fit_nutation)
    theta["CD"] = priors["CD"][0]
    if not fit_nutation:
        theta.update(cone_x_deg=0.0, cone_y_deg=0.0)
    theta.update(start or {})
    free = [k for k in NAMES if (fit_clalpha or k != "CLalpha") and (fit_cd or k != "CD")
            and (fit_nutation or not k.startswith("cone"))]
    prob = Problem(data, theta, free, priors)
    sol = prob.solve(max_nfev)
    if data.has_path:
        # each channel by its own noise and correlation time: the path's residuals scaled to
        # the yaw's s² τ, then solved again from there
        w = balanced_path_weight(data, prob.data_residuals(sol.x), len(free))
        data = replace(data, path_weight=w)
        prob = Problem(data, prob.unpack(sol.x), free, priors)
        sol = prob.solve(max_nfev)
    theta = prob.unpack(sol.x)
    fixed = {"p_rps": data.p_rps, "p_sigma_rps": data.p_sigma_rps, "Cmpalpha": 0.0, "Clp": 0.0}
    if not fit_cd:
        fixed["CD"] = theta["CD"]
    if not fit_clalpha:
        fixed["CLalpha"] = theta["CLalpha"]
    if not fit_nutation:
        fixed.update(cone_deg=0.0)
    res = summarize(data, theta, free, priors, bool(sol.success), fixed)
    res = replace(res, eq2=eq2_check(data, res))
    if profile:
        res = replace(res, profile=profile_cdyn(data, res))
    return res


def balanced_path_weight(data: DropData, r: np.ndarray, n_par: int) -> float:
    """The factor on the path's residuals that gives them the complex yaw's s² τ."""
    n_xi = 2 * data.n
    _, s2x, tx = scaled_information(np.zeros((n_xi, 0)), r[:n_xi], n_par)
    rp = r[n_xi:] / data.path_weight
    _, s2p, tp = scaled_information(np.zeros((len(rp), 0)), rp, n_par)
    if not (s2p > 0 and tp > 0):
        return data.path_weight
    # a statistical estimate: 3 figures, so rounding in the residuals' sums cannot steer the
    # second solve
    return float(f"{math.sqrt(s2x * tx / (s2p * tp)):.3g}")


def summarize(data: DropData, theta: dict[str, float], free: list[str],
              priors: dict[str, tuple[float, float]] | tuple[float, float], converged: bool,
              fixed: dict[str, float]) -> FitResult:
    """Covariance, reported parameters and identifiability at a solution `theta`.

    The Jacobian is taken over the free parameters, C_Lα and the roll rate (always: when C_Lα
    is held, and for the measured p, their prior uncertainty is propagated through the
    linearised model). A free C_Lα gives the linearised posterior (data information plus
    prior); a held one gives the conditional covariance plus the prior's variance along
    the degeneracy slopes.
    """
    if isinstance(priors, tuple):
        priors = {"CLalpha": priors}
    prior = priors["CLalpha"]
    theta = dict(theta, p_rps=data.p_rps)
    carry = [k for k in CARRIED if k in free or k == "CLalpha"
             or (k == "p_rps" and data.p_sigma_rps > 0)]
    r, J = jacobian(data, theta, carry)
    # each channel's information scaled by its own s² τ
    n_xi = 2 * data.n
    info, s2, tau = scaled_information(J[:n_xi], r[:n_xi], len(free))
    channels = {"complex_yaw": {"n": int(data.n), "s2": json_num(s2), "tau_frames":
                                json_num(tau)}}
    if len(r) > n_xi:
        info_p, s2p, taup = scaled_information(J[n_xi:], r[n_xi:], len(free))
        info = info + info_p
        channels["lateral_path"] = {"n": int(len(data.cg_t_s)), "s2": json_num(s2p),
                                    "tau_frames": json_num(taup),
                                    "weight": json_num(data.path_weight),
                                    "rms_in": json_num(12 * float(np.sqrt(np.mean(
                                        (r[n_xi:] / data.path_weight * np.tile(
                                            data.cg_sigma_ft, 2)) ** 2))))}
    if data.cd_fall is not None:
        channels["fall"] = {"CD": json_num(data.cd_fall[0]), "sigma": json_num(data.cd_fall[1])}
    ia = carry.index("CLalpha")
    prior_info = np.zeros(len(carry))
    for k, (_, sg) in priors.items():
        if k in carry:
            prior_info[carry.index(k)] = 1.0 / sg ** 2
    if "p_rps" in carry:
        prior_info[carry.index("p_rps")] = 1.0 / data.p_sigma_rps ** 2
    # Conditional on C_Lα (noise and p only), and the slopes d(others)/dC_Lα of the data's
    # degeneracy (the regression of the other estimates on a given C_Lα).
    others = [i for i in range(len(carry)) if i != ia]
    cov_o = safe_inverse((info + np.diag(prior_info))[np.ix_(others, others)])
    slopes = -cov_o @ info[others, ia]
    if "CLalpha" in free:
        cov_c = safe_inverse(info + np.diag(prior_info))
    else:
        # Held at the prior mean: the estimates are the conditional ones, off by
        # slopes · (C_Lα_true - mean), so the prior's variance adds along the slopes.
        cov_c = np.empty((len(carry), len(carry)))
        sp2 = prior[1] ** 2
        cov_c[np.ix_(others, others)] = cov_o + np.outer(slopes, slopes) * sp2
        cov_c[others, ia] = cov_c[ia, others] = slopes * sp2
        cov_c[ia, ia] = sp2
    io = others.index(carry.index("Cdyn"))
    slope = float(slopes[io])
    cond = {"clalpha": prior[0],
            "value": theta["Cdyn"] + slope * (prior[0] - theta["CLalpha"]),
            "sigma": float(math.sqrt(cov_o[io, io])),
            "slope": slope}
    # Internal covariance over all CARRIED (held ones: zero).
    cov = np.zeros((len(CARRIED), len(CARRIED)))
    idx = [CARRIED.index(k) for k in carry]
    cov[np.ix_(idx, idx)] = cov_c
    values, cov_rep = reported_values(theta, cov)
    sig = np.sqrt(np.clip(np.diag(cov_rep), 0, None))
    sig = np.where(np.isnan(np.diag(cov_rep)), np.nan, sig)
    params = {k: Estimate(float(v), float(s)) for k, v, s in zip(REPORTED, values, sig)}
    fi = [carry.index(k) for k in free]
    F_free = info[np.ix_(fi, fi)]
    notes = _identifiability(params, cov_c[ia, ia], prior, free, F_free)
    # how much of each priored coefficient's information came from the data: 1 - posterior
    # variance over the prior's (0: the prior alone, 1: the data alone)
    channels["information_from_data"] = {
        k: json_num(1.0 - cov_c[carry.index(k), carry.index(k)] / priors[k][1] ** 2)
        for k in priors if k in carry and k in free}
    rms = float(np.sqrt(np.mean((r[:n_xi] * np.tile(data.sigma_deg, 2)) ** 2)))
    warn = []
    if not converged:
        warn.append("the optimiser stopped before converging")
    if s2 > S2_MAX:
        warn.append(f"residuals are {math.sqrt(s2):.1f} times the stated noise (s2 = {s2:.3g}, "
                    f"tau = {tau:.3g} frames): the noise is underestimated or the baseline "
                    "model does not describe this drop")
    return FitResult(data.model.id, params, REPORTED, correlation(cov_rep), rms, data.n,
                     converged, fixed, notes, cond, s2, tau, condition(F_free), prior,
                     dict(theta), cov, data.p_rps, tuple(free), tuple(warn), None,
                     dict(priors), channels)


def reported_values(theta: dict[str, float], cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Internal (Cartesian) values and covariance to REPORTED (polar) ones, delta method."""
    T = np.zeros((len(REPORTED), len(CARRIED)))
    nc = len(COEFFS)
    for i in range(nc):
        T[i, i] = 1.0
    vals = [theta["Cdyn"], theta["Cmalpha"], theta["CLalpha"], theta["CD"]]
    for j, (xn, yn) in enumerate([ICS[0:2], ICS[2:4]]):
        x, y = theta[xn], theta[yn]
        mag = math.hypot(x, y)
        vals += [mag, math.degrees(math.atan2(y, x)) % 360.0 if mag > 0 else 0.0]
        T[nc + 2 * j:nc + 2 + 2 * j, NAMES.index(xn):NAMES.index(xn) + 2] = \
            polar_transform(x, y)
    with np.errstate(invalid="ignore"):
        C = T @ cov @ T.T
    return np.array(vals), C


_REPORTED_OF = {"alpha0_x_deg": "alpha0_deg", "alpha0_y_deg": "alpha0_deg",
                "cone_x_deg": "cone_deg", "cone_y_deg": "cone_deg"}


def _identifiability(params: dict[str, Estimate], var_cla: float, prior: tuple[float, float],
                     free: list[str], info: np.ndarray) -> dict[str, str]:
    """Statements of what the drop does not determine: a coefficient whose relative sigma
    exceeds REL_SIGMA_MAX, C_Lα when its posterior is mostly prior, an azimuth whose
    magnitude is within 2 sigma of zero, and the parameters of the weakest direction of the
    free parameters' information matrix when its condition exceeds CONDITION_MAX."""
    notes: dict[str, str] = {}
    for k in ("Cdyn", "Cmalpha"):
        e = params[k]
        if not e.sigma <= REL_SIGMA_MAX * abs(e.value):
            notes[k] = f"relative sigma {e.sigma / max(abs(e.value), 1e-12):.2f}"
    share = var_cla / prior[1] ** 2
    if "CLalpha" not in free:
        notes["CLalpha"] = "held at its prior mean; the prior's sigma is propagated"
    elif share > PRIOR_SHARE_MAX:
        notes["CLalpha"] = (f"set by its prior, not by the data (posterior variance "
                            f"{share:.0%} of the prior's)")
    for mag, az in (("alpha0_deg", "phase0_deg"), ("cone_deg", "cone_az_deg")):
        if mag == "cone_deg" and not any(k.startswith("cone") for k in free):
            continue
        e = params[mag]
        if not e.value > 2 * e.sigma:
            notes[az] = f"{mag} = {e.value:.3g} is within 2 sigma of zero"
    kappa = condition(info)
    if kappa > CONDITION_MAX:
        d = np.sqrt(np.diag(info))
        _, V = np.linalg.eigh(info / np.outer(d, d))
        for i in np.flatnonzero(np.abs(V[:, 0]) > 0.3):
            notes.setdefault(_REPORTED_OF.get(free[i], free[i]),
                             f"in the information matrix's weakest direction "
                             f"(condition {kappa:.2g})")
    return notes
