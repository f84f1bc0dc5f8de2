"""The drop description: what `annulus-synth` renders (a TOML under ``pipelines/``).

The description is the *truth* of a synthetic drop: it names the model, the roll rate, the
aerodynamic coefficients, the hidden effect with its parameters and the seed. Only the
renderer and the truth folder see it; the analysis reads the manifest and the clips.

```toml
[drop]
id = "drop16"
model = "model3"
roll_rps = 1.32
seed = 16
nominal_roll_rps = 1.30   # optional: what the manifest's spin-up log says (default roll_rps)
[coefficients]            # optional; Cdyn required, the rest default from the models table
Cdyn = -0.10              #   (Cmalpha, CLalpha, CD)
[release]                 # optional: alpha0_deg (default 4), phase0_deg, roll0_deg,
                          #   transverse_rate_rad_s (0-0.04, default 0), transverse_az_deg
[effect]                  # optional; default none
name = "periodic_forcing"
params = { cm = 0.005, freq_hz = 0.83 }
[effect2]                 # optional: a second, different effect (WORLD.md: a drop hides up
                          #   to two), in the same form
[film]                    # optional
defects = "random"        # random (sizes drawn from WORLD.md's ranges by the seed) | none | max
bit_depth = 8             # 8 or 16
motion_blur = true        # average over the 180-deg shutter's exposure (false: instant at mid)
```
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from annulus.errors import InputError
from annulus.footage.manifest import drop_id
from annulus.physics.effects import apply_effect, effect, resolve_params
from annulus.physics.sixdof import RELEASE_RATE_MAX, SimParams, release_cone_deg
from annulus.synth.scene import SideLook
from annulus.world.fields import Table, load_toml
from annulus.world.limits import CD_RANGE, COEFF_MAX, ROLL_RPS_MAX
from annulus.world.registry import Model, model

DEFECT_MODES = ("random", "none", "max")


@dataclass(frozen=True)
class Film:
    """How the film and scan treat the pictures."""

    defects: str = "random"
    bit_depth: int = 8
    motion_blur: bool = True


@dataclass(frozen=True)
class DropDescription:
    """One synthetic drop. Angles in degrees, rates in rps."""

    id: str
    model: Model
    roll_rps: float
    seed: int
    nominal_roll_rps: float
    Cdyn: float
    Cmalpha: float | None = None
    CLalpha: float | None = None
    CD: float | None = None
    alpha0_deg: float = 4.0
    phase0_deg: float = 0.0
    roll0_deg: float = 0.0
    # WORLD.md: every release leaves a transverse rate (up to 0.04 rad/s); 0 here by default so
    # a description says it, as pipelines/ do
    release_rate_rad_s: float = 0.0
    release_rate_az_deg: float = 0.0
    effect: str = "none"
    effect_params: tuple[tuple[str, float], ...] = ()  # resolved, defaults filled in
    film: Film = field(default_factory=Film)
    source: str | None = None  # the TOML file it came from
    side_look: SideLook | None = None  # tests: side footage unlike the reader's model
    effect2: str = "none"
    effect2_params: tuple[tuple[str, float], ...] = ()

    def params_of(self, name: str) -> dict[str, float] | None:
        """The parameters of the hidden effect `name`, if the drop hides it (either one)."""
        for e, p in ((self.effect, self.effect_params), (self.effect2, self.effect2_params)):
            if e == name:
                return dict(p)
        return None

    @property
    def effect_kind(self) -> str:
        return effect(self.effect).kind

    @property
    def params(self) -> dict[str, float]:
        return dict(self.effect_params)

    def sim_params(self) -> SimParams:
        """The simulator's parameters, with a motion ("sim") effect applied. Render effects
        (light_offset, camera_pose_error) leave the motion alone."""
        m = self.model
        sp = SimParams(model=m, p_rps=self.roll_rps, Cdyn=self.Cdyn,
                       Cmalpha=self.Cmalpha, CLalpha=self.CLalpha, CD=self.CD,
                       alpha0_deg=self.alpha0_deg, phase0_deg=self.phase0_deg,
                       roll0_deg=self.roll0_deg,
                       cone_deg=release_cone_deg(m, self.roll_rps, self.release_rate_rad_s),
                       cone_az_deg=self.release_rate_az_deg)
        # nonlinear_damping sets its c2 from the drop's own coefficients: applied last
        sims = [(e, dict(p)) for e, p in ((self.effect, self.effect_params),
                                           (self.effect2, self.effect2_params))
                if e != "none" and effect(e).kind == "sim"]
        for e, p in sorted(sims, key=lambda x: x[0] == "nonlinear_damping"):
            sp = apply_effect(sp, e, p)
        return sp

    def with_film(self, **kw) -> DropDescription:
        return replace(self, film=replace(self.film, **kw))


def _effect(t: Table | None) -> tuple[str, tuple[tuple[str, float], ...]]:
    if t is None:
        return "none", ()
    t.unknown({"name", "params"})
    name = t.string("name")
    try:
        effect(name)
    except InputError as e:
        raise t.error("name", e.reason) from None
    given = t.data.get("params", {})
    if not isinstance(given, dict):
        raise t.error("params", "expected a table of parameter = number")
    try:
        vals = resolve_params(name, given)
    except InputError as e:
        raise t.error("params", e.reason) from None
    return name, tuple(sorted(vals.items()))


def _film(t: Table | None) -> Film:
    if t is None:
        return Film()
    t.unknown({"defects", "bit_depth", "motion_blur"})
    bit_depth = t.integer("bit_depth", 8)
    if bit_depth not in (8, 16):
        raise t.error("bit_depth", f"must be 8 or 16, got {bit_depth}")
    mb = t.data.get("motion_blur", True)
    if not isinstance(mb, bool):
        raise t.error("motion_blur", f"expected true or false, got {mb!r}")
    return Film(defects=t.string("defects", "random", choices=DEFECT_MODES),
                bit_depth=bit_depth, motion_blur=mb)


def description_from_dict(data: dict, source: str | Path | None = None) -> DropDescription:
    """Parse a description already loaded from TOML. Errors name the file and field."""
    top = Table(data, source)
    top.unknown({"drop", "coefficients", "release", "effect", "effect2", "film"})
    d = top.table("drop")
    d.unknown({"id", "model", "roll_rps", "seed", "nominal_roll_rps"})
    try:
        m = model(d.string("model"))
    except InputError as e:
        raise d.error("model", e.reason) from None
    roll = d.number("roll_rps", lo=-ROLL_RPS_MAX, hi=ROLL_RPS_MAX)
    seed = d.integer("seed", lo=0)
    c = top.table("coefficients", required=False)
    if c is None:
        raise top.error("coefficients", "missing table (Cdyn is required)")
    c.unknown({"Cdyn", "Cmalpha", "CLalpha", "CD"})
    opt = {k: (c.number(k, lo=-COEFF_MAX, hi=COEFF_MAX) if c.has(k) else None)
           for k in ("Cmalpha", "CLalpha", "CD")}
    if opt["CD"] is not None and opt["CD"] <= 0:
        raise c.error("CD", f"must be > 0, got {opt['CD']!r}")
    if opt["CD"] is not None and not CD_RANGE[0] <= opt["CD"] <= CD_RANGE[1]:
        raise c.error("CD", f"must be within [{CD_RANGE[0]:g}, {CD_RANGE[1]:g}]")
    r = top.table("release", required=False) or Table({}, source, "release")
    r.unknown({"alpha0_deg", "phase0_deg", "roll0_deg", "transverse_rate_rad_s",
               "transverse_az_deg"})
    name, params = _effect(top.table("effect", required=False))
    name2, params2 = _effect(top.table("effect2", required=False))
    if name2 != "none" and name2 == name:
        raise top.error("effect2", f"must differ from [effect] ({name})")
    return DropDescription(
        id=drop_id(d), model=m, roll_rps=roll, seed=seed,
        nominal_roll_rps=d.number("nominal_roll_rps", roll, lo=-ROLL_RPS_MAX, hi=ROLL_RPS_MAX),
        Cdyn=c.number("Cdyn", lo=-COEFF_MAX, hi=COEFF_MAX), **opt,
        alpha0_deg=r.number("alpha0_deg", 4.0, lo=0.0, hi=89.0),
        phase0_deg=r.number("phase0_deg", 0.0), roll0_deg=r.number("roll0_deg", 0.0),
        release_rate_rad_s=r.number("transverse_rate_rad_s", 0.0, lo=0.0, hi=RELEASE_RATE_MAX),
        release_rate_az_deg=r.number("transverse_az_deg", 0.0),
        effect=name, effect_params=params, film=_film(top.table("film", required=False)),
        source=str(source) if source is not None else None, effect2=name2,
        effect2_params=params2,
)


def load_description(path: str | Path) -> DropDescription:
    """Read a drop description TOML (see the module docstring)."""
    return description_from_dict(load_toml(path), path)


def description_dict(d: DropDescription) -> dict:
    """The description as TOML data, effect parameters resolved (for the truth folder)."""
    out: dict = {"drop": {"id": d.id, "model": d.model.id, "roll_rps": d.roll_rps,
                          "seed": d.seed, "nominal_roll_rps": d.nominal_roll_rps}}
    co = {"Cdyn": d.Cdyn}
    co.update({k: getattr(d, k) for k in ("Cmalpha", "CLalpha", "CD")
               if getattr(d, k) is not None})
    out["coefficients"] = co
    out["release"] = {"alpha0_deg": d.alpha0_deg, "phase0_deg": d.phase0_deg,
                      "roll0_deg": d.roll0_deg,
                      "transverse_rate_rad_s": d.release_rate_rad_s,
                      "transverse_az_deg": d.release_rate_az_deg}
    out["effect"] = {"name": d.effect, "params": dict(d.effect_params)}
    if d.effect2 != "none":
        out["effect2"] = {"name": d.effect2, "params": dict(d.effect2_params)}
    out["film"] = {"defects": d.film.defects, "bit_depth": d.film.bit_depth,
                   "motion_blur": d.film.motion_blur}
    if d.side_look is not None:
        out["side_look"] = {k: v for k, v in asdict(d.side_look).items() if v is not None}
    return out
