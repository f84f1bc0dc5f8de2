"""Frame sources: numbered image sequences (PNG, TIFF; 8- or 16-bit) and video files.

Frames are read once, in order. A frame that cannot be decoded is yielded with `image=None`
and a reason, so one damaged frame never stops a run. Images come out as float32 grey in
8-bit units (16-bit data are divided by 257), rows x columns.
"""

from __future__ import annotations

import queue
import re
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from annulus.errors import InputError
from annulus.footage.safe_io import MAX_IMAGE_PIXELS, decode_image, input_path

# ASCII digits only (not "frame_١٢.png"), the whole name (not one ending in a newline)
FRAME_RE = re.compile(r"frame_([0-9]+)\.(png|tif|tiff)\Z", re.IGNORECASE | re.ASCII)
VIDEO_EXT = {".avi", ".mkv", ".mov", ".mp4", ".nut"}


@dataclass(frozen=True)
class Frame:
    number: int
    image: np.ndarray | None
    problem: str = ""  # why image is None, or a note (e.g. "16-bit")


def _to_grey(img: np.ndarray) -> np.ndarray | str:
    """Grey float32 in 8-bit units, or why the image is not a scan this project reads."""
    if img.dtype not in (np.uint8, np.uint16):
        return f"unsupported pixel type {img.dtype} (expected 8- or 16-bit)"
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    elif img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    if img.ndim != 2 or img.size == 0:
        return f"unsupported image layout {'x'.join(map(str, img.shape))}"
    if img.dtype == np.uint16:
        return img.astype(np.float32) * np.float32(1.0 / 257.0)
    return img.astype(np.float32)


MAX_FRAME_NUMBER = 10**9


def folder_video(folder: Path) -> Path | None:
    """The one video file of a clip folder that holds no frame_NNNNNN files (a scan
    delivered as a video beside its camera.toml); None if it holds frames or no video.
    Several videos are an error: which one is the clip is not known."""
    try:
        entries = [p for p in folder.iterdir() if not p.name.startswith(".")]
    except OSError:
        return None
    if any(FRAME_RE.match(p.name) for p in entries):
        return None
    videos = sorted(p for p in entries if p.suffix.lower() in VIDEO_EXT and p.is_file())
    if len(videos) > 1:
        raise InputError("the clip folder holds several video files ("
                         + ", ".join(p.name for p in videos[:3]) + "): give one", folder)
    return videos[0] if videos else None


SWITCH_S = 0.0005   # s: the interpreter's thread switch interval while a reader runs


def prefetched(frames: Iterator[Frame], depth: int = 3, work=None) -> Iterator:
    """`frames` in the same order, decoded up to `depth` ahead in a reader thread: OpenCV's
    decode releases the GIL, so the next frame's decode overlaps this one's measurement.
    An error in the reader is raised here; closing this generator stops the reader.

    `work(frame, spare)`, if given, runs in the reader thread on each frame before it is
    handed over, and (frame, its result) pairs are yielded. `spare` is True when a decoded
    frame is already waiting (the consumer is the slower: the reader's time is spare), so
    that work which the consumer would otherwise do itself can be taken on only then."""
    q: queue.Queue = queue.Queue(depth)
    stop = threading.Event()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def read() -> None:
        try:
            for fr in frames:
                item = fr if work is None else (fr, work(fr, q.qsize() > 0))
                if not put((item, None)):
                    break
            else:
                put((None, None))
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer, raised there
            put((None, exc))
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()   # a video's capture released in the thread that used it

    t = threading.Thread(target=read, name="frame-reader", daemon=True)
    # the reader takes the GIL back after each decode: at the default 5-ms switch interval
    # it would wait most of a frame's measurement for it
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, SWITCH_S))
    # OpenCV's own pool splits a blur or a warp over the cores, and its workers wait for
    # the next job awake: beside the reader thread they take the core it needs (tracking
    # 10 % slower, a core-second more CPU on 300 frames); these two threads are the
    # parallelism here
    cv_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    t.start()
    try:
        while True:
            fr, exc = q.get()
            if exc is not None:
                raise exc
            if fr is None:
                return
            yield fr
    finally:
        stop.set()
        t.join()
        sys.setswitchinterval(switch)
        cv2.setNumThreads(cv_threads)


class FrameSource:
    """A clip's frames in film-frame order. `numbers` lists every frame the clip holds.

    Files are ordered by the film-frame number in their names, not by name or listing order
    (`frame_9.png` comes before `frame_000010.png`); two names with one number are an error.
    `shape` (rows, columns), where given, is the size every frame must have (the camera's
    scan); without it the first frame that decodes fixes it. A frame of another size, pixel
    type or layout is yielded with `image=None` like an undecodable one."""

    def __init__(self, path: str | Path, shape: tuple[int, int] | None = None):
        self.path = Path(path)
        self.shape = None if shape is None else (int(shape[0]), int(shape[1]))
        if self.path.is_dir():
            self.path = folder_video(self.path) or self.path
        self.video = self.path.is_file() and self.path.suffix.lower() in VIDEO_EXT
        if self.video:
            input_path(self.path)  # OpenCV crashes on a name that is not UTF-8
            ok, n = False, 0.0
            try:
                cap = cv2.VideoCapture(str(self.path))
                try:
                    ok = cap.isOpened()
                    n = cap.get(cv2.CAP_PROP_FRAME_COUNT) if ok else 0.0
                    w, h = (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)
                            ) if ok else (0.0, 0.0)
                    if not w * h <= MAX_IMAGE_PIXELS:  # the header before a frame is decoded
                        raise InputError(f"video frames of {w:.0f}x{h:.0f}: too large for a "
                                         "scan", self.path)
                    ok = ok and cap.read()[0]
                finally:
                    cap.release()
            except cv2.error:
                ok = False
            if not ok:
                raise InputError("not a readable video file", self.path)
            self.files: list[Path] = []
            # the container's count is a hint (exact once the frames have been read)
            n = int(n) if np.isfinite(n) and 0 < n <= 10**7 else 0
            self.numbers = list(range(n))
            return
        if not self.path.exists():
            raise InputError("clip not found", self.path)
        if not self.path.is_dir():
            raise InputError("expected a clip folder of frame_NNNNNN.png/.tif or a video file",
                             self.path)
        found: dict[int, Path] = {}
        try:
            entries = list(self.path.iterdir())
        except OSError as e:
            raise InputError(f"cannot list the clip folder ({e.strerror})", self.path) from None
        for p in entries:
            m = FRAME_RE.match(p.name)
            if not m:
                continue
            k = int(m.group(1))
            if k > MAX_FRAME_NUMBER:
                raise InputError(f"frame number {k} out of range ({p.name})", self.path)
            if k in found:
                raise InputError(f"duplicate frame number {k} ({found[k].name} and {p.name})",
                                 self.path)
            found[k] = p
        if not found:
            raise InputError("no frames (expected files named frame_NNNNNN.png or .tif)",
                             self.path)
        self.numbers = sorted(found)
        self.files = [found[k] for k in self.numbers]

    @staticmethod
    def is_video_clip(path: str | Path) -> bool:
        """Whether a clip path is a video file or a folder holding one (no frame files)."""
        p = Path(path)
        if p.is_dir():
            p = folder_video(p) or p
        return p.is_file() and p.suffix.lower() in VIDEO_EXT

    def __len__(self) -> int:
        return len(self.numbers)

    def __iter__(self) -> Iterator[Frame]:
        return self.iter_numbers(None)

    def iter_numbers(self, wanted: set[int] | None) -> Iterator[Frame]:
        """Frames in order; only those numbered in `wanted` when given (image sequences)."""
        if self.video:
            if wanted is None:
                yield from self._video()
            elif wanted:
                yield from (f for f in self._video(min(wanted), max(wanted) + 1)
                            if f.number in wanted)
            return
        shape = self.shape
        for k, f in zip(self.numbers, self.files):
            if wanted is not None and k not in wanted:
                continue
            try:
                if not f.is_file():
                    yield Frame(k, None, "not a regular file")
                    continue
                # the header checked before decoding; a FIFO or device never opened
                img = decode_image(f, self.shape)
                if isinstance(img, str):
                    yield Frame(k, None, img)
                    continue
                g = _to_grey(img)
            except (OSError, cv2.error, MemoryError, ValueError):
                img = g = None
            if img is None or g is None:
                yield Frame(k, None, "unreadable or truncated image")
                continue
            if isinstance(g, str):
                yield Frame(k, None, g)
                continue
            fr, shape = self._sized(k, g, shape, "16-bit" if img.dtype == np.uint16 else "")
            yield fr

    def _sized(self, k: int, g: np.ndarray, shape: tuple[int, int] | None, note: str
               ) -> tuple[Frame, tuple[int, int]]:
        if shape is None:
            shape = g.shape
        if g.shape != shape:
            whose = "camera's scans" if self.shape is not None else "clip's first frame"
            return Frame(k, None, f"size {g.shape[1]}x{g.shape[0]} differs from the {whose} "
                                  f"{shape[1]}x{shape[0]}"), shape
        return Frame(k, g, note), shape

    def iter_video(self, start: int, stop: int | None = None) -> Iterator[Frame]:
        """A video's frames numbered start to stop - 1 (to its end when stop is None), read
        from a seek to `start`: a reader task's share of a video clip."""
        return self._video(start, stop)

    def _video(self, start: int = 0, stop: int | None = None) -> Iterator[Frame]:
        cap = cv2.VideoCapture(str(self.path))
        k = 0
        shape = self.shape
        whole = start == 0 and stop is None
        try:
            if start > 0:
                # seek, then check the decoder is where it was asked to be; else read forward
                try:
                    ok = cap.set(cv2.CAP_PROP_POS_FRAMES, float(start)) and \
                        int(cap.get(cv2.CAP_PROP_POS_FRAMES)) == start
                except cv2.error:
                    ok = False
                if ok:
                    k = start
                else:
                    cap.release()
                    cap = cv2.VideoCapture(str(self.path))
                    while k < start and cap.grab():
                        k += 1
                    if k < start:
                        return
            while stop is None or k < stop:
                try:
                    ok, img = cap.read()
                except cv2.error:
                    ok = False
                if not ok or img is None:
                    break
                g = _to_grey(img)
                if isinstance(g, str):
                    yield Frame(k, None, g)
                else:
                    fr, shape = self._sized(k, g, shape, "")
                    yield fr
                k += 1
        finally:
            cap.release()
        if whole:
            self.numbers = list(range(k))
