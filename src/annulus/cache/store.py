"""Content-keyed stage cache: DIR/.cache/<stage>/<key>.json.

A key is the SHA-256 of everything a stage's result depends on, written as canonical JSON:

- the stage's inputs by content: a clip's frame files and sidecar (`clip_digest`), the
  previous stage's result or the manifest's fields (never a path or a time stamp, so a copied
  or moved drop still hits);
- the code: ``annulus.__version__`` and a digest of the source files of the packages the stage
  runs (`code_digest`), so an edit to the tracker invalidates tracking but not the fit;
- the parameters (worker count where it changes the chunking, fit options).

Clip content is hashed, not proxied by size and time stamps: a full drop is about 1.3 GB and
SHA-256 reads it in a few seconds, against a minute or more of tracking. To make an unchanged
re-run cost nothing, the digest is remembered per clip folder together with every file's
(name, size, mtime_ns) in DIR/.cache/digests/; while those all match it is reused without
reading the files (files modified within 2 s of the remembered hashing are always re-read).

Entries are written atomically (`annulus.footage.atomic`), so an interrupted run leaves
either a whole entry or none; an entry that cannot be read back is ignored and recomputed.
Entries are JSON only (`annulus.cache.codec`: no pickle). Nothing is ever evicted: delete
the folder to reclaim the space.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from functools import cache
from pathlib import Path
from typing import Any

import annulus
from annulus.cache import codec
from annulus.errors import InputError
from annulus.footage.atomic import write_text
from annulus.footage.safe_io import read_input, shown

FORMAT = 1
RACY_S = 2.0
SRC = Path(annulus.__file__).resolve().parent


def key_of(material: Any) -> str:
    """SHA-256 (hex) of material's canonical JSON (via the codec, keys sorted)."""
    text = json.dumps(codec.encode(material), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@cache
def code_digest(parts: tuple[str, ...]) -> str:
    """SHA-256 over the source of the named subpackages/modules of annulus (``"track"``,
    ``"errors.py"``), .py and package-data .toml files, by relative path and content."""
    h = hashlib.sha256(annulus.__version__.encode())
    files: list[Path] = []
    for part in sorted(set(parts)):
        p = SRC / part
        if p.is_dir():
            files += [f for f in p.rglob("*") if f.suffix in (".py", ".toml") and f.is_file()]
        elif p.is_file():
            files.append(p)
    for f in sorted(files):
        h.update(str(f.relative_to(SRC)).encode() + b"\0")
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def _files(folder: Path) -> list[Path]:
    """The footage in a clip folder: frames, videos and the sidecar (what the tracker reads;
    not notes or a stray huge file beside them), regular files only."""
    from annulus.footage.frames import FRAME_RE, VIDEO_EXT

    def footage(p: Path) -> bool:
        return (p.name == "camera.toml" or FRAME_RE.match(p.name) is not None
                or p.suffix.lower() in VIDEO_EXT)

    return sorted((p for p in folder.iterdir() if not p.name.startswith(".") and footage(p)
                   and p.is_file()), key=lambda p: p.name)


def _hash_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def clip_digest(folder: str | Path, memo_dir: Path | None = None) -> str:
    """SHA-256 of a clip folder's content: its footage (`_files`: the frames, videos, the
    sidecar camera.toml; regular files not starting with '.'), by name and content. With memo_dir, the result is
    remembered against the files' (name, size, mtime_ns) and reused while those match."""
    folder = Path(folder)
    files = _files(folder)
    stats = [[f.name, st.st_size, st.st_mtime_ns] for f in files for st in [f.stat()]]
    memo = None
    if memo_dir is not None:
        # os.fsencode: a folder or file name need not be UTF-8
        memo = memo_dir / (hashlib.sha256(os.fsencode(folder.resolve())).hexdigest() + ".json")
        try:
            m = json.loads(read_input(memo, 64 << 20, "cache memo"))  # never a FIFO
            newest = max((s[2] for s in stats), default=0)
            if (m.get("format") == FORMAT and m.get("files") == stats
                    and newest < m["hashed_at_ns"] - RACY_S * 1e9):
                return m["digest"]
        except (OSError, ValueError, KeyError, TypeError, RecursionError, InputError):
            pass
    started = time.time_ns()
    h = hashlib.sha256()
    for f in files:
        h.update(os.fsencode(f.name) + f"\0{_hash_file(f)}\n".encode())
    digest = h.hexdigest()
    if memo is not None and (memo.is_file() or not os.path.lexists(memo)):  # not a FIFO
        try:
            write_text(memo, json.dumps({"format": FORMAT, "folder": shown(folder.resolve()),
                                         "digest": digest, "hashed_at_ns": started,
                                         "files": stats}) + "\n")
        except OSError:
            pass
    return digest


class StageCache:
    """get/put of stage results by key under a folder (None: a cache that never hits)."""

    def __init__(self, folder: str | Path | None, log=None):
        self.folder = Path(folder) if folder is not None else None
        self.log = log if log is not None else (lambda msg: print(msg, file=sys.stderr))
        self.hits: list[tuple[str, str]] = []
        self.misses: list[tuple[str, str]] = []

    @property
    def enabled(self) -> bool:
        return self.folder is not None

    @property
    def memo_dir(self) -> Path | None:
        return None if self.folder is None else self.folder / "digests"

    def _path(self, stage: str, key: str) -> Path:
        assert self.folder is not None
        return self.folder / stage / f"{key}.json"

    def get(self, stage: str, key: str) -> Any | None:
        """The stored result, or None (missing, unreadable, or from other code)."""
        if self.folder is None:
            return None
        p = self._path(stage, key)
        if not p.is_file():
            self.misses.append((stage, key))
            return None
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
            if doc.get("format") != FORMAT or doc.get("key") != key:
                raise ValueError("format or key mismatch")
            value = codec.decode(doc["value"])
        except (OSError, ValueError, KeyError, TypeError, AttributeError, ImportError,
                RecursionError) as e:
            self.log(f"annulus-drop: cache entry {p} not usable ({e}); recomputing")
            self.misses.append((stage, key))
            return None
        self.hits.append((stage, key))
        return value

    def put(self, stage: str, key: str, value: Any, about: dict | None = None) -> None:
        """Store a result atomically; a result the codec cannot carry is not cached."""
        if self.folder is None:
            return
        try:
            doc = {"format": FORMAT, "stage": stage, "key": key,
                   "annulus_version": annulus.__version__, "about": about or {},
                   "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                   "pid": os.getpid(), "value": codec.encode(value)}
            text = json.dumps(doc, separators=(",", ":")) + "\n"
        except (TypeError, ValueError) as e:
            self.log(f"annulus-drop: {stage} result not cached ({e})")
            return
        write_text(self._path(stage, key), text)
