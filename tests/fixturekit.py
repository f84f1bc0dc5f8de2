"""The committed fixtures (fixtures/, made by fixtures/make.py): drop 16 on clean film, six
clips packed as tar.xz, with the renderer's truth. `FixtureDrop` unpacks a clip the first
time a test asks for it, into a folder that lives for the test session."""

from __future__ import annotations

import lzma
import tarfile
from dataclasses import replace
from pathlib import Path

import pandas as pd

from annulus.footage.manifest import read_manifest, write_manifest

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
TOP = ("mitchel6", "mitchel10", "milliken6", "milliken10")
SIDE = ("side356", "side154")


class FixtureDrop:
    """fixtures/ unpacked on demand under `root`: root/clips/<cam>, root/truth."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.truth_dir = FIXTURES / "truth"
        self.model = read_manifest(FIXTURES / "manifest.toml", check_clips=False).model

    def truth(self, cam: str) -> pd.DataFrame:
        return pd.read_csv(self.truth_dir / f"{cam}.csv", keep_default_na=False)

    def trajectory(self) -> pd.DataFrame:
        return pd.read_csv(self.truth_dir / "trajectory.csv")

    def clip(self, cam: str, window: tuple[float, float] | None = None,
             release_s: float | None = None) -> Path:
        """The clip folder; with `window`, only the data frames stamped in [t0, t1] (a scan
        of a shorter data segment); with `release_s`, only the release segment's frames
        within that many seconds of release (a shorter release segment)."""
        name = "_".join([cam] + ([f"{window[0]:g}_{window[1]:g}"] if window else [])
                        + ([f"r{release_s:g}"] if release_s else []))
        folder = self.root / "clips" / name
        if not folder.exists():
            keep = None
            if window is not None or release_s is not None:
                t = self.truth(cam)
                rel = t.segment == "release"
                if release_s is not None:
                    rel &= t.t_s.abs() <= release_s
                data = t.segment == "data"
                if window is not None:
                    data &= t.t_s.between(*window)
                keep = {f"frame_{int(k):06d}.png" for k in t.frame[rel | data]}
            _unpack(cam, folder, keep)
        return folder

    def manifest(self, cams: tuple[str, ...], window: tuple[float, float] | None = None,
                 name: str = "manifest.toml") -> Path:
        """A manifest beside the clips listing just `cams` (unpacked as `clip` does)."""
        m = read_manifest(FIXTURES / "manifest.toml", check_clips=False)
        rel = {c: self.clip(c, window).relative_to(self.root).as_posix() for c in cams}
        m = replace(m, top=tuple(rel[c] for c in cams if c in TOP),
                    side=tuple(rel[c] for c in cams if c in SIDE), path=None)
        return write_manifest(self.root / name, m)


def _unpack(cam: str, folder: Path, keep: set[str] | None) -> None:
    folder.mkdir(parents=True)
    with lzma.open(FIXTURES / "clips" / f"{cam}.tar.xz") as xz, \
            tarfile.open(fileobj=xz, mode="r|") as tar:
        for m in tar:
            name = Path(m.name).name
            if m.isfile() and (keep is None or name == "camera.toml" or name in keep):
                (folder / name).write_bytes(tar.extractfile(m).read())
