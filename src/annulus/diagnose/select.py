"""Selection: fit every candidate extension, weigh them, name a cause only on the evidence.

A candidate's gain is its ΔBIC over the baseline, summed over the channels it changes
(`channels`): the fused ξ (every effect in the motion, and light_offset's share of the
fused tilt), the roll rate (roll_decay), light minus ellipse (light_offset) and the camera
consensus (camera_pose_error). The ξ channel's correlation time is taken from the best-
fitting candidate's residual, so the baseline's unmodelled structure does not discount
the evidence against it.

The best candidate is named when (1) its ΔBIC is at least `BIC_MIN` and (2) it passes a
held-out check in its evidence channel: fitted on the first 60% of the drop it predicts the
last 40%, and fitted on the last 60% the first 40%, better than the baseline fitted the same
way (geometric mean of the two RMS ratios below `HELD_MAX`); in the roll-rate and optics
channels the forward half of that; for a camera the check is fusion's: that camera against
the median of the others. Otherwise the
cause is ``none``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from annulus.diagnose import channels, residuals
from annulus.diagnose.channels import ChannelFit, delta_bic
from annulus.diagnose.extensions import EXTENSIONS, effect_size
from annulus.diagnose.inputs import DiagnosisInput
from annulus.diagnose.starts import forcing_start, nutation_start
from annulus.diagnose.xifit import XiFit, fit_xi, predict_late, sim_of
from annulus.match.start import start_values
from annulus.physics.sixdof import simulate

BIC_MIN = 10.0
HELD_MAX = 0.97
EARLY = 0.6
COSTLY = ("nutation", "periodic_forcing", "nonlinear_static", "nonlinear_damping")


@dataclass(frozen=True)
class Candidate:
    effect: str
    delta_bic: float
    delta_bic_xi: float
    fit: XiFit | None
    side: ChannelFit | None
    size: dict

    def to_json(self, base: XiFit) -> dict:
        out = {"effect": self.effect, "delta_bic": _num(self.delta_bic),
               "delta_bic_motion": _num(self.delta_bic_xi),
               "params": {k: _num(v) if not isinstance(v, (str, bool)) else v
                          for k, v in self.size.items()}}
        if self.fit is not None:
            out.update(rms_deg=_num(self.fit.rms_deg), C_dyn=_num(self.fit.theta["Cdyn"]),
                       rms_ratio=_num(self.fit.rms_deg / base.rms_deg))
        if self.side is not None:
            out["side_channel"] = {"channel": self.side.channel,
                                   "delta_bic": _num(self.side.delta_bic),
                                   "held_out_ratio": _num(self.side.held_out_ratio)}
        return out


@dataclass(frozen=True)
class Diagnosis:
    named_cause: str
    baseline: XiFit
    extended: Candidate | None      # the named cause's, or None
    candidates: tuple[Candidate, ...]
    noise_floor_deg: float
    held_out: dict
    residuals: dict
    evidence: str
    input: DiagnosisInput | None = field(default=None, repr=False, compare=False)

    def to_json(self) -> dict:
        b = self.baseline
        cd, sd = b.cdyn
        out = {"named_cause": self.named_cause,
               "baseline": {"rms_deg": _num(b.rms_deg), "C_dyn": _num(cd),
                            "C_dyn_sigma": _num(sd), "C_malpha": _num(b.theta["Cmalpha"]),
                            "converged": b.converged},
               "noise_floor_deg": _num(self.noise_floor_deg)}
        e = self.extended
        if e is not None:
            # a camera's pose error leaves the fused track (without that camera) as it is
            f = e.fit or b
            ce, se = f.cdyn
            out["extended"] = {"effect": e.effect, "params": e.to_json(b)["params"],
                               "rms_deg": _num(f.rms_deg), "C_dyn": _num(ce),
                               "C_dyn_sigma": _num(se),
                               "C_malpha": _num(f.theta["Cmalpha"]),
                               "rms_over_noise_floor": _num(f.rms_deg
                                                            / self.noise_floor_deg)}
            out["gain"] = {"rms_ratio": _num(f.rms_deg / b.rms_deg),
                           "delta_bic": _num(e.delta_bic),
                           "delta_C_dyn": _num(ce - cd),
                           "C_dyn_sigma_ratio": _num(se / sd if sd else math.nan)}
        else:
            out["extended"] = None
            out["gain"] = None
        out["candidates"] = [c.to_json(b) for c in self.candidates]
        out["held_out"] = {k: (_num(v) if isinstance(v, float) else v)
                           for k, v in self.held_out.items()}
        out["residuals"] = _clean(self.residuals)
        out["evidence"] = self.evidence
        return out


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, str)) or x is None:
        return x
    if isinstance(x, (int, float, np.floating, np.integer)):
        return _num(x) if isinstance(x, (float, np.floating)) else int(x)
    return x


def _distance(inp: DiagnosisInput, theta: dict[str, float]):
    sp = sim_of(inp, theta, EXTENSIONS["none"], float(inp.p_t_s.max()))
    traj = simulate(sp, stop_at_net=False)

    def dist(t):
        r, *_ = traj.states_at(np.asarray(t, float))
        return traj.r[0, 2] - r[:, 2]
    return dist


def _start(inp, effect, base, roll) -> dict | None:
    th = dict(base.theta)
    if effect == "nutation":
        return nutation_start(inp, th)
    if effect == "periodic_forcing":
        return forcing_start(inp, th, base.resid_deg)
    if effect == "roll_decay":
        if roll is None:
            return None
        return dict(th, Clp=roll.size["Clp"], p0_rps=roll.size["p0_rps"])
    return th


def _fit_extension(inp: DiagnosisInput, name: str, base: XiFit, roll) -> XiFit | None:
    """One candidate's ξ fit (None: no start); a task of its own, run anywhere."""
    ext = EXTENSIONS[name]
    start = _start(inp, name, base, roll)
    if start is None:
        return None
    f = fit_xi(inp, start, ext)
    if f.chi2 > base.chi2 and ext.names:
        # the baseline is a point of every extension (its parameters neutral): a
        # special start that ends worse has found a local minimum
        f = min(f, fit_xi(inp, base.theta, ext), key=lambda x: x.chi2)
    return f


def _submit(pool, fn, *args):
    """pool.submit(fn, *args), or a thunk computing it here without a pool."""
    if pool is None:
        return lambda: fn(*args)
    return pool.submit(fn, *args).result


def diagnose(inp: DiagnosisInput, *, speed_fps: float | None = None,
             pool=None) -> Diagnosis:
    """Diagnose one drop (see the module docstring). With `pool` (a concurrent.futures
    executor) the candidates' fits run on it; the result is the same."""
    d = inp.data
    th0 = start_values(d, inp.model.CLalpha, nutation=False)
    th0.update(cone_x_deg=0.0, cone_y_deg=0.0)
    base = fit_xi(inp, th0, EXTENSIONS["none"])
    # the motion's candidates first, the costliest first (as measured on drop 16), so the
    # pool works while the side channels are fitted here and no long fit comes last
    xi = sorted((n for n, e in EXTENSIONS.items() if n != "none" and e.channel == "xi"),
                key=lambda n: (n not in COSTLY, COSTLY.index(n) if n in COSTLY else 0))
    todo = {n: _submit(pool, _fit_extension, inp, n, base, None) for n in xi}
    side = {"p": channels.roll_fit(inp, _distance(inp, base.theta)),
            "optics": channels.optics_fit(inp), "camera": channels.camera_check(inp)}
    for name, ext in EXTENSIONS.items():
        if ext.channel not in ("xi", "camera") and side[ext.channel] is not None:
            todo[name] = _submit(pool, _fit_extension, inp, name, base, side["p"])
    fits: dict[str, XiFit] = {}
    for name in EXTENSIONS:
        f = todo[name]() if name in todo else None
        if f is not None:
            fits[name] = f
    best_xi = min([base, *fits.values()], key=lambda f: f.chi2)
    tau = best_xi.tau
    cands = []
    for name, ext in EXTENSIONS.items():
        if name == "none":
            continue
        f = fits.get(name)
        s = side.get(ext.channel) if ext.channel != "xi" else None
        if f is None and s is None:
            continue
        if ext.channel != "xi" and s is None:
            continue
        dbx = delta_bic(base.chi2, f.chi2, base.n, tau, len(ext.names)) if f else 0.0
        total = dbx + (s.delta_bic if s is not None else 0.0)
        sp = sim_of(inp, f.theta, ext, float(d.t_s[-1])) if f else None
        size = effect_size(name, f.theta if f else {}, sp, s.size if s else {})
        cands.append(Candidate(name, total, dbx, f, s, size))
    cands.sort(key=lambda c: -c.delta_bic)
    floor = float(np.sqrt(np.mean(d.sigma_deg ** 2)))
    V = speed_fps or inp.model.terminal_speed_fps()
    lines = residuals.body_lines_hz(inp.model, d.p_rps, V)
    res = residuals.analyse(d.t_s, d.xi_deg, d.xi_deg - base.resid_deg, lines, tau)
    named, ext_c, held = "none", None, {}
    if cands and cands[0].delta_bic >= BIC_MIN:
        c = cands[0]
        held = _held_out(inp, base, c, pool)
        if held["ratio"] < HELD_MAX:
            named, ext_c = c.effect, c
    return Diagnosis(named, base, ext_c, tuple(cands), floor, held, res,
                     _evidence(named, base, ext_c, cands, floor, held, res), inp)


def _held_out(inp: DiagnosisInput, base: XiFit, c: Candidate, pool=None) -> dict:
    ext = EXTENSIONS[c.effect]
    if ext.channel in ("p", "optics", "camera"):
        how = {"p": "roll rate fitted on the first 60% of the drop, predicting the rest",
               "optics": "light-minus-ellipse line fitted on the first 60%, predicting the "
                         "rest",
               "camera": "the camera against the median of the others (fusion's "
                         "consensus)"}[ext.channel]
        return {"check": how, "ratio": float(c.side.held_out_ratio)}
    t = inp.data.t_s
    span = t.max() - t.min()
    ratios, out = [], {}
    # both ways: fit the first 60% and predict the rest, fit the last 60% and predict the
    # start (an effect that grows with alpha_t shows late, one that decays shows early)
    ways = [(way, np.flatnonzero(fit_sel), np.flatnonzero(test_sel)) for way, fit_sel, test_sel
            in (("forward", t < t.min() + EARLY * span, t >= t.min() + EARLY * span),
                ("backward", t > t.max() - EARLY * span, t <= t.max() - EARLY * span))]
    fits = [(_submit(pool, fit_xi, inp, base.theta, EXTENSIONS["none"], fs),
             _submit(pool, fit_xi, inp, c.fit.theta, ext, fs)) for _, fs, _ in ways]
    for (way, _, ts), (b_e, e_e) in zip(ways, fits):
        b_e, e_e = b_e(), e_e()
        rb, re_ = predict_late(inp, b_e, ts), predict_late(inp, e_e, ts)
        ratios.append(re_ / rb)
        out[f"{way}_ratio"] = re_ / rb
    return {"check": "fitted on 60% of the drop (first, then last), predicting the rest",
            "ratio": float(np.sqrt(ratios[0] * ratios[1])), **out}


def _evidence(named, base, c, cands, floor, held, res) -> str:
    pk = res["peaks"][0] if res["peaks"] else None
    where = ""
    if pk:
        line = pk["body_line"] or "no body line"
        where = (f", its largest spectral line {pk['amplitude_deg']:.2f} deg at "
                 f"{pk['freq_hz']:+.2f} Hz ({line})")
    osc = res.get("amplitude_line")
    if osc and osc["amplitude_deg"] > 2 * floor:
        where += (f"; alpha_t itself oscillates about the fit at {osc['freq_hz']:.2f} Hz "
                  f"({osc['amplitude_deg']:.2f} deg)")
    head = (f"The baseline leaves {base.rms_deg:.3f} deg RMS against a noise floor of "
            f"{floor:.3f} deg{where}.")
    if named == "none":
        if not cands:
            return head + " No extension could be fitted."
        top = cands[0]
        why = (f"the best candidate, {top.effect}, gains only delta BIC {top.delta_bic:.1f}"
               if top.delta_bic < BIC_MIN else
               f"the best candidate, {top.effect} (delta BIC {top.delta_bic:.1f}), fails the "
               f"held-out check (ratio {held.get('ratio', math.nan):.2f})")
        return head + f" No cause is named: {why}."
    nxt = next((x for x in cands if x.effect != named), None)
    size = ", ".join(f"{k} {v:.3g}" for k, v in c.size.items()
                     if isinstance(v, float) and k in _shown(named))
    after = f" brings it to {c.fit.rms_deg:.3f} deg," if c.fit is not None else ""
    vs = (f" against {nxt.delta_bic:.0f} for the next candidate ({nxt.effect})"
          if nxt is not None else "")
    return (head + f" Extending the model by {named} ({size}){after} delta BIC "
            f"{c.delta_bic:.0f}{vs}; {held['check']}: RMS ratio {held['ratio']:.2f} "
            "against the baseline.")


def _shown(effect: str) -> tuple[str, ...]:
    from annulus.physics.effects import EFFECTS

    return tuple(EFFECTS[effect].params) + ("deg", "camera")
