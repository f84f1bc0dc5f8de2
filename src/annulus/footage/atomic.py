"""Atomic output: write to a temporary file beside the target, then rename over it, so an
interrupted run never leaves a half-written result. The file gets the mode a plain open()
would give it (0666 less the umask: 0644 under umask 022), not mkstemp's private 0600."""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` atomically: the old file (if any) stays whole until the new
    one is complete. A target that exists but is not a regular file (/dev/null, a FIFO,
    /dev/stdout) is written directly, never replaced. An OSError (read-only folder, full
    disk, ...) leaves no temporary file behind and names `path`, not the temporary file."""
    path = Path(path)
    try:
        if path.exists() and not path.is_file():
            if path.is_dir():
                raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
            with open(path, "wb") as f:
                f.write(data)
            return path
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise _named(e, path) from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError):
            raise _named(e, path) from None
        raise
    return path


def _umask() -> int:
    """The process's umask, read without changing it where the OS says it (Linux's
    /proc/self/status; elsewhere set and restored at once)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _named(e: OSError, path: Path) -> OSError:
    """The same kind of OSError (errno, subclass), naming the target file."""
    if e.errno is None:
        return OSError(errno.EIO, f"cannot write ({e})", str(path))
    return OSError(e.errno, e.strerror or os.strerror(e.errno), str(path))


def write_text(path: str | Path, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))
