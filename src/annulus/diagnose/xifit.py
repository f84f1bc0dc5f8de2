"""The output-error fit of the 6-DOF to the fused complex yaw, with or without an extension.

The same machinery as `match.fit` (σ-weighted components of ξ, C_Lα under its Gaussian
prior, Levenberg-Marquardt on forward-difference Jacobians, covariance scaled by s²τ), over
the baseline's parameters (C_dyn, C_mα, C_Lα, the release tilt and the release coning: every
release leaves a small transverse rate, WORLD.md) plus an extension's (`extensions`). A
body-fixed line's parameters enter linearly, so their Jacobian columns are exact and cost no
simulation.

Where the drop has the c.g.'s path, every fit matches it too (`match.forward.path_residuals`:
the swerve, the lift turning with the precession), so that each model, extended or not,
measures its own C_Lα, under the table's weak prior (15% of nominal, half WORLD.md's range).
Each channel's noise is profiled out on its own, in the covariance and in `gain` (the ΔBIC of
one fit over another); the path's weight in the objective is set, as in the match fit, from
the fit's own residuals (the two channels' s² τ). C_D is held at the fall's in the model
search (`DiagnosisInput.aero`; a free one would take up a wrong model's misfit) and its
sigma carried in the covariance, as the measured roll rate's is (`held_nuisances`); the
chosen models are then solved with C_D free under the fall's prior (`refine`): held, its
error would scale every fitted coefficient. Without a path C_Lα keeps the table's prior (or
a measured one in `aero`). The release coning is
bounded by what a release leaves (`RELEASE_RATE_MAX`, through a tanh map of its magnitude),
except in the fits of `nutation`, whose coning is WORLD.md's 10 deg.

The simulation steps 5 ms (`DT_S`): with the trajectory's cubic-Hermite interpolation the
complex yaw then differs from a 1-ms run by under 1e-4 deg at any sample time (roll rates to
2.6 rps, coning to 10 deg), far below the fused noise, at 2.5 times less cost than the
match fit's 2 ms; the diagnosis fits eleven models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from annulus.diagnose.channels import delta_bic
from annulus.diagnose.extensions import NEUTRAL, Extension
from annulus.diagnose.inputs import DiagnosisInput
from annulus.match.fit import balanced_path_weight
from annulus.match.forward import (
    STEPS,
    DropData,
    path_residuals,
    residuals,
    sim_params,
    simulate_obs,
    simulate_xi,
)
from annulus.match.problem import SCALE
from annulus.match.uncertainty import safe_inverse, scaled_information
from annulus.physics.sixdof import RELEASE_RATE_MAX, SimParams, release_cone_deg, simulate

DT_S = 5.0e-3
RELEASE = ("cone_x_deg", "cone_y_deg")   # the release coning (WORLD.md: every release has one)
BASE = ("Cdyn", "Cmalpha", "CLalpha", "alpha0_x_deg", "alpha0_y_deg") + RELEASE
CLALPHA_SIGMA = 0.1   # the table's C_Lα prior without a measurement (as match.fit's, rounded)
CD_PRIOR_REL = 0.03        # C_D without a fall: the table's, half WORLD.md's range
CD_MOVE = 4.0              # sigma of its prior by which `refine` may move C_D
CLALPHA_PRIOR_REL = 0.15   # with the swerve in the fit: half WORLD.md's range (as match.fit's)
REWEIGH = 0.25   # the path's weight is re-solved for when its s² τ balance moves it by more
U_STEP = 0.01             # the Jacobian's step in the bounded coning's internal u
START_MAX = 0.5           # the bounded coning's start, at most this fraction of the bound
P_MOVE = 1.0   # the release roll rate is solved for again when its run moves it by more
#                than this many of the measured rate's sigma (at least P_FLOOR_RPS)
P_FLOOR_RPS = 1e-3


def clalpha_prior(inp: DiagnosisInput, path: bool | None = None) -> tuple[float, float]:
    """C_Lα's Gaussian prior (mean, sigma): with the path in the fit (`path`, default: the
    drop has one) the table's, weak; else a measured one in `aero`, else the table's."""
    nominal = inp.model.CLalpha
    if inp.data.has_path if path is None else path:
        return nominal, CLALPHA_PRIOR_REL * abs(nominal)
    return inp.aero.get("CLalpha", (nominal, CLALPHA_SIGMA))


@dataclass(frozen=True)
class XiFit:
    ext: Extension
    theta: dict[str, float]
    free: tuple[str, ...]
    chi2: float           # σ-weighted data chi-square
    rms_deg: float        # RMS of the residual's components
    n: int                # residual components (2 per sample)
    sigma: dict[str, float]
    s2: float
    tau: float
    converged: bool
    resid_deg: np.ndarray  # complex residual ξ_obs - ξ_model per sample
    cdyn_given_clalpha: tuple[float, float] = (math.nan, math.nan)
    cov: np.ndarray | None = None   # covariance of `free`, in that order
    release_bound: bool = True      # the coning held within a release's (False: nutation's)
    chi2_path: float = 0.0          # the path's part of `chi2`, at `path_weight`
    n_path: int = 0                 # its residual components (2 per sample; 0: no path)
    tau_path: float = 1.0           # their correlation time (whitened: about 1)
    path_weight: float = 1.0        # the drop's common weight of the path (`DropData`)
    solved_weight: float = 1.0      # the path's weight this fit was solved with (s² τ balance)

    @property
    def chi2_xi(self) -> float:
        return self.chi2 - self.chi2_path

    @property
    def cdyn(self) -> tuple[float, float]:
        return self.theta["Cdyn"], self.sigma.get("Cdyn", math.nan)


def sim_of(inp: DiagnosisInput, theta: dict[str, float], ext: Extension, t_end: float
           ) -> SimParams:
    """The simulator's parameters of a model: the release roll rate is theta's ``p_rps``
    where a fit set it (`release_roll_rate`), else the drop's measured (median) one."""
    sp = sim_params(inp.model, inp.data.p_rps, theta, t_end, DT_S)
    return replace(sp, **ext.sim(theta)) if ext.sim else sp


def release_roll_rate(inp: DiagnosisInput, theta: dict[str, float], ext: Extension,
                      sel: np.ndarray) -> float:
    """The release roll rate whose run has the roll rate measured over the samples `sel`:
    the measured rate less the run's own change of it since release, median over their span.

    The drop's median rate is the release's only while the model keeps p constant. A side
    moment fixed in the body turns p once the tilt is large (a forcing that resonates to
    tens of degrees moves it by 10%); a run released at the median would then take the
    difference up in C_mα and C_dyn."""
    p0 = theta.get("p_rps", inp.data.p_rps)
    ts = inp.data.t_s[sel]
    m = (inp.p_t_s >= ts.min()) & (inp.p_t_s <= ts.max()) & np.isfinite(inp.p_rps)
    if m.sum() < 10:
        return p0
    t = inp.p_t_s[m]
    sp = sim_of(inp, theta, ext, float(t.max()))
    try:
        w = simulate(sp, stop_at_net=False).states_at(t)[3][:, 0] / (2 * math.pi)
    except (ZeroDivisionError, FloatingPointError, ValueError):
        return p0
    if not np.all(np.isfinite(w)):
        return p0
    return float(np.median(inp.p_rps[m] - (w - sp.p_rps)))


def _line_basis(inp: DiagnosisInput, sel: np.ndarray) -> np.ndarray:
    # a body-fixed direction in B, seen in the fused tilt through the light's share of it
    g = np.exp(-1j * inp.roll_rad[sel])
    return g if inp.light_share is None else g * inp.light_share[sel]


def _with_line(inp: DiagnosisInput, theta: dict[str, float], ext: Extension, sel, xi):
    if ext.line:
        xi = xi + complex(theta["line_x_deg"], theta["line_y_deg"]) * _line_basis(inp, sel)
    return xi


def model_xi(inp: DiagnosisInput, theta: dict[str, float], ext: Extension,
             sel: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """Modelled ξ (deg) at the data's samples `sel` (or at times `t`, without a line)."""
    if t is not None:
        return simulate_xi(sim_of(inp, theta, ext, float(t[-1])), t)
    sel = np.arange(inp.data.n) if sel is None else sel
    ts = inp.data.t_s[sel]
    return _with_line(inp, theta, ext, sel, simulate_xi(sim_of(inp, theta, ext,
                                                                float(ts[-1])), ts))


def model_obs(inp: DiagnosisInput, theta: dict[str, float], ext: Extension,
              sel: np.ndarray, cg_t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Modelled ξ (deg) at samples `sel` and the c.g.'s lateral path (ft) at `cg_t_s`."""
    ts = inp.data.t_s[sel]
    sp = sim_of(inp, theta, ext, float(max(ts.max(), cg_t_s[-1])))
    xi, cg = simulate_obs(sp, ts, cg_t_s)
    return _with_line(inp, theta, ext, sel, xi), cg


def path_within(data: DropData, t_s: np.ndarray) -> DropData:
    """`data` with its path cut to the span of the samples `t_s` (none left under 20)."""
    if not data.has_path:
        return data
    m = (data.cg_t_s >= t_s.min()) & (data.cg_t_s <= t_s.max())
    if m.sum() < 20:
        return replace(data, cg_t_s=None, cg_xy_ft=None, cg_sigma_ft=None)
    return replace(data, cg_t_s=data.cg_t_s[m], cg_xy_ft=data.cg_xy_ft[m],
                   cg_sigma_ft=data.cg_sigma_ft[m])


class _Problem:
    """The fit's residuals and Jacobian over the vector x of the free parameters. With
    `cone_max` the release coning enters x as u, cone = cone_max tanh(|u|) u/|u|: smooth,
    and never beyond the bound."""

    def __init__(self, inp, theta, free, ext, sel, prior, cone_max=None, sub=None):
        self.inp, self.theta, self.free, self.ext, self.sel = inp, dict(theta), list(free), \
            ext, sel
        self.prior = prior
        self.cone_max = cone_max if "cone_x_deg" in self.free else None
        d = inp.data
        self.sub = sub if sub is not None else path_within(
            replace(d, t_s=d.t_s[sel], xi_deg=d.xi_deg[sel], sigma_deg=d.sigma_deg[sel]),
            d.t_s[sel])
        self._key, self._r = None, None

    def _cone_ix(self):
        return self.free.index("cone_x_deg"), self.free.index("cone_y_deg")

    def pack(self, theta) -> np.ndarray:
        x = np.array([theta[k] for k in self.free], float)
        if self.cone_max is not None:
            i, j = self._cone_ix()
            c = math.hypot(x[i], x[j])
            if c > 0:
                # a start at most halfway to the bound, where tanh is not yet flat: a start
                # on it (another model's coning pinned there) would hardly move
                u = math.atanh(min(c / self.cone_max, START_MAX))
                x[i], x[j] = x[i] * u / c, x[j] * u / c
        return x

    def unpack(self, x):
        th = dict(self.theta)
        th.update(zip(self.free, map(float, x)))
        if self.cone_max is not None:
            i, j = self._cone_ix()
            u = math.hypot(x[i], x[j])
            f = self.cone_max * math.tanh(u) / u if u > 0 else 0.0
            th["cone_x_deg"], th["cone_y_deg"] = float(x[i] * f), float(x[j] * f)
        return th

    def data_r(self, x):
        if self._key != x.tobytes():
            self._key = x.tobytes()
            self._r = self._residuals(self.unpack(x))
        return self._r

    def _residuals(self, th):
        if not self.sub.has_path:
            return residuals(self.sub, model_xi(self.inp, th, self.ext, self.sel))
        xi, cg = model_obs(self.inp, th, self.ext, self.sel, self.sub.cg_t_s)
        return np.concatenate([residuals(self.sub, xi), path_residuals(self.sub, cg)])

    def fun(self, x):
        r = self.data_r(x)
        return np.append(r, [(x[self.free.index(k)] - mu) / sd
                             for k, (mu, sd) in self.prior.items() if k in self.free])

    def jac(self, x):
        r0 = self.data_r(x)
        th0 = self.unpack(x)
        J = np.empty((len(r0), len(self.free)))
        sig = self.sub.sigma_deg
        for j, k in enumerate(self.free):
            if k in ("line_x_deg", "line_y_deg"):
                g = _line_basis(self.inp, self.sel) * (1 if k == "line_x_deg" else 1j)
                J[:, j] = -np.concatenate([g.real / sig, g.imag / sig,
                                           np.zeros(len(r0) - 2 * len(sig))])
                continue
            if self.cone_max is not None and k in RELEASE:
                h = U_STEP
                x1 = np.array(x, float)
                x1[j] += h
                J[:, j] = (self._residuals(self.unpack(x1)) - r0) / h
                continue
            h = STEPS.get(k) or self.ext.steps[k]
            th = dict(th0)
            th[k] += h
            J[:, j] = (self._residuals(th) - r0) / h
        ks = [k for k in self.prior if k in self.free]
        rows = np.zeros((len(ks), len(self.free)))
        for i, k in enumerate(ks):
            rows[i, self.free.index(k)] = 1.0 / self.prior[k][1]
        return np.vstack([J, rows])


def cd_prior(inp: DiagnosisInput) -> tuple[float, float]:
    """C_D's Gaussian prior (mean, sigma): the fall's (`aero`), else the table's with
    `CD_PRIOR_REL` of nominal."""
    m = inp.model
    return inp.aero.get("CD", (m.CD, CD_PRIOR_REL * m.CD))


def held_nuisances(inp: DiagnosisInput, theta: dict[str, float], free: list[str]
                   ) -> dict[str, tuple[float, float]]:
    """{name: (value, sigma)} of the parameters a fit holds but whose uncertainty its
    covariance carries: C_D where it is not free (at its prior), and the measured roll rate
    (where the model takes it as measured)."""
    out = {}
    if "CD" not in free:
        out["CD"] = (theta["CD"], cd_prior(inp)[1])
    if inp.data.p_sigma_rps > 0 and "p0_rps" not in theta:
        out["p_rps"] = (theta.get("p_rps", inp.data.p_rps), inp.data.p_sigma_rps)
    return out


def fit_xi(inp: DiagnosisInput, theta0: dict[str, float], ext: Extension,
           sel: np.ndarray | None = None, max_nfev: int = 60, hold: tuple[str, ...] = (),
           release_bound: bool = True, free_cd: bool = False) -> XiFit:
    """Fit the baseline parameters plus `ext`'s from `theta0` over samples `sel`, the release
    coning within a release's bound (`release_bound`) or free (nutation's); C_D held at the
    fall's, or with `free_cd` fitted under it (`refine`)."""
    sel = np.arange(inp.data.n) if sel is None else sel
    theta = dict(NEUTRAL)
    theta.update(theta0)
    if not theta.get("CD"):   # from the fall's (its prior's mean)
        theta["CD"] = cd_prior(inp)[0]
    free = [k for k in BASE + ext.names if k not in hold] + (["CD"] if free_cd else [])
    cmax = release_cone_deg(inp.model, inp.data.p_rps, RELEASE_RATE_MAX) \
        if release_bound else None
    prob = _Problem(inp, theta, free, ext, sel, None, cmax)
    prior = clalpha_prior(inp, prob.sub.has_path)
    prob.prior = priors = {"CLalpha": prior, "CD": cd_prior(inp)}
    scale = np.array([1.0 if prob.cone_max is not None and k in RELEASE
                      else SCALE.get(k) or ext.scales[k] for k in free])

    def solve(prob, x0):
        return least_squares(prob.fun, x0, jac=prob.jac, method="lm", x_scale=scale,
                             ftol=1e-7, xtol=1e-7, gtol=1e-10, max_nfev=max_nfev)

    sol = solve(prob, prob.pack(theta))
    nx = 2 * len(sel)
    if prob.sub.has_path:
        # each channel by its own noise: the path weighed to the yaw's s² τ at this fit's
        # solution, and solved again from there where that moves its weight
        w0 = prob.sub.path_weight
        w = balanced_path_weight(prob.sub, prob.data_r(sol.x), len(free))
        if abs(w / w0 - 1.0) > REWEIGH:
            prob = _Problem(inp, prob.unpack(sol.x), free, ext, sel, priors, cmax,
                            replace(prob.sub, path_weight=w))
            sol = solve(prob, prob.pack(prob.theta))
    if "p0_rps" not in free:
        # released at the roll rate its own run measures (the median's only while p stays)
        th = prob.unpack(sol.x)
        p1 = release_roll_rate(inp, th, ext, sel)
        if abs(p1 - th.get("p_rps", inp.data.p_rps)) > P_MOVE * max(inp.data.p_sigma_rps,
                                                                  P_FLOOR_RPS):
            prob = _Problem(inp, dict(th, p_rps=p1), free, ext, sel, priors, cmax, prob.sub)
            sol = solve(prob, prob.pack(prob.theta))
    th = prob.unpack(sol.x)
    r = prob.data_r(sol.x)
    # the held C_D and the measured roll rate carried as nuisances
    nuis = held_nuisances(inp, th, free)
    J = np.column_stack([prob.jac(sol.x)[: len(r)]]
                        + [(prob._residuals(dict(th, **{k: v + STEPS[k]})) - r) / STEPS[k]
                           for k, (v, _) in nuis.items()])
    n = nx
    info, s2, tau = scaled_information(J[:nx], r[:nx], len(free))
    chi2_p, tau_p, w0 = 0.0, 1.0, 1.0
    if len(r) > nx:
        info_p, _, tau_p = scaled_information(J[nx:], r[nx:], len(free))
        info = info + info_p
        # at the drop's common weight, so that the chi-squares of its fits compare
        w0 = inp.data.path_weight
        chi2_p = float(r[nx:] @ r[nx:]) * (w0 / prob.sub.path_weight) ** 2
    for name, (_, sd) in priors.items():
        if name in free:
            info[free.index(name), free.index(name)] += 1.0 / sd ** 2
    k = len(free)
    for i, (_, sd) in enumerate(nuis.values()):
        info[k + i, k + i] += 1.0 / sd ** 2
    # the free parameters' covariance with the nuisances marginalised; `info` conditional
    cov = safe_inverse(info)[:k, :k]
    info = info[:k, :k]
    sigma = {k: float(math.sqrt(max(cov[i, i], 0.0))) for i, k in enumerate(free)}
    if prob.cone_max is not None:   # the bounded coning's are u's, not the coning's
        sigma.update({k: math.nan for k in RELEASE if k in sigma})
    cond = (th["Cdyn"], sigma.get("Cdyn", math.nan))
    if "CLalpha" in free and "Cdyn" in free:
        # C_dyn were C_Lα at its prior mean: the value along the data's degeneracy line and
        # its noise-only sigma (what the drops of one campaign do not share)
        ia, ic = free.index("CLalpha"), free.index("Cdyn")
        keep = [i for i in range(len(free)) if i != ia]
        cc = safe_inverse(info[np.ix_(keep, keep)])
        ok = np.isfinite(cov[ic, ia]) and np.isfinite(cov[ia, ia]) and cov[ia, ia] > 0
        slope = float(cov[ic, ia] / cov[ia, ia]) if ok else 0.0
        cond = (th["Cdyn"] + slope * (prior[0] - th["CLalpha"]),
                float(math.sqrt(max(cc[keep.index(ic), keep.index(ic)], 0.0))))
    sig = prob.sub.sigma_deg
    half = nx // 2
    resid = (r[:half] + 1j * r[half:nx]) * sig
    rms = float(np.sqrt(np.mean(np.concatenate([resid.real, resid.imag]) ** 2)))
    return XiFit(ext, th, tuple(free), float(r[:nx] @ r[:nx]) + chi2_p, rms, n, sigma, s2,
                 tau, bool(sol.success), resid, cond, cov, release_bound, chi2_p, len(r) - nx,
                 tau_p, w0, prob.sub.path_weight)


def refine(inp: DiagnosisInput, fit: XiFit) -> XiFit:
    """`fit` solved again with C_D free under the fall's prior, from its own solution. The
    model search holds C_D (a free one would take up any misfit of a wrong model); the
    chosen model's C_D is then measured, so that the fall's error does not scale its
    coefficients. Kept as it is where C_D moves beyond `CD_MOVE` sigma of the fall's, and
    where no fall measured C_D (the yaw alone would set it by the misfit of what the model
    lacks, a campaign's Magnus moment, say)."""
    if "CD" not in inp.aero:
        return fit
    if fit.n_path:
        # at the common weight `fit` was made at (a model of the drop without the light's
        # line has its own), so that the two chi-squares compare
        inp = replace(inp, data=replace(inp.data, path_weight=fit.path_weight))
    hold = tuple(k for k in BASE + fit.ext.names if k not in fit.free)
    f = fit_xi(inp, fit.theta, fit.ext, hold=hold, release_bound=fit.release_bound,
               free_cd=True)
    mu, sd = cd_prior(inp)
    ok = f.converged and abs(f.theta["CD"] - mu) <= CD_MOVE * sd and f.chi2 <= fit.chi2
    return f if ok else fit


def gain(ref: XiFit, fit: XiFit, dk: int, tau: float | None = None) -> float:
    """ΔBIC of `fit` over `ref` (k = `dk` more parameters): the complex yaw's (correlation
    time `tau`, default the shorter of the two fits' residuals') plus the path's, each
    channel with its own noise level profiled out, so that neither's weight in the objective
    counts. The shorter: a model's unexplained structure lengthens its residual's, and
    neither the reference's (an effect it lacks) nor the fit's (a second effect it lacks,
    a forcing left by a fitted nutation) should discount what the fit did explain."""
    if tau is None:
        tau = min(ref.tau, fit.tau)
    g = delta_bic(ref.chi2_xi, fit.chi2_xi, ref.n, tau, dk)
    if ref.n_path and fit.n_path == ref.n_path:
        g += delta_bic(ref.chi2_path / ref.path_weight ** 2,
                       fit.chi2_path / fit.path_weight ** 2, ref.n_path,
                       max(ref.tau_path, fit.tau_path), 0)
    return g


def k1_at(inp: DiagnosisInput, theta: dict[str, float], ext: Extension, t_s: float = 2.0
          ) -> float:
    """The fast (K1) mode's amplitude (deg) at t_s of the model `theta`: the part of ξ its
    release coning adds (the coning leaves the slow mode's release as it is), averaged over
    +-0.2 s."""
    t = np.linspace(t_s - 0.2, t_s + 0.2, 41)
    if math.hypot(theta.get("cone_x_deg", 0.0), theta.get("cone_y_deg", 0.0)) < 1e-7:
        return 0.0
    a = model_xi(inp, theta, ext, t=t)
    b = model_xi(inp, dict(theta, cone_x_deg=0.0, cone_y_deg=0.0), ext, t=t)
    return float(np.mean(np.abs(a - b)))


def predict_late(inp: DiagnosisInput, fit: XiFit, sel: np.ndarray) -> tuple[float, float]:
    """The fit's prediction error at samples `sel`: the complex yaw's RMS (deg, per
    component) and the path's RMS over its noise (its best straight line in time over those
    samples taken out; NaN without a path there)."""
    sub = _Problem(inp, fit.theta, [], fit.ext, sel, {}).sub
    if sub.has_path:   # one run for both channels
        xi, cg = model_obs(inp, fit.theta, fit.ext, sel, sub.cg_t_s)
        rp = path_residuals(replace(sub, path_weight=1.0), cg)
    else:
        xi, rp = model_xi(inp, fit.theta, fit.ext, sel), None
    rx = float(np.sqrt(np.mean(np.abs(inp.data.xi_deg[sel] - xi) ** 2) / 2))
    return rx, math.nan if rp is None else float(np.sqrt(np.mean(rp ** 2)))
