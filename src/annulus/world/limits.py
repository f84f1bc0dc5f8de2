"""Physical bounds on the numbers a user gives (issue 17): far outside any drop of WORLD.md,
they only keep the arithmetic meaningful. The same bounds hold for a manifest, a drop
description and annulus-sim's options."""

from __future__ import annotations

import math

from annulus.errors import InputError

ROLL_RPS_MAX = 100.0       # |roll rate|, rev/s (the paper's drops: 0.6-2.7)
COEFF_MAX = 1.0e3          # |C_dyn|, |C_malpha|, |C_Lalpha| (the paper's: below 10)
CD_RANGE = (1.0e-3, 10.0)
EFFECT_FACTOR = 100.0      # an effect's parameter: within 100x its WORLD.md range


def bounded(value: float, lo: float, hi: float, field: str, file=None) -> float:
    """`value` if finite and within [lo, hi], else an InputError naming `field`."""
    if not math.isfinite(value):
        raise InputError(f"must be finite, got {value!r}", file, field)
    if not lo <= value <= hi:
        raise InputError(f"must be within [{lo:g}, {hi:g}], got {value!r}", file, field)
    return value
