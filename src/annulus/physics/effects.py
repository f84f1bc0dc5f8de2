"""The effects of WORLD.md's table: each with its parameters, their ranges, and how it changes
the simulation (or, for the optical ones, the rendering only).

A drop description names at most one effect with its parameters; `apply_effect` turns it into
simulator parameters. Ranges are WORLD.md's sizes, in the parameter's own units.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from annulus.errors import InputError
from annulus.physics.sixdof import SimParams
from annulus.world.limits import EFFECT_FACTOR

ALPHA_15 = math.radians(15.0)
_RUN_FT = 466.0 - 7.0


@dataclass(frozen=True)
class Param:
    lo: float
    hi: float
    default: float
    unit: str = ""
    size: bool = False  # the parameter that is the effect's size in WORLD.md's table


@dataclass(frozen=True)
class Effect:
    name: str
    kind: str  # "sim": changes the motion; "render": changes only the pictures; "none"
    params: dict[str, Param]
    signature: str
    apply: Callable[[SimParams, dict[str, float]], SimParams]

    @property
    def size_param(self) -> str | None:
        return next((k for k, p in self.params.items() if p.size), None)


def _nutation(sp: SimParams, v: dict[str, float]) -> SimParams:
    # Released coning about its angular momentum: the free top's coning becomes the K1 mode.
    return replace(sp, cone_deg=v["cone_deg"], cone_az_deg=v["az_deg"])


def neutral_cdyn(sp: SimParams) -> float:
    """C_dyn at which the slow mode neither grows nor decays (ζ + ψ = 0, Eq. 1); NaN for a
    body with no gyroscopically stable pair of modes (P² < 4M: a fit gone to a C_malpha that
    overturns it)."""
    m = sp.model
    V = m.terminal_speed_fps(sp.density_slug_ft3)
    P = m.Ix_slug_ft2 * 2 * math.pi * sp.p_rps / (m.I_slug_ft2 * V)
    M = sp.density_slug_ft3 * m.area_ft2 * m.d_ft * sp.coeff("Cmalpha") / (2 * m.I_slug_ft2)
    if not P * P - 4 * M > 0:
        return math.nan
    r = P / math.sqrt(P * P - 4 * M)
    X = sp.coeff("CLalpha") * (1 + r) / (1 - r)
    return X * m.I_slug_ft2 / (m.mass_slug * m.d_ft**2)


def _nonlinear_damping(sp: SimParams, v: dict[str, float]) -> SimParams:
    a = math.radians(v["limit_cycle_deg"])
    return replace(sp, cdyn2=(neutral_cdyn(sp) - sp.Cdyn) / (a * a))


def _nonlinear_static(sp: SimParams, v: dict[str, float]) -> SimParams:
    return replace(sp, cma2=sp.coeff("Cmalpha") * v["frac_at_15deg"] / ALPHA_15**2)


def _roll_decay(sp: SimParams, v: dict[str, float]) -> SimParams:
    # dp/dx = ½ρ A d² C_lp p / I_x along the path, so ln(p_net/p_0) = ½ρAd²C_lp·x/I_x.
    m = sp.model
    k = 0.5 * sp.density_slug_ft3 * m.area_ft2 * m.d_ft**2 * _RUN_FT / m.Ix_slug_ft2
    return replace(sp, Clp=math.log(1.0 - v["fraction"]) / k)


def _air_current(sp: SimParams, v: dict[str, float]) -> SimParams:
    az = math.radians(v["az_deg"])
    s = v["speed_fps"]
    return replace(sp, wind_fps=(s * math.cos(az), s * math.sin(az), 0.0))


def _forcing(sp: SimParams, v: dict[str, float]) -> SimParams:
    return replace(sp, forcing_cm=v["cm"], forcing_hz=v["freq_hz"],
                   forcing_phase_deg=v["phase_deg"], forcing_az_deg=v["az_deg"])


def _same(sp: SimParams, v: dict[str, float]) -> SimParams:
    return sp


AZ = Param(0.0, 360.0, 0.0, "deg")
EFFECTS: dict[str, Effect] = {e.name: e for e in [
    Effect("none", "none", {}, "residuals are white at the noise floor", _same),
    Effect("nutation", "sim", {"cone_deg": Param(4.0, 12.0, 10.0, "deg", True), "az_deg": AZ},
           "a prograde line at the nutation rate phi1, decaying", _nutation),
    Effect("light_offset", "render",
           {"offset_in": Param(0.08, 0.25, 0.15, "in", True), "az_deg": AZ},
           "light-derived tilt departs from the ellipse's, a line at the roll rate", _same),
    Effect("aero_trim", "sim", {"trim_deg": Param(1.0, 4.0, 2.0, "deg", True), "az_deg": AZ},
           "a body-fixed tilt: a line at the roll rate in both tilt estimates", lambda sp, v:
           replace(sp, trim_deg=v["trim_deg"], trim_az_deg=v["az_deg"])),
    Effect("mass_asymmetry", "sim", {"tilt_deg": Param(0.3, 1.0, 0.6, "deg", True), "az_deg": AZ},
           "principal-axis tilt: wobble at the roll rate and a high-frequency nutation",
           lambda sp, v: replace(sp, mass_tilt_deg=v["tilt_deg"], mass_az_deg=v["az_deg"])),
    Effect("nonlinear_damping", "sim",
           {"limit_cycle_deg": Param(8.0, 15.0, 12.0, "deg", True)},
           "alpha_t settles on a limit cycle instead of growing exponentially",
           _nonlinear_damping),
    Effect("nonlinear_static", "sim",
           {"frac_at_15deg": Param(0.2, 0.4, 0.3, "", True)},
           "the precession rate changes with alpha_t", _nonlinear_static),
    Effect("roll_decay", "sim", {"fraction": Param(0.15, 0.40, 0.25, "", True)},
           "p falls steadily: fiducial roll rate and precession rate drift", _roll_decay),
    Effect("air_current", "sim",
           {"speed_fps": Param(1.0, 3.0, 2.0, "ft/s", True), "az_deg": AZ},
           "a steady tilt fixed in B (zero frequency) and drift downwind", _air_current),
    Effect("periodic_forcing", "sim",
           {"cm": Param(0.003, 0.01, 0.005, "", True), "freq_hz": Param(0.2, 1.0, 0.5, "Hz"),
            "phase_deg": AZ, "az_deg": AZ},
           "a line at a frequency tied to nothing on the body", _forcing),
    Effect("camera_pose_error", "render",
           {"deg": Param(0.5, 1.5, 1.0, "deg", True), "az_deg": AZ, "camera_index": Param(
               0, 3, 0, "")},
           "one camera's alpha_t is biased against the others", _same),
    Effect("magnus", "sim", {"cmpa": Param(0.004, 0.02, 0.008, "/rad", True)},
           "campaign: apparent C_dyn shifts with roll rate", lambda sp, v:
           replace(sp, Cmpalpha=v["cmpa"])),
]}


def effect(name: str) -> Effect:
    try:
        return EFFECTS[name]
    except KeyError:
        raise InputError(f"unknown effect {name!r} (known: {', '.join(EFFECTS)})",
                         field="effect") from None


def resolve_params(name: str, given: dict[str, float]) -> dict[str, float]:
    """The effect's parameters with defaults filled in; unknown keys are errors. Values outside
    WORLD.md's range are allowed (tests probe beyond it) but must be finite and within
    `EFFECT_FACTOR` times it."""
    e = effect(name)
    out = {k: p.default for k, p in e.params.items()}
    for k, val in given.items():
        if k not in e.params:
            raise InputError(f"effect {name!r} has no parameter {k!r} "
                             f"(it has: {', '.join(e.params) or 'none'})", field="effect_param")
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise InputError(f"parameter {k!r} must be a finite number, got {val!r}",
                             field="effect_param")
        p = e.params[k]
        lim = EFFECT_FACTOR * max(abs(p.lo), abs(p.hi))
        if abs(val) > lim:
            raise InputError(f"parameter {k!r} must be within +-{lim:g} (WORLD.md's range "
                             f"{p.lo:g}-{p.hi:g}{' ' + p.unit if p.unit else ''}), got {val!r}",
                             field="effect_param")
        out[k] = float(val)
    return out


def apply_effect(sp: SimParams, name: str, given: dict[str, float] | None = None) -> SimParams:
    return effect(name).apply(sp, resolve_params(name, given or {}))
