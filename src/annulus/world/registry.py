"""Models, camera profiles and the building of WORLD.md, loaded from package data into frozen
dataclasses. Units: ft, s, slug, lb; angles in degrees in files."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cache
from importlib import resources

from annulus.errors import InputError
from annulus.world.fields import Table, load_toml

G_FT_S2 = 32.174


def _data(name: str):
    return resources.files("annulus.world").joinpath("data", name)


@dataclass(frozen=True)
class World:
    """The building, its air and the base markings (WORLD.md)."""

    release_point_ft: tuple[float, float, float]
    net_height_ft: float
    net_size_ft: float
    net_mesh_ft: float
    density_slug_ft3: float
    gravity_ft_s2: float
    base_diameter_in: float
    annulus_inner_radius_in: float
    annulus_outer_radius_in: float
    annulus_reflectance: float
    interior_reflectance: float
    fiducial_reflectance: float
    fiducial_width_in: float
    fiducial_r0_in: float
    fiducial_r1_in: float
    side_silhouette_reflectance: float
    side_wall_reflectance: float


def _load_world() -> World:
    path = _data("world.toml")
    t = Table(load_toml(path), path)
    kw = {}
    for f in World.__dataclass_fields__:
        kw[f] = t.vector(f, 3) if f == "release_point_ft" else t.number(f)
    return World(**kw)


WORLD = _load_world()


@dataclass(frozen=True)
class Model:
    """A drop model (WORLD.md models table). Aerodynamic coefficients per rad."""

    id: str
    shape: str
    half_angle_deg: float
    weight_lb: float
    I_slug_ft2: float
    Ix_slug_ft2: float
    cg_over_d_from_nose: float
    nose_to_base_in: float
    light_depth_in: float
    edge_radius_in: float
    CD: float
    CLalpha: float
    Cmalpha: float
    d_in: float = 14.0

    @property
    def d_ft(self) -> float:
        return self.d_in / 12.0

    @property
    def area_ft2(self) -> float:
        return math.pi * self.d_ft**2 / 4.0

    @property
    def mass_slug(self) -> float:
        return self.weight_lb / G_FT_S2

    @property
    def cg_to_base_ft(self) -> float:
        """Distance from the c.g. back to the base plane along -x_b."""
        return (self.nose_to_base_in - self.cg_over_d_from_nose * self.d_in) / 12.0

    def terminal_speed_fps(self, density: float = WORLD.density_slug_ft3) -> float:
        return math.sqrt(2.0 * self.weight_lb / (density * self.area_ft2 * self.CD))


_MODEL_FIELDS = {
    "shape": "s", "half_angle_deg": "n", "weight_lb": "p", "I_slug_ft2": "p", "Ix_slug_ft2": "p",
    "cg_over_d_from_nose": "n", "nose_to_base_in": "p", "light_depth_in": "n",
    "edge_radius_in": "n", "CD": "p", "CLalpha": "n", "Cmalpha": "n",
}


_MODEL_MAX = {"weight_lb": 1.0e4, "CD": 10.0}


def model_from_table(t: Table, model_id: str) -> Model:
    """Build a Model from a TOML table (package data or a manifest's inline [model])."""
    t.unknown(set(_MODEL_FIELDS) | {"id", "d_in"})
    kw: dict = {"id": model_id}
    for k, kind in _MODEL_FIELDS.items():
        if kind == "s":
            kw[k] = t.string(k, default="")
        elif kind == "p":  # physical: a model of inches, pounds and slug ft^2
            kw[k] = t.number(k, positive=True, lo=1.0e-6, hi=_MODEL_MAX.get(k, 1.0e3))
        else:
            kw[k] = t.number(k, default=0.0 if k == "edge_radius_in" else None,
                             lo=-1.0e3, hi=1.0e3)
    kw["d_in"] = t.number("d_in", default=14.0, positive=True, hi=1.0e3)
    m = Model(**kw)
    if not 0 < m.light_depth_in < m.nose_to_base_in:
        raise t.error("light_depth_in", "must lie between the base plane and the nose")
    if not 0 < m.half_angle_deg < 90:
        raise t.error("half_angle_deg", "must be between 0 and 90")
    return m


@cache
def models() -> dict[str, Model]:
    path = _data("models.toml")
    raw = load_toml(path)
    return {k: model_from_table(Table(v, path, k), k) for k, v in raw.items()}


def model(model_id: str) -> Model:
    try:
        return models()[model_id]
    except KeyError:
        raise InputError(f"unknown model {model_id!r} (known: {', '.join(models())})",
                         field="model") from None


@dataclass(frozen=True)
class Intrinsics:
    focal_length_mm: float
    pixel_pitch_mm: float
    principal_point_px: tuple[float, float]
    radial_k1: float
    nominal_fps: float
    picture_columns: tuple[int, int]
    width_px: int = 1024
    height_px: int = 752

    @property
    def focal_px(self) -> float:
        return self.focal_length_mm / self.pixel_pitch_mm


@dataclass(frozen=True)
class Pose:
    position_ft: tuple[float, float, float]
    look_at_ft: tuple[float, float, float]
    image_up: tuple[float, float, float]


@dataclass(frozen=True)
class Marks:
    release_lamp_ft: tuple[float, float, float]
    timing_lamp_box_px: tuple[int, int, int, int]
    timing_period_s: float
    timing_pulse_s: float


@dataclass(frozen=True)
class CameraSpec:
    """One camera: a profile's intrinsics, pose and marks, as a sidecar states them."""

    profile: str
    kind: str  # "top" or "side"
    intrinsics: Intrinsics
    pose: Pose
    marks: Marks

    def with_pose(self, pose: Pose) -> CameraSpec:
        return replace(self, pose=pose)


@cache
def camera_profiles() -> dict[str, CameraSpec]:
    path = _data("cameras.toml")
    raw = Table(load_toml(path), path)
    c = raw.table("common")
    out = {}
    for name in raw.data:
        if name == "common":
            continue
        t = raw.table(name)
        intr = Intrinsics(
            focal_length_mm=t.number("focal_length_mm", positive=True),
            pixel_pitch_mm=c.number("pixel_pitch_mm", positive=True),
            principal_point_px=c.vector("principal_point_px", 2),
            radial_k1=c.number("radial_k1"),
            nominal_fps=t.number("nominal_fps", positive=True),
            picture_columns=tuple(int(x) for x in c.vector("picture_columns", 2)),
            width_px=c.integer("width_px"),
            height_px=c.integer("height_px"),
        )
        pose = Pose(t.vector("position_ft", 3), t.vector("look_at_ft", 3), t.vector("image_up", 3))
        marks = Marks(
            release_lamp_ft=t.vector("release_lamp_ft", 3),
            timing_lamp_box_px=tuple(int(x) for x in c.vector("timing_lamp_box_px", 4)),
            timing_period_s=c.number("timing_period_s", positive=True),
            timing_pulse_s=c.number("timing_pulse_s", positive=True),
        )
        out[name] = CameraSpec(name, t.string("kind", choices=("top", "side")), intr, pose, marks)
    return out


def camera_profile(name: str) -> CameraSpec:
    try:
        return camera_profiles()[name]
    except KeyError:
        raise InputError(f"unknown camera profile {name!r} (known: {', '.join(camera_profiles())})",
                         field="profile") from None
