"""Frame sources: numbered image sequences (PNG, TIFF; 8- or 16-bit) and video files.

Frames are read once, in order. A frame that cannot be decoded is yielded with `image=None`
and a reason, so one damaged frame never stops a run. Images come out as float32 grey in
8-bit units (16-bit data are divided by 257), rows x columns.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from annulus.errors import InputError

FRAME_RE = re.compile(r"^frame_(\d+)\.(png|tif|tiff)$", re.IGNORECASE)
VIDEO_EXT = {".avi", ".mkv", ".mov", ".mp4", ".nut"}


@dataclass(frozen=True)
class Frame:
    number: int
    image: np.ndarray | None
    problem: str = ""  # why image is None, or a note (e.g. "16-bit")


def _to_grey(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    if img.dtype == np.uint16:
        return img.astype(np.float32) * np.float32(1.0 / 257.0)
    if img.dtype == np.uint8:
        return img.astype(np.float32)
    return img.astype(np.float32)


class FrameSource:
    """A clip's frames in film-frame order. `numbers` lists every frame the clip holds."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.video = self.path.is_file() and self.path.suffix.lower() in VIDEO_EXT
        if self.video:
            cap = cv2.VideoCapture(str(self.path))
            ok = cap.isOpened()
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if ok else 0
            ok = ok and cap.read()[0]
            cap.release()
            if not ok:
                raise InputError("not a readable video file", self.path)
            self.files: list[Path] = []
            self.numbers = list(range(max(n, 0)))
            return
        if not self.path.exists():
            raise InputError("clip not found", self.path)
        if not self.path.is_dir():
            raise InputError("expected a clip folder of frame_NNNNNN.png/.tif or a video file",
                             self.path)
        found: dict[int, Path] = {}
        for p in self.path.iterdir():
            m = FRAME_RE.match(p.name)
            if not m:
                continue
            k = int(m.group(1))
            if k in found:
                raise InputError(f"duplicate frame number {k} ({found[k].name} and {p.name})",
                                 self.path)
            found[k] = p
        if not found:
            raise InputError("no frames (expected files named frame_NNNNNN.png or .tif)",
                             self.path)
        self.numbers = sorted(found)
        self.files = [found[k] for k in self.numbers]

    def __len__(self) -> int:
        return len(self.numbers)

    def __iter__(self) -> Iterator[Frame]:
        return self.iter_numbers(None)

    def iter_numbers(self, wanted: set[int] | None) -> Iterator[Frame]:
        """Frames in order; only those numbered in `wanted` when given (image sequences)."""
        if self.video:
            yield from self._video()
            return
        shape = None
        for k, f in zip(self.numbers, self.files):
            if wanted is not None and k not in wanted:
                continue
            try:
                if f.stat().st_size == 0:
                    yield Frame(k, None, "empty file")
                    continue
                img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
            except (OSError, cv2.error):
                img = None
            if img is None:
                yield Frame(k, None, "unreadable or truncated image")
                continue
            g = _to_grey(img)
            if shape is None:
                shape = g.shape
            elif g.shape != shape:
                yield Frame(k, None, f"size {g.shape[1]}x{g.shape[0]} differs from the clip's "
                                     f"{shape[1]}x{shape[0]}")
                continue
            yield Frame(k, g, "16-bit" if img.dtype == np.uint16 else "")

    def _video(self) -> Iterator[Frame]:
        cap = cv2.VideoCapture(str(self.path))
        k = 0
        try:
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                yield Frame(k, _to_grey(img))
                k += 1
        finally:
            cap.release()
        self.numbers = list(range(k))
