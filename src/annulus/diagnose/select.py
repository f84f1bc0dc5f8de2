"""Selection: fit every candidate extension, weigh them, name up to two causes on the evidence.

The baseline is the paper's model with the release state WORLD.md gives every drop: the
release tilt and the release coning, bounded by a transverse rate of 0.04 rad/s (K1 below
0.1 deg at 2 s), on the aerodynamics the data support (`aero`: C_D and C_Lα from the match
fit's swerve and fall). ``nutation`` is the coning let free: named only when the fitted fast
mode is at least `K1_MIN_DEG` at 2 s, its gain that of the free coning over the bounded one.

A candidate's gain is its ΔBIC over the model it extends, summed over the channels it changes
(`channels`): the fused ξ (every effect in the motion, and light_offset's share of the
fused tilt), the roll rate (roll_decay), light minus ellipse (light_offset) and the camera
channel (camera_pose_error). The ξ channel's correlation time is taken from the best-
fitting candidate's residual, so the model's unmodelled structure does not discount the
evidence against it.

The best candidate is named when (1) its ΔBIC is at least `BIC_MIN` and (2) it passes a
held-out check in its evidence channel: fitted on the first 60% of the drop it predicts the
last 40%, and fitted on the last 60% the first 40%, better than the model without it fitted
the same way (geometric mean of the two RMS ratios below `HELD_MAX`); in the roll-rate and
optics channels the forward half of that; for a camera its offset against the others fitted
on one part predicting the other. Then every remaining extension is fitted on top of the
first cause, and a second is named by the same two tests against the one-cause model.
Effects that share a signature are told apart by their side channels (the light by light
minus ellipse, whose fitted line then fixes the light's share of ξ; a camera by the camera
channel); where the data cannot, the step says "not separable" with both candidates.
A second cause must also be of a size WORLD.md gives the effect (within `SIZE_SLACK` of its
range): on rendered footage the one-cause model leaves the film's small systematic errors,
which a second extension at a tenth of its size absorbs with a large ΔBIC.
The greedy order (the best single first) can miss a pair whose causes each explain little
alone, so the next candidates of the first round are also tried first, each with its own
second; the choice that gains at least `BIC_MIN` more over the baseline wins (`_best_pair`).
At most `MAX_CAUSES` are named; otherwise the cause is ``none``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from annulus.diagnose import channels, residuals
from annulus.diagnose.aero import with_aero
from annulus.diagnose.channels import ChannelFit
from annulus.diagnose.extensions import EXTENSIONS, combine, effect_size
from annulus.diagnose.inputs import DiagnosisInput
from annulus.diagnose.starts import F_RANGE_HZ, forcing_starts, nutation_start
from annulus.diagnose.xifit import (
    BASE,
    RELEASE,
    XiFit,
    clalpha_prior,
    fit_xi,
    gain,
    k1_at,
    predict_late,
    refine,
    sim_of,
)
from annulus.match.forward import DropData
from annulus.match.start import start_values
from annulus.physics.sixdof import simulate

BIC_MIN = 10.0
HELD_MAX = 0.97
EARLY = 0.6
K1_MIN_DEG = 1.0      # WORLD.md's nutation: K1 of 2-6 deg at 2 s; the release's: under 0.1
MAX_CAUSES = 2
SIZE_SLACK = 2.0      # a second cause's size within [lo / SLACK, hi * SLACK] of WORLD.md's
SWAP_TRIES = 2        # runners-up of the first round also tried as the first cause
PICK_TRIES = 3        # candidates down the ranking whose held-out check is tried
COSTLY = ("periodic_forcing", "nonlinear_static", "nonlinear_damping", "mass_asymmetry")
LINE = ("line_x_deg", "line_y_deg")
# pairs of effects with one signature in ξ (docs/diagnosis.md)
SHARED_SIGNATURE = (frozenset({"light_offset", "aero_trim"}),
                    frozenset({"air_current", "camera_pose_error"}),
                    frozenset({"nonlinear_damping", "periodic_forcing"}))
NONE = EXTENSIONS["none"]
LIGHT = EXTENSIONS["light_offset"]


@dataclass(frozen=True)
class Candidate:
    effect: str
    delta_bic: float
    delta_bic_xi: float
    fit: XiFit | None      # the model with this effect (and the causes before it)
    side: ChannelFit | None
    size: dict

    def to_json(self, base: XiFit) -> dict:
        out = {"effect": self.effect, "delta_bic": _num(self.delta_bic),
               "delta_bic_motion": _num(self.delta_bic_xi),
               "params": _params(self.size)}
        if self.fit is not None:
            out.update(rms_deg=_num(self.fit.rms_deg), C_dyn=_num(self.fit.theta["Cdyn"]),
                       rms_ratio=_num(self.fit.rms_deg / base.rms_deg))
        if self.side is not None:
            out["side_channel"] = {"channel": self.side.channel,
                                   "delta_bic": _num(self.side.delta_bic),
                                   "held_out_ratio": _num(self.side.held_out_ratio)}
        return out


@dataclass(frozen=True)
class Step:
    """One named cause: its candidate (whose fit is the model with every cause so far), the
    model it extends, its held-out check and, where the runner-up shares its signature and
    the data cannot tell them apart, both names."""

    cause: Candidate
    before: XiFit
    held_out: dict
    not_separable: tuple[str, ...] = ()

    def to_json(self) -> dict:
        f = self.cause.fit or self.before
        cd, sd = f.cdyn
        out = {"effect": self.cause.effect, "delta_bic": _num(self.cause.delta_bic),
               "held_out_ratio": _num(self.held_out.get("ratio", math.nan)),
               "held_out_check": self.held_out.get("check"),
               "params": _params(self.cause.size), "rms_deg": _num(f.rms_deg),
               "C_dyn": _num(cd), "C_dyn_sigma": _num(sd),
               "C_malpha": _num(f.theta["Cmalpha"]),
               "rms_ratio": _num(f.rms_deg / self.before.rms_deg)}
        if self.not_separable:
            out["not_separable"] = list(self.not_separable)
        return out


@dataclass(frozen=True)
class Diagnosis:
    named_cause: str
    baseline: XiFit
    extended: Candidate | None      # the model with every named cause, or None
    candidates: tuple[Candidate, ...]
    noise_floor_deg: float
    held_out: dict
    residuals: dict
    evidence: str
    input: DiagnosisInput | None = field(default=None, repr=False, compare=False)
    named_causes: tuple[str, ...] = ()
    steps: tuple[Step, ...] = ()
    second_candidates: tuple[Candidate, ...] = ()
    release: dict = field(default_factory=dict)
    limit_cycle: dict | None = None
    notes: tuple[str, ...] = ()
    aero: dict = field(default_factory=dict)   # C_D, C_Lα (mean, sigma) the fits stood on

    def to_json(self) -> dict:
        b = self.baseline
        cd, sd = b.cdyn
        out = {"named_cause": self.named_cause,
               "named_causes": list(self.named_causes) or ["none"],
               "baseline": {"rms_deg": _num(b.rms_deg), "C_dyn": _num(cd),
                            "C_dyn_sigma": _num(sd), "C_malpha": _num(b.theta["Cmalpha"]),
                            "C_Lalpha": _num(b.theta.get("CLalpha", math.nan)),
                            "C_Lalpha_sigma": _num(b.sigma.get("CLalpha", math.nan)),
                            "converged": b.converged,
                            "release": _clean(self.release),
                            "aero": {k: {"mean": _num(m), "sigma": _num(sg)}
                                     for k, (m, sg) in self.aero.items()}},
               "noise_floor_deg": _num(self.noise_floor_deg)}
        e = self.extended
        if e is not None:
            # a camera's pose error leaves the fused track (without that camera) as it is
            f = e.fit or b
            ce, se = f.cdyn
            params = (_params(e.size) if len(self.steps) < 2 else
                      {s.cause.effect: _params(s.cause.size) for s in self.steps})
            out["extended"] = {"effect": e.effect, "effects": list(self.named_causes),
                               "params": params,
                               "rms_deg": _num(f.rms_deg), "C_dyn": _num(ce),
                               "C_dyn_sigma": _num(se),
                               "C_malpha": _num(f.theta["Cmalpha"]),
                               "C_Lalpha": _num(f.theta.get("CLalpha", math.nan)),
                               "C_Lalpha_sigma": _num(f.sigma.get("CLalpha", math.nan)),
                               "rms_over_noise_floor": _num(f.rms_deg
                                                            / self.noise_floor_deg)}
            out["gain"] = {"rms_ratio": _num(f.rms_deg / b.rms_deg),
                           "delta_bic": _num(e.delta_bic),
                           "delta_C_dyn": _num(ce - cd),
                           "C_dyn_sigma_ratio": _num(se / sd if sd else math.nan)}
        else:
            out["extended"] = None
            out["gain"] = None
        out["steps"] = [s.to_json() for s in self.steps]
        out["candidates"] = [c.to_json(b) for c in self.candidates]
        out["second_candidates"] = [c.to_json(b) for c in self.second_candidates]
        out["held_out"] = {k: (_num(v) if isinstance(v, float) else v)
                           for k, v in self.held_out.items()}
        out["limit_cycle"] = _clean(self.limit_cycle)
        out["residuals"] = _clean(self.residuals)
        out["notes"] = list(self.notes)
        out["evidence"] = self.evidence
        return out


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _params(size: dict) -> dict:
    return {k: _num(v) if not isinstance(v, (str, bool)) else v for k, v in size.items()}


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, str)) or x is None:
        return x
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, float, np.floating, np.integer)):
        return _num(x) if isinstance(x, (float, np.floating)) else int(x)
    return x


def _distance(inp: DiagnosisInput, theta: dict[str, float]):
    sp = sim_of(inp, theta, NONE, float(inp.p_t_s.max()))
    traj = simulate(sp, stop_at_net=False)

    def dist(t):
        r, *_ = traj.states_at(np.asarray(t, float))
        return traj.r[0, 2] - r[:, 2]
    return dist


def _hold_of(fit: XiFit) -> tuple[str, ...]:
    """The parameters of the fit's model it held at their values."""
    return tuple(k for k in BASE + fit.ext.names if k not in fit.free)


def _line_of(side: dict) -> dict[str, float]:
    """The light's line in ξ as light minus ellipse measures it (δ, the light's share of
    it in the fused tilt being applied by the model)."""
    o = side.get("optics")
    d = o.size["tilt_deg"] * np.exp(1j * math.radians(o.size["az_deg"]))
    return {"line_x_deg": float(d.real), "line_y_deg": float(d.imag)}


def _fit_on(inp: DiagnosisInput, name: str, ref: XiFit, roll, first: str | None = None,
            line: dict | None = None) -> XiFit | None:
    """The model `ref` (the baseline, or the first cause's model) extended by `name`'s
    extension (None: no start). With `line` the light's line in ξ is held there."""
    ext = EXTENSIONS[name] if first is None else combine(EXTENSIONS[first], EXTENSIONS[name])
    th = dict(ref.theta)
    hold = _hold_of(ref)
    if line is not None:
        th.update(line)
        hold = tuple(set(hold) | set(LINE))
    if name == "roll_decay":
        if roll is None:
            return None
        th.update(Clp=roll.size["Clp"], p0_rps=roll.size["p0_rps"])
    plain = dict(th)
    starts = [th]
    if name == "periodic_forcing":
        starts = forcing_starts(inp, th, ref.resid_deg, ext)
        if not starts:
            return None
    rb = ref.release_bound
    f = min((fit_xi(inp, s, ext, hold=hold, release_bound=rb) for s in starts),
            key=lambda x: x.chi2)
    if f.chi2 > ref.chi2 and ext.names:
        # the model extended is a point of every extension (its parameters neutral): a
        # special start that ends worse has found a local minimum
        f = min(f, fit_xi(inp, plain, ext, hold=hold, release_bound=rb), key=lambda x: x.chi2)
    if not _plausible(inp, f):
        # the model it extends (fitted without this effect) sent C_malpha astray: start the
        # coefficients afresh from the precession rate
        sv = start_values(inp.data, clalpha_prior(inp)[0], nutation=False)
        th2 = dict(th, **{k: sv[k] for k in ("Cdyn", "Cmalpha", "CLalpha", "alpha0_x_deg",
                                              "alpha0_y_deg")}, cone_x_deg=0.0, cone_y_deg=0.0)
        fits = [f, fit_xi(inp, th2, ext, hold=hold, release_bound=rb)]
        # the fresh start's minimum where it is the plausible one, as for the baseline
        f = min([x for x in fits if _plausible(inp, x)] or fits, key=lambda x: x.chi2)
    return f


def _plausible(inp: DiagnosisInput, f: XiFit) -> bool:
    """C_malpha within a factor 1.5 of the table's (WORLD.md: within 10%, its nonlinear
    part 20-40% at 15 deg): beyond that the fit is in a wrong minimum."""
    r = f.theta["Cmalpha"] / inp.model.Cmalpha
    return 1 / 1.5 <= r <= 1.5


def _submit(pool, fn, *args, **kw):
    """pool.submit(fn, *args), or a thunk computing it here without a pool."""
    if pool is None:
        return lambda: fn(*args, **kw)
    return pool.submit(fn, *args, **kw).result


def _k_xi(name: str, fit: XiFit | None) -> int:
    return 0 if fit is None else sum(n in fit.free for n in EXTENSIONS[name].names)


def _candidates(inp: DiagnosisInput, ref: XiFit, fits: dict[str, XiFit | None], side: dict,
                names: list[str]) -> list[Candidate]:
    """Each of `names` weighed against the model `ref` it extends."""
    t_end = float(inp.data.t_s[-1])
    out = []
    for name in names:
        ext = EXTENSIONS[name]
        f = fits.get(name)
        s = side.get(ext.channel) if ext.channel not in ("xi", "release") else None
        if ext.channel in ("p", "optics", "camera") and s is None:
            continue
        if ext.channel != "camera" and f is None:
            continue
        if name == "roll_decay" and not s.size["fraction"] > 0:
            continue    # roll damping slows the roll: a rising p is not it
        if name == "periodic_forcing" and not F_RANGE_HZ[0] <= f.theta["force_hz"] \
                <= F_RANGE_HZ[1]:
            continue    # a forcing gone to zero frequency is a steady tilt, not a forcing
        dbx = gain(ref, f, _k_xi(name, f)) if f else 0.0
        total = dbx + (s.delta_bic if s is not None else 0.0)
        sp = sim_of(inp, f.theta, f.ext, t_end) if f else None
        size = effect_size(name, f.theta if f else {}, sp, s.size if s else {})
        out.append(Candidate(name, total, dbx, f, s, size))
    return out


def _nutation_fit(inp: DiagnosisInput, ref: XiFit, pool=None) -> XiFit:
    """The model `ref` with its release coning let free (nutation's), from the two modes'
    superposition and from `ref` itself."""
    hold = tuple(k for k in _hold_of(ref) if k not in RELEASE)
    tries = [_submit(pool, fit_xi, inp, nutation_start(inp, ref.theta), ref.ext, hold=hold,
                     release_bound=False),
             _submit(pool, fit_xi, inp, ref.theta, ref.ext, hold=hold, release_bound=False)]
    fits = [f() for f in tries]
    fits = [f for f in fits if _plausible(inp, f)] or fits
    return min(fits, key=lambda f: f.chi2)


def _nutation(inp: DiagnosisInput, with_cone: XiFit, without: XiFit) -> Candidate | None:
    """The free coning as the cause `nutation` over the model `without` (its coning a
    release's), when its fast mode is at WORLD.md's size."""
    k1 = k1_at(inp, with_cone.theta, with_cone.ext)
    if k1 < K1_MIN_DEG:
        return None
    dbx = gain(without, with_cone, len(RELEASE))
    size = effect_size("nutation", with_cone.theta, None, {"K1_deg_at_2s": k1})
    return Candidate("nutation", dbx, dbx, with_cone, None, size)


def _release(inp: DiagnosisInput, fit: XiFit, b0: XiFit) -> dict:
    from annulus.match.forward import polar

    c, az = polar(fit.theta["cone_x_deg"], fit.theta["cone_y_deg"])
    m = inp.model
    rate = m.Ix_slug_ft2 * 2 * math.pi * inp.data.p_rps * math.tan(math.radians(c)) \
        / m.I_slug_ft2
    a, f = polar(fit.theta["alpha0_x_deg"], fit.theta["alpha0_y_deg"])
    return {"tilt_deg": a, "tilt_az_deg": f, "coning_deg": c, "coning_az_deg": az,
            "transverse_rate_rad_s": rate,
            "K1_deg_at_2s": k1_at(inp, fit.theta, fit.ext),
            "coning_delta_bic": gain(b0, fit, len(RELEASE))}


def _separable(chosen: Candidate, cands: list[Candidate]) -> tuple[str, ...]:
    """Both names when the runner-up shares the chosen one's signature and gains within
    BIC_MIN of it (the data cannot tell them apart)."""
    for c in cands:
        if c.effect == chosen.effect:
            continue
        if frozenset({c.effect, chosen.effect}) in SHARED_SIGNATURE \
                and c.delta_bic >= BIC_MIN and chosen.delta_bic - c.delta_bic < BIC_MIN:
            return (chosen.effect, c.effect)
    return ()


def _in_range(c: Candidate) -> bool:
    """The candidate's size within `SIZE_SLACK` of the effect's range in WORLD.md."""
    from annulus.physics.effects import EFFECTS

    e = EFFECTS[c.effect]
    k = e.size_param
    if k is None:
        return True
    v = c.size.get(k)
    if k == "cone_deg":   # nutation's size is its K1 (K1_MIN_DEG already bounds it)
        return True
    par = e.params[k]
    return v is not None and math.isfinite(v) and \
        par.lo / SIZE_SLACK <= abs(v) <= par.hi * SIZE_SLACK


def _pick(inp, cands: list[Candidate], ref_of, pool, sized: bool = False,
          checked: dict | None = None) -> tuple[Candidate | None, dict]:
    """The best candidate that passes both tests (ΔBIC, held out), and its check; with
    `sized` only candidates of a size in WORLD.md's range are weighed. Down the ranking, up
    to `PICK_TRIES` of them: a candidate that gains the most by standing in for another
    (a light's line in ξ for a trim, which light minus ellipse then disowns) fails its
    check, and the one it stood in for is next. Without one, the top one's check.
    `checked`: held-out checks by effect, filled in as they are made."""
    if sized:
        cands = [c for c in cands if _in_range(c)]
    checked = {} if checked is None else checked
    first = {}
    for c in [c for c in cands if c.delta_bic >= BIC_MIN][:PICK_TRIES]:
        if c.effect not in checked:
            checked[c.effect] = _held_out(inp, ref_of(c), c, pool)
        held = checked[c.effect]
        first = first or held
        if held["ratio"] < HELD_MAX:
            return c, held
    return None, first


def diagnose(inp: DiagnosisInput, *, speed_fps: float | None = None,
             pool=None) -> Diagnosis:
    """Diagnose one drop (see the module docstring). With `pool` (a concurrent.futures
    executor) the candidates' fits run on it; the result is the same."""
    inp, aero_note = with_aero(inp)
    d = inp.data
    notes: list[str] = [aero_note]
    inp, b0, base = _baseline(inp, pool)
    nut_fit = _submit(pool, _nutation_fit, inp, base)
    # the motion's candidates first, the costliest first (as measured on drop 16), so the
    # pool works while the side channels are fitted here and no long fit comes last
    xi = sorted((n for n, e in EXTENSIONS.items() if e.channel == "xi" and n != "none"),
                key=lambda n: (n not in COSTLY, COSTLY.index(n) if n in COSTLY else 0))
    todo = {n: _submit(pool, _fit_on, inp, n, base, None) for n in xi}
    side = {"p": channels.roll_fit(inp, _distance(inp, base.theta)),
            "optics": channels.optics_fit(inp), "camera": channels.camera_check(inp)}
    for name, ext in EXTENSIONS.items():
        if ext.channel in ("p", "optics") and side[ext.channel] is not None:
            todo[name] = _submit(pool, _fit_on, inp, name, base, side["p"])
    fits = {n: f() for n, f in todo.items()}
    if "periodic_forcing" in fits and fits["periodic_forcing"] is None:
        notes.append("periodic_forcing not tried: the residual has no line between "
                     "0.1 and 1.6 Hz to start it from (a short drop, or one camera)")
    singles = [n for n in EXTENSIONS if n not in ("none", "nutation")]
    cands = _candidates(inp, base, fits, side, singles)
    nut = _nutation(inp, nut_fit(), base)
    if nut is not None:
        cands.append(nut)
    cands.sort(key=lambda c: -c.delta_bic)
    checked: dict = {}
    c1, held = _pick(inp, cands, lambda c: base, pool, checked=checked)
    steps: list[Step] = []
    second: list[Candidate] = []
    if c1 is not None:
        steps, second, more = _best_pair(inp, base, cands, side, pool,
                                         _causes_from(inp, base, c1, held, cands, side, pool),
                                         checked)
        notes += more
    named = tuple(s.cause.effect for s in steps)
    base = refine(inp, base)
    shown = base
    ext_c = _extended(inp, steps, side) if steps else None
    if ext_c is not None and ext_c.fit is not None:
        ext_c = replace(ext_c, fit=refine(inp, ext_c.fit))
        ext_c, said = _with_model_spread(ext_c, steps, second)
        notes += said
    for s in steps:
        if s.not_separable and not set(s.not_separable) <= set(named):
            notes.append(f"{' and '.join(s.not_separable)} share a signature and the data "
                         f"do not tell them apart: named {s.cause.effect}, the other is as "
                         "likely")
    lc = None
    if "nonlinear_damping" in named and ext_c is not None and ext_c.fit is not None:
        from annulus.diagnose.limit import limit_cycle

        lc = limit_cycle(inp, ext_c.fit)
    floor = float(np.sqrt(np.mean(d.sigma_deg ** 2)))
    V = speed_fps or inp.model.terminal_speed_fps()
    lines = residuals.body_lines_hz(inp.model, d.p_rps, V)
    res = residuals.analyse(d.t_s, d.xi_deg, d.xi_deg - shown.resid_deg, lines, shown.tau)
    first = named[0] if named else "none"
    rel = _release(inp, base, b0)
    ev = _evidence(first, shown, steps[0].cause if steps else None, cands, floor, held, res)
    if len(steps) > 1:
        s2 = steps[1]
        ev += (f" On top of it, {s2.cause.effect} ({_size_text(s2.cause)}) gains delta BIC "
               f"{s2.cause.delta_bic:.0f}; held out: RMS ratio {s2.held_out['ratio']:.2f} "
               f"against the one-cause model.")
    if "nutation" not in named:
        ev += (f" The release's coning is {rel['coning_deg']:.3f} deg (K1 "
               f"{rel['K1_deg_at_2s']:.3f} deg at 2 s, a transverse rate of "
               f"{rel['transverse_rate_rad_s']:.4f} rad/s): part of the baseline.")
    if lc is not None:
        ev += (f" Predicted limit cycle {lc['amplitude_deg']:.1f} +- {lc['sigma_deg']:.1f} "
               f"deg ({'reached' if lc['reached'] else 'not reached'} in the drop; the "
               f"fitted 6-DOF run on at terminal speed settles at "
               f"{lc['amplitude_deg_6dof']:.1f} deg).")
    return Diagnosis(first, shown, ext_c, tuple(cands), floor, held, res, ev, inp,
                     named, tuple(steps), tuple(second), rel, lc, tuple(notes), _aero(inp, base))


def _with_model_spread(ext_c: Candidate, steps: list[Step], second: list[Candidate]
                       ) -> tuple[Candidate, list[str]]:
    """The extended model with C_dyn's sigma widened where the data favour a second cause
    the held-out check did not confirm: its model (ΔBIC at least `BIC_MIN` over the named
    one, its size within WORLD.md's range) is as possible as the one named, so the sigma
    covers both C_dyn values (in quadrature with the fit's). Beside a wind, a nonlinear
    damping (ΔBIC 23, held-out ratio 1.29) put C_dyn at -0.134 +- 0.003 against the wind
    alone's -0.150 +- 0.0006; the truth was -0.130."""
    alt = second[0] if len(steps) == 1 and second else None
    if alt is None or alt.delta_bic < BIC_MIN or not _in_range(alt) or alt.fit is None \
            or not alt.fit.converged:
        return ext_c, []
    c, sd = ext_c.fit.cdyn
    spread = abs(alt.fit.cdyn[0] - c)
    if not (math.isfinite(spread) and spread > sd):
        return ext_c, []
    wide = math.hypot(sd, spread)
    fit = replace(ext_c.fit, sigma=dict(ext_c.fit.sigma, Cdyn=wide))
    return replace(ext_c, fit=fit), [
        (f"C_dyn's sigma {sd:.4f} widened to {wide:.4f}: with {alt.effect} on top (not "
         f"confirmed by the held-out check) C_dyn is {alt.fit.cdyn[0]:.4f}")]


def _causes_from(inp: DiagnosisInput, base: XiFit, c1: Candidate, held: dict,
                 cands: list[Candidate], side: dict, pool
                 ) -> tuple[list[Step], list[Candidate], list[str]]:
    """The steps with `c1` named first (it passed both tests against the baseline) and a
    second cause on top of it where one passes them against the one-cause model; the
    second round's candidates; notes on a second candidate not named."""
    notes: list[str] = []
    steps = [Step(c1, base, held, _separable(c1, cands))]
    rest, m1, inp2, line = _second_round(inp, c1, base, cands, side, pool)
    refs2 = {c.effect: m1 for c in rest}
    # (the release coning's nutation is weighed within the one-cause model itself)
    c2, held2 = _pick(inp2, rest, lambda c: refs2.get(c.effect, m1), pool, sized=True)
    if line is not None:   # back to models of the drop with the light's line
        rest = [replace(c, fit=_with_light(c.fit, line)) for c in rest]
        c2 = next((c for c in rest if c2 is not None and c.effect == c2.effect), None)
        m1 = _with_light(m1, line)
    second = rest
    if c2 is not None:
        steps.append(Step(c2, m1, held2, _separable(c2, rest)))
    elif rest and rest[0].delta_bic >= BIC_MIN and not _in_range(rest[0]):
        notes.append(f"second candidate {rest[0].effect} (delta BIC "
                     f"{rest[0].delta_bic:.1f} over {c1.effect}) not named: its size "
                     f"({_size_text(rest[0])}) is outside WORLD.md's range for it")
    elif rest and rest[0].delta_bic >= BIC_MIN:
        notes.append(f"second candidate {rest[0].effect} (delta BIC "
                     f"{rest[0].delta_bic:.1f} over {c1.effect}) fails the held-out "
                     f"check (ratio {held2.get('ratio', math.nan):.2f})")
    return steps, second, notes


def _best_pair(inp: DiagnosisInput, base: XiFit, cands: list[Candidate], side: dict, pool,
               greedy: tuple[list[Step], list[Candidate], list[str]], checked: dict):
    """The greedy choice (the best candidate first, the best on top of it second) misses a
    pair whose causes each explain little alone: beside a nonlinear static moment, a
    nonlinear damping gains ΔBIC 7 alone and a forcing 27, which then stands in for it
    (the pair forcing + static gains 50, static + damping 750 and reaches the noise floor).
    So each of the next `SWAP_TRIES` candidates of the first round that passes both tests
    against the baseline is also tried first, with its own second; a choice that gains at
    least `BIC_MIN` more over the baseline (its steps' ΔBIC summed) than the greedy one
    replaces it: the difference is itself the evidence for the other model. Only a choice
    without the greedy first cause: a pair with it was weighed in the greedy second round
    (a camera's offset and a wind named first then would pass what that round turned
    down). `checked`:
    the first round's held-out checks by effect (`_pick`)."""
    best = greedy
    c1 = greedy[0][0].cause
    alts = [c for c in cands if c.effect != c1.effect and c.delta_bic >= BIC_MIN]
    for a in alts[:SWAP_TRIES]:
        if a.effect not in checked:
            checked[a.effect] = _held_out(inp, base, a, pool)
        held = checked[a.effect]
        if not held["ratio"] < HELD_MAX:
            continue
        trial = _causes_from(inp, base, a, held, cands, side, pool)
        # a pair that holds the greedy first cause was weighed on top of it already
        if c1.effect not in {s.cause.effect for s in trial[0]} and \
                _gain_of(trial[0]) >= _gain_of(best[0]) + BIC_MIN:
            best = trial
    return best


def _gain_of(steps: list[Step]) -> float:
    return float(sum(s.cause.delta_bic for s in steps))


def _aero(inp: DiagnosisInput, base: XiFit) -> dict:
    """C_D as held and C_Lα as the baseline measured it (with the path) or its prior."""
    aero = dict(inp.aero)
    aero["CLalpha"] = (base.theta["CLalpha"], base.sigma.get("CLalpha", math.nan)) \
        if base.n_path else clalpha_prior(inp)
    return aero


def _baseline(inp: DiagnosisInput, pool=None) -> tuple[DiagnosisInput, XiFit, XiFit]:
    """The release without coning (the paper's) and the baseline, the release coning (within
    a release's bound) fitted with the tilt from none and from the two modes' superposition;
    first `inp` with the path's weight the first fit found (every later fit starts there)."""
    th0 = start_values(inp.data, clalpha_prior(inp)[0], nutation=False)
    th0.update(cone_x_deg=0.0, cone_y_deg=0.0)
    b0 = fit_xi(inp, th0, NONE, hold=RELEASE)
    if b0.n_path:
        inp = replace(inp, data=replace(inp.data, path_weight=b0.solved_weight))
    tries = [_submit(pool, fit_xi, inp, b0.theta, NONE),
             _submit(pool, fit_xi, inp, nutation_start(inp, b0.theta), NONE)]
    fits = [f() for f in tries]
    # a wrong minimum (C_malpha astray) only where no start finds a right one
    fits = [f for f in fits if _plausible(inp, f)] or fits
    return inp, b0, min(fits, key=lambda f: f.chi2)


def _without_light(inp: DiagnosisInput, line: dict[str, float]) -> DiagnosisInput:
    """The drop with the light's line (as light minus ellipse measures it) taken out of the
    fused ξ."""
    from annulus.diagnose.xifit import _line_basis

    g = _line_basis(inp, np.arange(inp.data.n))
    xi = inp.data.xi_deg - complex(line["line_x_deg"], line["line_y_deg"]) * g
    # the path's weight found afresh from the data's default: the drop's (balanced against a
    # yaw that still held the line) would let the path swamp the first fit of this one
    return replace(inp, data=replace(inp.data, xi_deg=xi, path_weight=DropData.path_weight))


def _with_light(f: XiFit | None, line: dict[str, float]) -> XiFit | None:
    """A fit to the drop without the light's line, as the model of the drop with it."""
    if f is None:
        return None
    ext = LIGHT if f.ext.effect == "none" else combine(LIGHT, f.ext)
    return replace(f, ext=ext, theta=dict(f.theta, **line))


def _second_round(inp, c1: Candidate, base: XiFit, cands: list[Candidate], side: dict, pool):
    """Every remaining extension on top of the first cause: the candidates, best first, the
    one-cause model they extend, the drop they are weighed on and the light's line taken
    out of it (None: the drop as it is)."""
    if c1.effect == "camera_pose_error":
        # the one-cause model is the baseline's (the fused track as it is): the first round
        # already weighed the others against it
        rest = [c for c in cands if c.effect != c1.effect]
        return rest, base, inp, None
    if c1.effect == "nutation":
        # the others on top of the free coning
        return _on_top(inp, None, c1.fit, side, pool, ("nutation",)), c1.fit, inp, None
    if c1.effect == "light_offset" and side.get("optics") is not None:
        # the light's line in ξ as the side channel measures it taken out of the data, so a
        # trim's or a mass tilt's line is left to them: the rest is weighed on that drop
        line = _line_of(side)
        inp2 = _without_light(inp, line)
        inp2, _, m1 = _baseline(inp2, pool)
        return _on_top(inp2, None, m1, side, pool, ("light_offset",)), m1, inp2, line
    return _on_top(inp, c1.effect, c1.fit, side, pool, (c1.effect,)), c1.fit, inp, None


def _on_top(inp, first: str | None, m1: XiFit, side: dict, pool, skip: tuple[str, ...]
            ) -> list[Candidate]:
    """The candidates fitted on top of the model `m1` (of `first`, None: the baseline's)."""
    skip = ("none", "nutation") + skip
    names = [n for n in EXTENSIONS
             if n not in skip
             and (EXTENSIONS[n].channel == "xi" or (EXTENSIONS[n].channel in ("p", "optics")
                                                    and side.get(EXTENSIONS[n].channel)))]
    names.sort(key=lambda n: (n not in COSTLY, COSTLY.index(n) if n in COSTLY else 0))
    todo = {}
    for n in names:
        line = _line_of(side) if n == "light_offset" and side.get("optics") is not None \
            else None
        todo[n] = _submit(pool, _fit_on, inp, n, m1, side["p"], first, line)
    fits = {n: f() for n, f in todo.items()}
    rest = _candidates(inp, m1, fits, side, [n for n in EXTENSIONS if n not in skip])
    if m1.release_bound:
        nut = _nutation(inp, _nutation_fit(inp, m1, pool), m1)
        if nut is not None:
            rest.append(nut)
    rest.sort(key=lambda c: -c.delta_bic)
    return rest


def _extended(inp: DiagnosisInput, steps: list[Step], side: dict) -> Candidate:
    """The model with every named cause, its sizes from that model."""
    if len(steps) == 1:
        return steps[0].cause
    fit = steps[-1].cause.fit or steps[-1].before
    sizes = {}
    t_end = float(inp.data.t_s[-1])
    sp = sim_of(inp, fit.theta, fit.ext, t_end)
    for s in steps:
        e = s.cause.effect
        ch = EXTENSIONS[e].channel
        sd = s.cause.side.size if s.cause.side is not None else {}
        if ch in ("camera", "optics", "p"):
            sizes[e] = effect_size(e, fit.theta, sp, sd) if ch != "camera" else dict(sd)
        else:
            sizes[e] = effect_size(e, fit.theta, sp, sd)
    flat = {f"{e}.{k}": v for e, sz in sizes.items() for k, v in sz.items()}
    return Candidate("+".join(s.cause.effect for s in steps),
                     float(sum(s.cause.delta_bic for s in steps)),
                     float(sum(s.cause.delta_bic_xi for s in steps)), fit,
                     steps[-1].cause.side, flat)


def _size_text(c: Candidate) -> str:
    return ", ".join(f"{k} {v:.3g}" for k, v in c.size.items()
                     if isinstance(v, float) and k in _shown(c.effect))


def _held_out(inp: DiagnosisInput, ref: XiFit, c: Candidate, pool=None) -> dict:
    ext = EXTENSIONS[c.effect]
    if ext.channel in ("p", "optics", "camera"):
        how = {"p": "roll rate fitted on the first 60% of the drop, predicting the rest",
               "optics": "light-minus-ellipse line fitted on the first 60%, predicting the "
                         "rest",
               "camera": "the camera's offset against the median of the others fitted on "
                         "60% of the drop (first, then last), predicting the rest"
               }[ext.channel]
        r = float(c.side.held_out_ratio)
        return {"check": how, "ratio": r if math.isfinite(r) else math.inf}
    t = inp.data.t_s
    span = t.max() - t.min()
    ratios, out = [], {}
    # both ways: fit the first 60% and predict the rest, fit the last 60% and predict the
    # start (an effect that grows with alpha_t shows late, one that decays shows early)
    ways = [(way, np.flatnonzero(fit_sel), np.flatnonzero(test_sel)) for way, fit_sel, test_sel
            in (("forward", t < t.min() + EARLY * span, t >= t.min() + EARLY * span),
                ("backward", t > t.max() - EARLY * span, t <= t.max() - EARLY * span))]
    # the release coning is held at the whole drop's fit (the release state, fitted once),
    # unless the coning is the cause on trial; so is C_Lα (measured once, from the whole
    # swerve): the check is on the motion the model predicts, the yaw's and the path's
    rel = ("CLalpha",) + (() if c.effect == "nutation" else RELEASE)
    h_ref = tuple(set(_hold_of(ref)) | set(rel))
    h_c = tuple(set(_hold_of(c.fit)) | set(rel))
    fits = [(_submit(pool, fit_xi, inp, ref.theta, ref.ext, fs, hold=h_ref,
                     release_bound=ref.release_bound),
             _submit(pool, fit_xi, inp, c.fit.theta, c.fit.ext, fs, hold=h_c,
                     release_bound=c.fit.release_bound))
            for _, fs, _ in ways]
    for (way, _, ts), (b_e, e_e) in zip(ways, fits):
        b_e, e_e = b_e(), e_e()
        (rb, pb), (re_, pe) = predict_late(inp, b_e, ts), predict_late(inp, e_e, ts)
        if not math.isfinite(rb):
            # the model extended cannot predict the rest (its fit on 60% diverged there, a
            # wrong minimum's): any finite prediction is better
            rb = math.inf
        # each channel's ratio, the two by their geometric mean (a wind shows in the path,
        # a nutation in the yaw)
        r = re_ / rb if not (math.isfinite(pb) and pb > 0) else math.sqrt(re_ / rb * pe / pb)
        ratios.append(r)
        out[f"{way}_ratio"] = r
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
    size = _size_text(c)
    after = f" brings it to {c.fit.rms_deg:.3f} deg," if c.fit is not None else ""
    vs = (f" against {nxt.delta_bic:.0f} for the next candidate ({nxt.effect})"
          if nxt is not None else "")
    return (head + f" Extending the model by {named} ({size}){after} delta BIC "
            f"{c.delta_bic:.0f}{vs}; {held['check']}: RMS ratio {held['ratio']:.2f} "
            "against the baseline.")


def _shown(effect: str) -> tuple[str, ...]:
    from annulus.physics.effects import EFFECTS

    return tuple(EFFECTS[effect].params) + ("deg", "camera")
