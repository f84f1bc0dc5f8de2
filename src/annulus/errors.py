"""The one error type for bad input: it names the file and the field, and the CLIs turn it
into a one-line message and exit code 2."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np


class InputError(Exception):
    """Bad input, reported as ``file: field: what is wrong``."""

    exit_code = 2

    def __init__(self, message: str, file: str | Path | None = None, field: str | None = None):
        self.file = str(file) if file is not None else None
        self.field = field
        self.reason = message
        parts = [p for p in (self.file, field, message) if p]
        super().__init__(": ".join(parts))


# what numerical code raises when its inputs are beyond what it can compute
ARITHMETIC_ERRORS = (ArithmeticError, FloatingPointError, ValueError, np.linalg.LinAlgError)


@contextlib.contextmanager
def computing(what: str, field: str | None = None, file: str | Path | None = None
              ) -> Iterator[None]:
    """Numerical work on the user's numbers: an arithmetic failure (division by zero,
    overflow, a solver's ValueError) becomes an InputError saying what could not be
    computed; numpy's floating-point warnings are not printed (a non-finite result is
    caught by `annulus.footage.safe_io.finite_or_error`)."""
    try:
        with np.errstate(all="ignore"):
            yield
    except InputError:
        raise
    except ARITHMETIC_ERRORS as e:
        why = str(e).splitlines()[0][:120] if str(e) else type(e).__name__
        raise InputError(f"{what} cannot be computed for these inputs ({why})",
                         file, field) from None
