"""Typed field access for TOML tables: every failure names the file and the dotted field."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from annulus.errors import InputError


def load_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's tables: a regular UTF-8 file of at most `MAX_TOML_BYTES`, parsed without
    letting the parser's recursion through (deeply nested arrays). Every failure is an
    InputError naming the file."""
    from annulus.footage.safe_io import MAX_TOML_BYTES, read_input, shown

    try:
        text = read_input(path, MAX_TOML_BYTES, "TOML file").decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", shown(path)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"not valid TOML ({e})", shown(path)) from None
    except RecursionError:
        raise InputError("not valid TOML (nested too deeply)", shown(path)) from None


class Table:
    """A TOML table with its file and dotted prefix, for field-naming errors."""

    def __init__(self, data: Any, file: str | Path | None, prefix: str = ""):
        if not isinstance(data, dict):
            raise InputError("expected a table", file, prefix or None)
        self.data = data
        self.file = file
        self.prefix = prefix

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, msg: str) -> InputError:
        return InputError(msg, self.file, self.name(key))

    def has(self, key: str) -> bool:
        return key in self.data

    def table(self, key: str, required: bool = True) -> Table | None:
        if key not in self.data:
            if required:
                raise self.error(key, "missing table")
            return None
        return Table(self.data[key], self.file, self.name(key)) if isinstance(
            self.data[key], dict) else self._bad(key, "expected a table")

    def _bad(self, key: str, msg: str):
        raise self.error(key, msg)

    def _get(self, key: str, default: Any, required: bool) -> Any:
        if key not in self.data:
            if required and default is None:
                raise self.error(key, "missing field")
            return default
        return self.data[key]

    def number(self, key: str, default: float | None = None, *, lo: float | None = None,
               hi: float | None = None, positive: bool = False) -> float:
        v = self._get(key, default, True)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(key, f"expected a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.error(key, f"must be finite, got {v!r}")
        if positive and v <= 0:
            raise self.error(key, f"must be > 0, got {v!r}")
        if lo is not None and v < lo:
            raise self.error(key, f"must be >= {lo}, got {v!r}")
        if hi is not None and v > hi:
            raise self.error(key, f"must be <= {hi}, got {v!r}")
        return v

    def integer(self, key: str, default: int | None = None, *, lo: int | None = None) -> int:
        v = self._get(key, default, True)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(key, f"expected an integer, got {type(v).__name__} {v!r}")
        if lo is not None and v < lo:
            raise self.error(key, f"must be >= {lo}, got {v!r}")
        return v

    def string(self, key: str, default: str | None = None, choices: tuple[str, ...] | None = None
               ) -> str:
        v = self._get(key, default, True)
        if not isinstance(v, str):
            raise self.error(key, f"expected a string, got {type(v).__name__} {v!r}")
        if choices is not None and v not in choices:
            raise self.error(key, f"unknown value {v!r} (expected one of {', '.join(choices)})")
        return v

    def vector(self, key: str, n: int, default: tuple[float, ...] | None = None, *,
               bound: float | None = None) -> tuple[float, ...]:
        """n finite numbers; each within +-bound when given."""
        v = self._get(key, default, True)
        if not isinstance(v, (list, tuple)) or len(v) != n:
            raise self.error(key, f"expected an array of {n} numbers, got {v!r}")
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise self.error(key, f"expected {n} finite numbers, got {v!r}")
            if bound is not None and abs(x) > bound:
                raise self.error(key, f"each number must be within +-{bound:g}, got {v!r}")
            out.append(float(x))
        return tuple(out)

    def strings(self, key: str, default: list[str] | None = None) -> tuple[str, ...]:
        v = self._get(key, default, True)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self.error(key, f"expected an array of strings, got {v!r}")
        return tuple(v)

    def unknown(self, allowed: set[str]) -> None:
        for k in self.data:
            if k not in allowed:
                raise self.error(k, "unknown field")
