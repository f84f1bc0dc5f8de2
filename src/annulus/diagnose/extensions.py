"""One model extension per effect of WORLD.md's table: its parameters in the simulator, the
channel it shows in, and its expected signature.

Each extension adds internal parameters to the baseline's output-error fit (`xifit`), in
Cartesian form where the effect has a direction (so a size of zero is an ordinary point), and
says how they set the simulator's fields. Three effects are not, or not only, in the motion:

- ``light_offset`` adds a body-fixed line to the measured ξ (the light's share of the fused
  tilt) and is measured in the light-minus-ellipse channel (`channels.optics_fit`);
- ``roll_decay`` is measured in the roll-rate channel (`channels.roll_fit`), whose C_lp and
  release p the motion then uses;
- ``camera_pose_error`` is one camera against the others (fusion's consensus) and leaves the
  fused track (which excludes that camera) alone;
- ``magnus`` is a single drop's C_dyn in disguise (C_mpα p d/V adds to the damping moment),
  so it is tested across a campaign only (`campaign`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from annulus.match.forward import polar
from annulus.physics.effects import ALPHA_15, EFFECTS, neutral_cdyn
from annulus.physics.sixdof import SimParams


@dataclass(frozen=True)
class Extension:
    effect: str
    names: tuple[str, ...] = ()                  # extra free parameters of the ξ fit
    steps: dict[str, float] = field(default_factory=dict)
    scales: dict[str, float] = field(default_factory=dict)
    sim: Callable[[dict[str, float]], dict] | None = None   # theta -> SimParams fields
    line: bool = False                           # a body-fixed line added to the measured ξ
    channel: str = "xi"                          # where the evidence is: xi, optics, p, camera
    k_side: int = 0                              # parameters fitted in a side channel

    @property
    def signature(self) -> str:
        return "; ".join(EFFECTS[e].signature for e in self.effect.split("+"))

    @property
    def k(self) -> int:
        return len(self.names) + self.k_side


def _vec(theta, x, y):
    return polar(theta[x], theta[y])


def _trim(th):
    m, a = _vec(th, "trim_x_deg", "trim_y_deg")
    return {"trim_deg": m, "trim_az_deg": a}


def _mass(th):
    m, a = _vec(th, "mass_x_deg", "mass_y_deg")
    return {"mass_tilt_deg": m, "mass_az_deg": a}


def _wind(th):
    return {"wind_fps": (th["wind_x_fps"], th["wind_y_fps"], 0.0)}


def _forcing(th):
    cm, ph = _vec(th, "force_c", "force_s")
    return {"forcing_cm": cm, "forcing_phase_deg": ph, "forcing_az_deg": th["force_az_deg"],
            "forcing_hz": th["force_hz"]}


def _roll(th):
    return {"Clp": th["Clp"], "p_rps": th["p0_rps"]}


def _cdyn2(th):
    return {"cdyn2": th["cdyn2"]}


def _cma2(th):
    return {"cma2": th["cma2"]}


def _pair(a, b, step, scale):
    return {"names": (a, b), "steps": {a: step, b: step}, "scales": {a: scale, b: scale}}


EXTENSIONS: dict[str, Extension] = {e.effect: e for e in [
    Extension("none"),
    # the release coning is the baseline's (xifit.RELEASE); nutation is that coning at
    # WORLD.md's size (select.K1_MIN_DEG), so it adds no parameter of its own
    Extension("nutation", channel="release"),
    Extension("aero_trim", sim=_trim, **_pair("trim_x_deg", "trim_y_deg", 0.01, 0.3)),
    Extension("mass_asymmetry", sim=_mass, **_pair("mass_x_deg", "mass_y_deg", 0.005, 0.1)),
    Extension("nonlinear_damping", ("cdyn2",), {"cdyn2": 0.01}, {"cdyn2": 0.5},
              sim=_cdyn2),
    Extension("nonlinear_static", ("cma2",), {"cma2": 0.002}, {"cma2": 0.1},
              sim=_cma2),
    Extension("air_current", sim=_wind, **_pair("wind_x_fps", "wind_y_fps", 0.01, 0.5)),
    Extension("periodic_forcing", ("force_c", "force_s", "force_az_deg", "force_hz"),
              {"force_c": 1e-4, "force_s": 1e-4, "force_az_deg": 0.2, "force_hz": 1e-4},
              {"force_c": 1e-3, "force_s": 1e-3, "force_az_deg": 10.0, "force_hz": 0.01},
              sim=_forcing),
    Extension("roll_decay", sim=_roll, channel="p", k_side=1),
    Extension("light_offset", **_pair("line_x_deg", "line_y_deg", 0.01, 0.3), line=True,
              channel="optics", k_side=2),
    Extension("camera_pose_error", channel="camera", k_side=2),
]}
SINGLE_DROP = tuple(EXTENSIONS)          # magnus: campaign level only
NEUTRAL = {"trim_x_deg": 0.0, "trim_y_deg": 0.0, "mass_x_deg": 0.0, "mass_y_deg": 0.0,
           "cdyn2": 0.0, "cma2": 0.0, "wind_x_fps": 0.0, "wind_y_fps": 0.0, "force_c": 0.0,
           "force_s": 0.0, "force_az_deg": 0.0, "force_hz": 0.5, "line_x_deg": 0.0,
           "line_y_deg": 0.0, "cone_x_deg": 0.0, "cone_y_deg": 0.0}


@dataclass(frozen=True)
class _Both:
    """The simulator fields of two extensions at once (picklable by reference)."""

    a: Callable | None
    b: Callable | None

    def __call__(self, th):
        out = dict(self.a(th)) if self.a else {}
        out.update(self.b(th) if self.b else {})
        return out


def combine(a: Extension, b: Extension) -> Extension:
    """The model extended by both `a` and `b` (named "a+b"); the evidence channel is the
    motion's, the side channels are weighed by the caller."""
    sim = a.sim or b.sim
    if a.sim and b.sim:
        sim = _Both(a.sim, b.sim)
    return Extension(f"{a.effect}+{b.effect}", a.names + tuple(n for n in b.names
                                                                if n not in a.names),
                     {**a.steps, **b.steps}, {**a.scales, **b.scales}, sim,
                     a.line or b.line, "xi", a.k_side + b.k_side)


def extension(name: str) -> Extension:
    """An extension by name: one of EXTENSIONS, or two of them joined by "+"."""
    if "+" in name:
        a, b = name.split("+", 1)
        return combine(EXTENSIONS[a], EXTENSIONS[b])
    return EXTENSIONS[name]


def effects_of(ext: Extension) -> tuple[str, ...]:
    return tuple(ext.effect.split("+"))


def effect_size(effect: str, theta: dict[str, float], sp: SimParams,
                side: dict[str, float]) -> dict[str, float]:
    """The extension's fit in the effect's own WORLD.md parameters (physics/effects.py)."""
    th = theta
    if effect == "nutation":
        c, a = _vec(th, "cone_x_deg", "cone_y_deg")
        return {"cone_deg": c, "az_deg": a, **side}
    if effect == "aero_trim":
        m, a = _vec(th, "trim_x_deg", "trim_y_deg")
        return {"trim_deg": m, "az_deg": a}
    if effect == "mass_asymmetry":
        m, a = _vec(th, "mass_x_deg", "mass_y_deg")
        return {"tilt_deg": m, "az_deg": a}
    if effect == "nonlinear_damping":
        c2 = th["cdyn2"]
        x = (neutral_cdyn(sp) - th["Cdyn"]) / c2 if c2 else -1.0
        return {"limit_cycle_deg": math.degrees(math.sqrt(x)) if x > 0 else math.nan,
                "cdyn2": c2}
    if effect == "nonlinear_static":
        return {"frac_at_15deg": th["cma2"] * ALPHA_15 ** 2 / th["Cmalpha"], "cma2": th["cma2"]}
    if effect == "air_current":
        s, a = _vec(th, "wind_x_fps", "wind_y_fps")
        return {"speed_fps": s, "az_deg": a}
    if effect == "periodic_forcing":
        f = _forcing(th)
        return {"cm": f["forcing_cm"], "freq_hz": f["forcing_hz"],
                "phase_deg": f["forcing_phase_deg"], "az_deg": f["forcing_az_deg"] % 360}
    return dict(side)
