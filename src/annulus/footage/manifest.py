"""The drop manifest of WORLD.md: which model, which clips, the building's air."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tomli_w

from annulus.errors import InputError
from annulus.world.fields import Table, load_toml
from annulus.world.registry import WORLD, Model, model, model_from_table

MODEL_FIELDS = ("shape", "half_angle_deg", "weight_lb", "I_slug_ft2", "Ix_slug_ft2",
                "cg_over_d_from_nose", "nose_to_base_in", "light_depth_in", "edge_radius_in",
                "CD", "CLalpha", "Cmalpha")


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
    root = folder.resolve()
    for c in clips:
        shown = c if len(c) <= 80 else c[:77] + "..."
        if not c.strip() or "\x00" in c:
            raise t.error(key, f"clip path {shown!r} is empty or holds a NUL character")
        p = Path(c)
        try:
            full = (folder / p).resolve()
            if p.is_absolute() or (full != root and root not in full.parents):
                raise t.error(key, f"clip path {shown!r} escapes the manifest's folder")
            is_dir = full.is_dir()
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
    rel = d.number("release_height_ft", WORLD.release_point_ft[2], positive=True)
    net = d.number("net_height_ft", WORLD.net_height_ft, lo=0.0)
    if net >= rel:
        raise d.error("net_height_ft", "must be below release_height_ft")
    a = t.table("atmosphere", required=False)
    rho = a.number("density_slug_ft3", positive=True) if a is not None else WORLD.density_slug_ft3
    c = t.table("clips")
    c.unknown({"top", "side"})
    top = _clip_list(c, "top", path.parent, path, check_clips)
    side = _clip_list(c, "side", path.parent, path, check_clips)
    if not top and not side:
        raise c.error("top", "the manifest names no clips")
    return Manifest(
        id=d.string("id"), model=m, release_height_ft=rel, net_height_ft=net,
        nominal_roll_rps=d.number("nominal_roll_rps", lo=-100, hi=100),
        density_slug_ft3=rho, top=top, side=side, path=path, inline_model=inline)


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
