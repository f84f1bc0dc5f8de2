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

from annulus.track.top.locate import reduce_picture

PATCH = 96
MIN_STD = 2.0   # DN: a patch flatter than this has nothing to lock on to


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
    # patches with nothing to lock on to are left out once, here
    pats = {k: p for k, p in pats.items() if p.std() >= MIN_STD}
    return {"patches": pats, "window": cv2.createHanningWindow((PATCH, PATCH), cv2.CV_32F),
            "pp": (float(principal_point[0]), float(principal_point[1])),
            "columns": (int(picture_columns[0]), int(picture_columns[1]))}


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
        view = image[y0:y0 + PATCH, x0:x0 + PATCH]
        if view.dtype == np.float32 and cv2.meanStdDev(view)[1][0, 0] < MIN_STD:
            continue   # (the cheap test on the frame's own view, before the copy)
        cur = np.ascontiguousarray(view, dtype=np.float32)
        if view.dtype != np.float32 and cur.std() < MIN_STD:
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


def with_background(ref: dict, image: np.ndarray, lamp_xy=None) -> dict:
    """The reference with `image` (a frame without the model) kept as the background the
    top cameras see behind the base: floor texture and the net's mesh lines (and reduced,
    as `locate` reduces frames, to tell an empty frame at a glance). The release lamp's spot
    (lit there, dark later) is filled from its surroundings."""
    bg = np.array(image, np.float32)
    if lamp_xy is not None and np.isfinite(lamp_xy).all():
        x, y = int(round(lamp_xy[0])), int(round(lamp_xy[1]))
        h, w = bg.shape
        u0, u1, v0, v1 = max(x - 8, 0), min(x + 9, w), max(y - 8, 0), min(y + 9, h)
        ring = bg[max(y - 14, 0):y + 15, max(x - 14, 0):x + 15]
        if u1 > u0 and v1 > v0 and ring.size:
            bg[v0:v1, u0:u1] = np.median(ring)
    return {**ref, "background": bg, "background_small": reduce_picture(bg, ref["columns"])}


def background_roi(ref: dict | None, shift, box) -> tuple[np.ndarray, int, int] | None:
    """(array, x0, y0): the reference's background over box (u0, u1, v0, v1) of this frame,
    carried through the frame's weave `shift` (bilinear); None without a background."""
    if ref is None or ref.get("background") is None or shift is None:
        return None
    bg = ref["background"]
    h, w = bg.shape
    x0, x1 = max(int(math.floor(box[0])), 0), min(int(math.ceil(box[1])) + 1, w)
    y0, y1 = max(int(math.floor(box[2])), 0), min(int(math.ceil(box[3])) + 1, h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    dx, dy, deg = shift
    cx, cy = ref["pp"]
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    # unweave (u, v) -> reference, for u = x0 + column, v = y0 + row
    ux, uy = x0 - cx - dx, y0 - cy - dy
    M = np.array([[c, s, c * ux + s * uy + cx], [-s, c, -s * ux + c * uy + cy]])
    roi = cv2.warpAffine(bg, M, (x1 - x0, y1 - y0),
                         flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_REPLICATE)
    return roi, x0, y0
