"""Order statistics for the per-frame readers: `median` for large arrays (a frame's
pixels), `small_median` for the short ones a frame has many of (sectors, rows)."""

from __future__ import annotations

import numba as nb
import numpy as np


def median(x: np.ndarray) -> float:
    """The median of the finite values x (any shape, taken whole), as np.median gives it:
    by one selection of the middle element (and the largest below it for an even count).
    np.median selects two middles and the maximum at once, several times slower on the
    40 000 pixels of a side frame's weave (its stage in `benchmarks/track_speed.py
    --stages`: 1.28 -> 0.75 ms a frame of the demo's side154)."""
    a = np.ravel(x)
    n = a.size
    if n == 0:
        return float("nan")
    h = n // 2
    p = np.partition(a, h)
    return float(p[h]) if n % 2 else 0.5 * (float(p[h]) + float(p[:h].max()))


@nb.njit(cache=True)
def small_median(x):
    """np.median of a 1-D array, compiled: no per-call overhead on a few hundred values
    (numba's own selection is slower than numpy's on tens of thousands: `median`)."""
    return np.median(x)
