"""The drop manifest of WORLD.md: which model, which clips, the building's air."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import tomli_w

from annulus.errors import InputError
from annulus.footage.safe_io import input_path, safe_resolve
from annulus.world.fields import Table, load_toml
from annulus.world.registry import WORLD, Model, model, model_from_table

MODEL_FIELDS = ("shape", "half_angle_deg", "weight_lb", "I_slug_ft2", "Ix_slug_ft2",
                "cg_over_d_from_nose", "nose_to_base_in", "light_depth_in", "edge_radius_in",
                "CD", "CLalpha", "Cmalpha")


MAX_RELEASE_FT = 5000.0           # far above any building
MIN_FALL_FT = 20.0
RHO_RANGE = (1.0e-4, 1.0e-2)      # slug/ft^3: air from 30 km up to a deep mine (0.00238 at sea level)
_SAFE_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,99}", re.ASCII)


def drop_id(t: Table, key: str = "id") -> str:
    """A drop id that is a safe file name (drops of a campaign go in DIR/<id>/)."""
    v = t.string(key)
    if not _SAFE_ID.fullmatch(v) or ".." in v:
        raise t.error(key, f"{v[:60]!r} is not a safe file name (letters, digits, '.', '_', "
                           "'+', '-'; starting with a letter or digit; at most 100)")
    return v


@dataclass(frozen=True)
class Manifest:
    id: str
    model: Model
    release_height_ft: float
    net_height_ft: float
    nominal_roll_rps: float
    density_slug_ft3: float
    top: tuple[str, ...]
    side: tuple[str, ...]
    path: Path | None = None
    inline_model: bool = False

    @property
    def folder(self) -> Path:
        return self.path.parent if self.path is not None else Path(".")

    def clip_dirs(self) -> dict[str, Path]:
        """Clip folders keyed by their relative path, top cameras first."""
        return {c: (self.folder / c) for c in (*self.top, *self.side)}


def _clip_list(t: Table, key: str, folder: Path, path: Path, check: bool) -> tuple[str, ...]:
    clips = t.strings(key, default=[])
    root = safe_resolve(folder)
    for c in clips:
        shown = c if len(c) <= 80 else c[:77] + "..."
        if not c.strip() or "\x00" in c:
            raise t.error(key, f"clip path {shown!r} is empty or holds a NUL character")
        p = Path(c)
        try:
            input_path(p, t.name(key))
            full = safe_resolve(folder / p, t.name(key))
            if p.is_absolute() or (full != root and root not in full.parents):
                raise t.error(key, f"clip path {shown!r} escapes the manifest's folder")
            is_dir = full.is_dir()
        except InputError as e:
            raise t.error(key, f"clip path {shown!r}: {e.reason}") from None
        except (OSError, ValueError) as e:
            why = getattr(e, "strerror", None) or str(e)
            raise t.error(key, f"clip path {shown!r} is not a usable path ({why})") from None
        if check and not is_dir:
            raise t.error(key, f"clip folder {shown!r} not found")
    return clips


def read_manifest(path: str | Path, check_clips: bool = True) -> Manifest:
    path = Path(path)
    t = Table(load_toml(path), path)
    t.unknown({"drop", "atmosphere", "clips", "model"})
    d = t.table("drop")
    d.unknown({"id", "model", "release_height_ft", "net_height_ft", "nominal_roll_rps"})
    inline = False
    if d.has("model") and isinstance(d.data["model"], dict):
        m, inline = model_from_table(d.table("model"), "inline"), True
    elif d.has("model"):
        name = d.string("model")
        try:
            m = model(name)
        except InputError as e:
            raise InputError(e.reason, path, "drop.model") from None
    elif t.has("model"):
        m, inline = model_from_table(t.table("model"), "inline"), True
    else:
        raise d.error("model", "missing field (a model id or an inline [model] table)")
    # physical bounds: a drop inside a building (WORLD.md: 466 ft), in air
    rel = d.number("release_height_ft", WORLD.release_point_ft[2], positive=True,
                   hi=MAX_RELEASE_FT)
    net = d.number("net_height_ft", WORLD.net_height_ft, lo=0.0)
    if net >= rel:
        raise d.error("net_height_ft", "must be below release_height_ft")
    if rel - net < MIN_FALL_FT:
        raise d.error("net_height_ft", f"leaves a fall of {rel - net:g} ft (at least "
                                       f"{MIN_FALL_FT:g} ft: the cameras film 1 s and more)")
    a = t.table("atmosphere", required=False)
    rho = a.number("density_slug_ft3", lo=RHO_RANGE[0], hi=RHO_RANGE[1]) if a is not None \
        else WORLD.density_slug_ft3
    c = t.table("clips")
    c.unknown({"top", "side"})
    top = _clip_list(c, "top", path.parent, path, check_clips)
    side = _clip_list(c, "side", path.parent, path, check_clips)
    if not top and not side:
        raise c.error("top", "the manifest names no clips")
    return Manifest(
        id=drop_id(d), model=m, release_height_ft=rel, net_height_ft=net,
        nominal_roll_rps=d.number("nominal_roll_rps", lo=-100, hi=100),
        density_slug_ft3=rho, top=top, side=side, path=path, inline_model=inline)


def check_profiles(m: Manifest) -> None:
    """Two clip folders of one camera profile would write one track over the other (tracks
    are kept per profile): an error naming both, before anything is tracked."""
    from annulus.footage.sidecar import read_sidecar

    seen: dict[str, str] = {}
    for rel, folder in m.clip_dirs().items():
        try:
            profile = read_sidecar(folder).profile if folder.is_dir() else None
        except InputError:
            continue   # `fuse` notes it
        if profile is None:
            continue
        if profile in seen:
            raise InputError(f"clips {seen[profile]!r} and {rel!r} are both camera {profile!r}"
                             " (one track would overwrite the other)", m.path, "clips")
        seen[profile] = rel


def manifest_dict(m: Manifest) -> dict:
    drop: dict = {"id": m.id}
    if m.inline_model:
        drop["model"] = {k: getattr(m.model, k) for k in MODEL_FIELDS}
    else:
        drop["model"] = m.model.id
    drop.update(release_height_ft=m.release_height_ft, net_height_ft=m.net_height_ft,
                nominal_roll_rps=m.nominal_roll_rps)
    return {"drop": drop, "atmosphere": {"density_slug_ft3": m.density_slug_ft3},
            "clips": {"top": list(m.top), "side": list(m.side)}}


def write_manifest(path: str | Path, m: Manifest) -> Path:
    from annulus.footage.atomic import write_text

    return write_text(path, tomli_w.dumps(manifest_dict(m)))


def model_for_clip(clip: Path, model_id: str | None) -> Model:
    """--model, else the model of a manifest up to two folders above that names this clip
    (or, for a video file, the folder holding it)."""
    if model_id:
        try:
            return model(model_id)
        except InputError as e:
            raise InputError(e.reason, field="--model") from None
    clip = safe_resolve(clip)
    names = {clip, clip.parent} if clip.is_file() else {clip}  # a video in its clip folder
    unread = []  # manifests (TOML files with [drop] and [clips]) that could not be read
    for folder in (clip.parent, clip.parent.parent, clip.parent.parent.parent):
        for mf in sorted(folder.glob("*.toml")):
            try:
                m = read_manifest(mf, check_clips=False)
            except InputError as e:
                try:
                    looks = {"drop", "clips"} <= set(load_toml(mf))
                except InputError:
                    looks = False
                if looks:
                    unread.append(str(e))
                continue
            if any(safe_resolve(m.folder / c) in names for c in (*m.top, *m.side)):
                return m.model
    why = f" (not read: {unread[0]})" if unread else ""
    raise InputError(f"no drop manifest names this clip{why}: give --model", clip)
