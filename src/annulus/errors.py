"""The one error type for bad input: it names the file and the field, and the CLIs turn it
into a one-line message and exit code 2."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad input, reported as ``file: field: what is wrong``."""

    exit_code = 2

    def __init__(self, message: str, file: str | Path | None = None, field: str | None = None):
        self.file = str(file) if file is not None else None
        self.field = field
        self.reason = message
        parts = [p for p in (self.file, field, message) if p]
        super().__init__(": ".join(parts))
