"""One safe way in for every input file and one guard for every output path (issue 17).

Inputs: `input_path` (a path the libraries under us can take: valid UTF-8, no NUL, no symlink
loop), `regular_file` (a regular file under a size cap: never a FIFO, a device, a folder or a
link to one), `read_input` (its bytes, read with the cap), `safe_resolve`. Images:
`image_header` reads a PNG's or TIFF's size from its first bytes and `decode_image` decodes
only what the header says is of the expected size, from bytes (OpenCV never sees the path).
Outputs: `check_outputs` refuses an output that is one of the inputs (or inside an input clip
folder under a frame's or the sidecar's name) and two outputs that are the same file.
Numbers: `finite_or_error` turns a non-finite result into an InputError naming what to fix.
"""

from __future__ import annotations

import errno
import os
import stat
import struct
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from annulus.errors import InputError

MAX_TOML_BYTES = 4 << 20        # a sidecar, manifest or description is a few kB
MAX_IMAGE_BYTES = 128 << 20     # a 16-bit 4k x 4k scan is 32 MB uncompressed
MAX_IMAGE_PIXELS = 64 << 20     # 8k x 8k: far beyond any scan of this project


def input_path(path: str | Path, field: str | None = None) -> Path:
    """`path` if every library can take it; else an InputError naming it."""
    s = os.fspath(path)
    if isinstance(s, bytes):
        s = os.fsdecode(s)
    if "\x00" in s:
        raise InputError("path holds a NUL character", repr(s), field)
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        shown = os.fsencode(s).decode("utf-8", "backslashreplace")
        raise InputError("path is not valid UTF-8 (rename it)", shown, field) from None
    return Path(s)


def shown(path: str | Path) -> str:
    """A path as it can be printed (undecodable bytes as escapes)."""
    s = os.fspath(path)
    return os.fsencode(s).decode("utf-8", "backslashreplace") if isinstance(s, str) else str(s)


def safe_resolve(path: str | Path, field: str | None = None) -> Path:
    """Path.resolve, with a symlink loop or an unusable path as an InputError."""
    try:
        return Path(path).resolve()
    except RuntimeError:  # Python 3.11: "Symlink loop from ..."
        raise InputError("symlink loop", shown(path), field) from None
    except (OSError, ValueError) as e:
        why = getattr(e, "strerror", None) or str(e)
        raise InputError(f"not a usable path ({why})", shown(path), field) from None


def file_status(path: str | Path) -> os.stat_result | None:
    """os.stat (following links), None when the path does not exist; a loop or another
    OS error is an InputError."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        return None
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise InputError("symlink loop", shown(path)) from None
        if e.errno == errno.ENAMETOOLONG:
            raise InputError("path too long", shown(path)[:200]) from None
        raise InputError(f"cannot read ({e.strerror})", shown(path)) from None
    except ValueError as e:
        raise InputError(f"not a usable path ({e})", shown(path)) from None


def _kind(st: os.stat_result) -> str:
    m = st.st_mode
    return ("a directory" if stat.S_ISDIR(m) else "a FIFO" if stat.S_ISFIFO(m) else
            "a device" if stat.S_ISCHR(m) or stat.S_ISBLK(m) else
            "a socket" if stat.S_ISSOCK(m) else "not a regular file")


def regular_file(path: str | Path, cap: int, what: str = "file",
                 field: str | None = None) -> os.stat_result:
    """The file's stat if it is a regular file of at most `cap` bytes."""
    st = file_status(path)
    if st is None:
        raise InputError("file not found", shown(path), field)
    if not stat.S_ISREG(st.st_mode):
        k = _kind(st)
        if k == "a directory":
            raise InputError(f"is a directory, expected a {what}", shown(path), field)
        raise InputError(f"is {k}, expected a regular {what}" if k != "not a regular file"
                         else f"not a regular file, expected a {what}", shown(path), field)
    if st.st_size > cap:
        raise InputError(f"{st.st_size} bytes: too large for a {what} (at most {cap})",
                         shown(path), field)
    return st


def read_input(path: str | Path, cap: int, what: str = "file") -> bytes:
    """The bytes of a regular input file of at most `cap` bytes (checked before opening,
    so a FIFO never blocks, and again while reading, so a growing file cannot run on)."""
    regular_file(path, cap, what)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as e:
        raise InputError(f"cannot read ({e.strerror})", shown(path)) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # swapped since the check
            raise InputError(f"not a regular file, expected a {what}", shown(path))
        # one read of the whole file (a regular file's short read is its end: no second
        # call to find it, each of which hands the interpreter to another thread and back)
        chunks, n, want = [], 0, min(st.st_size, cap) + 1
        while True:
            b = os.read(fd, want)
            if not b:
                break
            n += len(b)
            if n > cap:
                raise InputError(f"too large for a {what} (at most {cap} bytes)", shown(path))
            chunks.append(b)
            if len(b) < want:
                break
            want = 1 << 20   # it grew since fstat: on to the cap
    except OSError as e:
        raise InputError(f"cannot read ({e.strerror})", shown(path)) from None
    finally:
        os.close(fd)
    return b"".join(chunks)


# ------------------------------------------------------------------ images

def image_header(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR or a TIFF's first IFD; None if neither can be
    read (the decoder then decides, under the pixel cap)."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
        return struct.unpack(">II", data[16:24])
    if data[:4] in (b"II*\x00", b"MM\x00*") and len(data) >= 8:
        e = "<" if data[:2] == b"II" else ">"
        try:
            (off,) = struct.unpack(e + "I", data[4:8])
            (n,) = struct.unpack(e + "H", data[off:off + 2])
            w = h = None
            for i in range(min(n, 4096)):
                tag, typ, _cnt, val = struct.unpack(
                    e + "HHI4s", data[off + 2 + 12 * i: off + 14 + 12 * i])
                v = struct.unpack(e + ("H" if typ == 3 else "I"), val[:2 if typ == 3 else 4])[0]
                if tag == 256:
                    w = v
                elif tag == 257:
                    h = v
            if w is not None and h is not None:
                return int(w), int(h)
        except struct.error:
            return None
    return None


PNG_END = b"IEND\xaeB`\x82"  # a whole PNG's last 8 bytes: the IEND chunk and its CRC


def decode_image(path: str | Path, shape: tuple[int, int] | None) -> np.ndarray | str:
    """A frame file decoded as OpenCV's IMREAD_UNCHANGED would, or why it was not: not a
    regular file, too large, a header of another size than `shape` (rows, columns) or of
    more than MAX_IMAGE_PIXELS, undecodable. Decoded from bytes: the path never reaches
    OpenCV (which crashes on some names)."""
    import cv2

    try:
        data = read_input(path, MAX_IMAGE_BYTES, "image")
    except InputError as e:
        return e.reason
    if not data:
        return "empty file"
    size = image_header(data)
    if size is not None:
        w, h = size
        if shape is not None and (h, w) != tuple(shape):
            return f"size {w}x{h} differs from the camera's scans {shape[1]}x{shape[0]}"
        if w * h > MAX_IMAGE_PIXELS:
            return f"size {w}x{h} too large for a scan"
    elif shape is None and len(data) > 64 << 20:
        return "unreadable or truncated image"
    if data[:8] == b"\x89PNG\r\n\x1a\n" and data[-8:] != PNG_END:
        # a cut-short PNG is not handed to libpng, which would print "libpng error: Read
        # Error" on stderr naming no file: the caller's note names it
        return "unreadable or truncated image"
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except (cv2.error, MemoryError, ValueError, OverflowError):
        img = None
    if img is None:
        return "unreadable or truncated image"
    return img


# ------------------------------------------------------------------ outputs

def _resolved(paths: Iterable[str | Path]) -> set[Path]:
    """The paths resolved; one that cannot be (a loop) cannot be written either: left out."""
    out = set()
    for p in paths:
        try:
            out.add(safe_resolve(p))
        except InputError:
            pass
    return out


def _is_clip_folder(folder: Path) -> bool:
    """Whether a folder holds a clip (a sidecar or a frame): any clip, not only this
    command's, since a later run would read what is written there as footage."""
    from annulus.footage.frames import FRAME_RE

    try:
        return (folder / "camera.toml").exists() or any(
            FRAME_RE.match(p.name) for p in folder.iterdir())
    except OSError:
        return False


def check_outputs(outputs: Mapping[str, str | Path | None], inputs: Iterable[str | Path],
                  input_dirs: Iterable[str | Path] = ()) -> None:
    """Each output (keyed by the option or field that names it) must not be an input file
    nor a file inside an input folder that the program reads (a frame, a video, the
    sidecar), and no two outputs may be one file. Paths are compared resolved (links
    followed; a loop is an error)."""
    from annulus.footage.frames import FRAME_RE, VIDEO_EXT

    ins, dirs = _resolved(inputs), _resolved(input_dirs)
    seen: dict[Path, str] = {}
    for field, p in outputs.items():
        if p is None or str(p) in ("-", "/dev/null", "/dev/stdout", "/dev/stderr"):
            continue
        r = safe_resolve(p, field)
        if r in ins:
            raise InputError(f"{shown(p)} is an input of this command: it would be "
                             "overwritten", field=field)
        footage_name = (r.name == "camera.toml" or FRAME_RE.match(r.name)
                        or r.suffix.lower() in VIDEO_EXT)
        if footage_name and (r.parent in dirs or _is_clip_folder(r.parent)):
            raise InputError(f"{shown(p)} is in a clip folder under a footage name: it "
                             "would be read as footage", field=field)
        if r in seen:
            raise InputError(f"{shown(p)} is also {seen[r]}: one output would be lost",
                             field=field)
        seen[r] = field


def finite_or_error(values, what: str, field: str | None = None,
                    file: str | Path | None = None) -> None:
    """An InputError unless every value is finite."""
    a = np.asarray(values, dtype=float)
    if a.size and not np.isfinite(a).all():
        raise InputError(f"{what} is not finite: the inputs are outside what the model "
                         "can compute", file, field)


def check_drop_outputs(out: str | Path, manifests: Iterable[str | Path]) -> None:
    """annulus-drop's --out must not be (or be inside) one of the manifests' clip folders,
    and none of its outputs may be a manifest."""
    from annulus.footage.manifest import read_manifest

    r = safe_resolve(out, "--out")
    for mf in manifests:
        mr = safe_resolve(mf)
        if r == mr or mr in r.parents:
            raise InputError(f"{shown(out)} is the manifest {shown(mf)} or under it",
                             field="--out")
        # every output is named *.csv, *.json, *.md, *.png, *.rrd or under tracks/, .cache/:
        # a manifest in the output folder is safe only as a *.toml outside those
        if r in mr.parents and (mr.suffix.lower() != ".toml" or any(
                q in (r / "tracks", r / ".cache") or q.parent == r / ".cache"
                for q in mr.parents)):
            raise InputError(f"the manifest {shown(mf)} is in the output folder under a name "
                             "an output may take", field="--out")
        m = read_manifest(mf, check_clips=False)
        for rel, folder in m.clip_dirs().items():
            f = safe_resolve(folder)
            if r == f or f in r.parents:
                raise InputError(f"{shown(out)} is inside the clip folder {rel!r} of "
                                 f"{shown(mf)}: outputs would be mixed with footage",
                                 field="--out")
