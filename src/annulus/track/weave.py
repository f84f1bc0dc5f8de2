"""Gate weave: the picture (not the margin) shifts by up to 1.5 px and turns by up to 0.1 deg,
smoothly from frame to frame. Over a 0.1-s window such a shift moves the base centre's image
by tenths of a pixel and tilts the measured flight path by tenths of a degree, so it is
measured and taken out.

The background (floor and net for the top cameras, the wall for the side ones) is fixed in the
building, so each frame is registered against the clip's first frame by phase correlation of
background patches clear of the model and the release lamp; a translation and a small turn
about the principal point are fitted to the patch shifts. Measured positions are then carried
back to the first frame's picture (a constant offset of at most the first frame's weave
remains, far below what matters for the camera's pose).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

PATCH = 96


def reference(image: np.ndarray, picture_columns: tuple[int, int],
              principal_point: tuple[float, float]) -> dict:
    """Background patches of the reference frame on a 3 x 3 grid over the picture."""
    h, w = image.shape
    x0, x1 = picture_columns[0] + 8, min(picture_columns[1], w) - PATCH - 8
    xs = np.linspace(x0, x1, 3).astype(int)
    ys = np.linspace(8, h - PATCH - 8, 3).astype(int)
    pats = {(int(x), int(y)): np.ascontiguousarray(image[y:y + PATCH, x:x + PATCH],
                                                   dtype=np.float32)
            for y in ys for x in xs}
    return {"patches": pats, "window": cv2.createHanningWindow((PATCH, PATCH), cv2.CV_32F),
            "pp": (float(principal_point[0]), float(principal_point[1]))}


def _clear(x0: int, y0: int, avoid) -> bool:
    for u0, u1, v0, v1 in avoid:
        if x0 < u1 and x0 + PATCH > u0 and y0 < v1 and y0 + PATCH > v0:
            return False
    return True


def register(image: np.ndarray, ref: dict, avoid) -> tuple[float, float, float] | None:
    """(dx, dy, turn_deg) of this frame's picture against the reference, or None when no
    background patch could be matched. `avoid`: a box (u0, u1, v0, v1) or a list of boxes
    to keep clear of (the model, the lamp)."""
    if avoid and not isinstance(avoid[0], (tuple, list)):
        avoid = [avoid]
    cx, cy = ref["pp"]
    pts, shifts = [], []
    for (x0, y0), rp in ref["patches"].items():
        if not _clear(x0, y0, avoid or []):
            continue
        cur = np.ascontiguousarray(image[y0:y0 + PATCH, x0:x0 + PATCH], dtype=np.float32)
        if rp.std() < 2.0 or cur.std() < 2.0:  # nothing to lock on to
            continue
        (dx, dy), resp = cv2.phaseCorrelate(rp, cur, ref["window"])
        if resp < 0.2 or abs(dx) > 6 or abs(dy) > 6:
            continue
        pts.append((x0 + PATCH / 2 - cx, y0 + PATCH / 2 - cy))
        shifts.append((dx, dy))
    n = len(pts)
    if n == 0:
        return None
    P, S = np.array(pts), np.array(shifts)
    if n < 3:
        t = S.mean(axis=0)
        return float(t[0]), float(t[1]), 0.0
    # dx = tx - θ y, dy = ty + θ x: a small turn about the principal point
    A = np.zeros((2 * n, 3))
    A[0::2, 0], A[1::2, 1] = 1.0, 1.0
    A[0::2, 2], A[1::2, 2] = -P[:, 1], P[:, 0]
    sol, *_ = np.linalg.lstsq(A, S.reshape(-1), rcond=None)
    return float(sol[0]), float(sol[1]), float(math.degrees(sol[2]))


def unweave(u: float, v: float, shift: tuple[float, float, float],
            principal_point: tuple[float, float]) -> tuple[float, float]:
    """Position in the reference picture of a point seen at (u, v) in the weaved frame."""
    dx, dy, deg = shift
    cx, cy = principal_point
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    x, y = u - cx - dx, v - cy - dy
    return cx + c * x + s * y, cy - s * x + c * y
