"""The clip sidecar `camera.toml` of WORLD.md: a profile's intrinsics, overridden field by
field, plus the pose and marks actually used."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import tomli_w

from annulus.errors import InputError
from annulus.world.fields import Table, load_toml
from annulus.world.registry import CameraSpec, Intrinsics, Marks, Pose, camera_profile

SIDECAR = "camera.toml"
_INTR = ("focal_length_mm", "pixel_pitch_mm", "principal_point_px", "radial_k1", "nominal_fps",
         "picture_columns")
_POSE = ("position_ft", "look_at_ft", "image_up")
_MARKS = ("release_lamp_ft", "timing_lamp_box_px", "timing_period_s", "timing_pulse_s")
# Bounds far outside any real camera or building: they only keep the arithmetic finite.
MAX_FT = 1.0e5
MIN_FOV_DEG, MAX_FOV_DEG = 0.05, 120.0  # the picture's diagonal field of view


def _intrinsics(t: Table | None, base: Intrinsics) -> Intrinsics:
    if t is None:
        return base
    t.unknown(set(_INTR))
    cols = t.vector("picture_columns", 2, base.picture_columns, bound=1.0e6)
    if any(c != int(c) for c in cols):
        raise t.error("picture_columns", f"expected whole column numbers, got {list(cols)}")
    intr = Intrinsics(
        focal_length_mm=t.number("focal_length_mm", base.focal_length_mm, positive=True,
                                 lo=0.1, hi=1.0e5),
        pixel_pitch_mm=t.number("pixel_pitch_mm", base.pixel_pitch_mm, positive=True,
                                lo=1.0e-5, hi=10.0),
        principal_point_px=t.vector("principal_point_px", 2, base.principal_point_px,
                                    bound=1.0e6),
        radial_k1=t.number("radial_k1", base.radial_k1, lo=-1.0, hi=1.0),
        nominal_fps=t.number("nominal_fps", base.nominal_fps, positive=True, lo=0.1,
                             hi=1.0e5),
        picture_columns=(int(cols[0]), int(cols[1])),
        width_px=base.width_px, height_px=base.height_px)
    c0, c1 = intr.picture_columns
    if not 0 <= c0 < c1 <= intr.width_px:
        raise t.error("picture_columns", f"must satisfy 0 <= first < end <= {intr.width_px}")
    cx, cy = intr.principal_point_px
    if not (0 <= cx < intr.width_px and 0 <= cy < intr.height_px):
        raise t.error("principal_point_px", "lies outside the frame")
    # physical together, not only each in range: the picture's field of view, and a lens
    # whose distortion does not fold the picture's corners back (r_d = r (1 + k1 r^2) must
    # grow out to the corner: 1 + 3 k1 r^2 > 0)
    half = 0.5 * math.hypot(intr.width_px, intr.height_px) * intr.pixel_pitch_mm
    fov = 2.0 * math.degrees(math.atan(half / intr.focal_length_mm))
    if not MIN_FOV_DEG <= fov <= MAX_FOV_DEG:
        raise t.error("focal_length_mm",
                      f"with pixel_pitch_mm {intr.pixel_pitch_mm:g} over {intr.width_px}x"
                      f"{intr.height_px} pixels the field of view is {fov:.3g} deg "
                      f"(a camera here sees {MIN_FOV_DEG:g}-{MAX_FOV_DEG:g} deg)")
    r2 = (half / intr.focal_length_mm) ** 2
    if 1.0 + 3.0 * intr.radial_k1 * r2 <= 0.0:
        raise t.error("radial_k1", "folds the picture's corners back (1 + 3 k1 r^2 <= 0 "
                                   "at the corner)")
    return intr


def _pose(t: Table | None, base: Pose) -> Pose:
    if t is None:
        return base
    t.unknown(set(_POSE))
    pose = Pose(t.vector("position_ft", 3, base.position_ft, bound=MAX_FT),
                t.vector("look_at_ft", 3, base.look_at_ft, bound=MAX_FT),
                t.vector("image_up", 3, base.image_up, bound=1.0e6))
    f = np.subtract(pose.look_at_ft, pose.position_ft)
    nf = np.linalg.norm(f)
    if nf < 1.0e-6:
        raise t.error("look_at_ft", "equals position_ft")
    up = np.asarray(pose.image_up)
    # within 1 deg of the line of sight the image's roll is ill-defined
    if np.linalg.norm(up) < 1.0e-6 or \
            np.linalg.norm(np.cross(up, f / nf)) < 0.0175 * np.linalg.norm(up):
        raise t.error("image_up", "is zero or (nearly) parallel to the line of sight")
    return pose


def _marks(t: Table | None, base: Marks, intr: Intrinsics, path: str | Path) -> Marks:
    fps = intr.nominal_fps
    if t is None:
        if base.timing_period_s * fps < 2.0:
            raise InputError(f"timing_period_s {base.timing_period_s:g} s is shorter than two "
                             f"frames at nominal_fps {fps:g}", path,
                             "intrinsics.nominal_fps")
        return base
    t.unknown(set(_MARKS))
    box = t.vector("timing_lamp_box_px", 4, base.timing_lamp_box_px)
    if any(b != int(b) for b in box):
        raise t.error("timing_lamp_box_px", "expected whole pixel numbers")
    x0, y0, x1, y1 = (int(b) for b in box)
    if not (0 <= x0 < x1 <= intr.width_px and 0 <= y0 < y1 <= intr.height_px):
        raise t.error("timing_lamp_box_px", "must be x0 < x1, y0 < y1 inside the frame")
    c0, c1 = intr.picture_columns
    if not (x1 <= c0 or x0 >= c1):  # WORLD.md: the mark is in the film's margin
        raise t.error("timing_lamp_box_px", f"columns {x0}-{x1} overlap the picture "
                                            f"(picture_columns {c0}-{c1}): the timing mark is "
                                            "in the film's margin")
    marks = Marks(release_lamp_ft=t.vector("release_lamp_ft", 3, base.release_lamp_ft,
                                           bound=MAX_FT),
                  timing_lamp_box_px=(x0, y0, x1, y1),
                  timing_period_s=t.number("timing_period_s", base.timing_period_s,
                                           positive=True, hi=60.0),
                  timing_pulse_s=t.number("timing_pulse_s", base.timing_pulse_s, positive=True,
                                          lo=1.0e-5))
    if marks.timing_pulse_s >= marks.timing_period_s:
        raise t.error("timing_pulse_s", "must be shorter than timing_period_s")
    # the lamp's pulses against the frame rate: a period of fewer than two frames cannot be
    # told from its aliases (and the clock's fit has nothing to hold on to)
    if marks.timing_period_s * fps < 2.0:
        raise t.error("timing_period_s", f"{marks.timing_period_s:g} s is shorter than two "
                                         f"frames at nominal_fps {fps:g}")
    return marks


def parse_sidecar(data: dict, path: str | Path, profile: str | None = None) -> CameraSpec:
    t = Table(data, path)
    t.unknown({"profile", "intrinsics", "pose", "marks"})
    name = t.string("profile")
    if profile is not None and profile != name:
        raise InputError(f"sidecar says {name!r} but the camera was given as {profile!r}",
                         path, "profile")
    try:
        base = camera_profile(name)
    except InputError as e:
        raise InputError(e.reason, path, "profile") from None
    intr = _intrinsics(t.table("intrinsics", required=False), base.intrinsics)
    pose = _pose(t.table("pose", required=False), base.pose)
    marks = _marks(t.table("marks", required=False), base.marks, intr, path)
    return replace(base, intrinsics=intr, pose=pose, marks=marks)


def read_sidecar(path: str | Path, profile: str | None = None) -> CameraSpec:
    """Read a clip's `camera.toml` (or the file given). `profile`, where given, must match."""
    path = Path(path)
    if path.is_dir():
        path = path / SIDECAR
    return parse_sidecar(load_toml(path), path, profile)


def camera_for_clip(clip_dir: str | Path, profile: str | None) -> CameraSpec:
    """The clip's sidecar where there is one (checked against `profile`), else the profile."""
    side = Path(clip_dir) / SIDECAR
    if side.exists() or side.is_symlink():  # a dangling link or a loop: load_toml says which
        return parse_sidecar(load_toml(side), side, profile)
    if profile is None:
        raise InputError("no camera.toml in the clip and no --camera profile given", clip_dir)
    return camera_profile(profile)


def sidecar_dict(spec: CameraSpec) -> dict:
    i, p, m = spec.intrinsics, spec.pose, spec.marks
    return {
        "profile": spec.profile,
        "intrinsics": {
            "focal_length_mm": i.focal_length_mm, "pixel_pitch_mm": i.pixel_pitch_mm,
            "principal_point_px": list(i.principal_point_px), "radial_k1": i.radial_k1,
            "nominal_fps": i.nominal_fps, "picture_columns": list(i.picture_columns)},
        "pose": {"position_ft": list(p.position_ft), "look_at_ft": list(p.look_at_ft),
                 "image_up": list(p.image_up)},
        "marks": {"release_lamp_ft": list(m.release_lamp_ft),
                  "timing_lamp_box_px": list(m.timing_lamp_box_px),
                  "timing_period_s": m.timing_period_s, "timing_pulse_s": m.timing_pulse_s},
    }


def write_sidecar(path: str | Path, spec: CameraSpec) -> Path:
    """Write `camera.toml` (into a clip folder, or to the file given), atomically."""
    from annulus.footage.atomic import write_text

    path = Path(path)
    if path.is_dir():
        path = path / SIDECAR
    write_text(path, tomli_w.dumps(sidecar_dict(spec)))
    return path
