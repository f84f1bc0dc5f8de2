"""Gate weave from background patches (the top cameras' floor and net): each frame is
registered against the clip's first frame on 96-px patches clear of the model and the release
lamp, and a translation and a small turn about the principal point are fitted to the patch
shifts. A patch's shift is found by phase correlation, or, given the previous frame's weave
(the gate moves hundredths of a pixel a frame), refined from it by Gauss-Newton with a gain
and an offset (`_lk_patch`): a third of the CPU, and on drop 16's renders about 0.006 px RMS
per axis against the correlation's 0.025-0.05.
"""

from __future__ import annotations

import math

import cv2
import numba as nb
import numpy as np

from annulus.track.top.locate import reduce_picture

PATCH = 96
MIN_STD = 2.0   # DN: a patch flatter than this has nothing to lock on to
LK_MARGIN = 6   # px: the warm start's comparison leaves this much of each patch's border
LK_EVERY = 4    # ... and one pixel in LK_EVERY of it, on a sheared lattice that has pixels in
                # every row and column (a thin mesh line along a row is not skipped)
LK_STEP = 1.0   # px: a warm start that moves a patch further than this falls back to the search
LK_AGREE = 0.3  # px: ... and a frame whose patches leave the fitted weave by more is searched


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
    return {"patches": pats, "gradients": {k: _gradient(p) for k, p in pats.items()}, "window": cv2.createHanningWindow((PATCH, PATCH), cv2.CV_32F),
            "pp": (float(principal_point[0]), float(principal_point[1])),
            "columns": (int(picture_columns[0]), int(picture_columns[1]))}


def _clear(x0: int, y0: int, avoid) -> bool:
    for u0, u1, v0, v1 in avoid:
        if x0 < u1 and x0 + PATCH > u0 and y0 < v1 and y0 + PATCH > v0:
            return False
    return True


def _gradient(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(d/dx, d/dy, S) of a reference patch: central differences, and S the 4 x 4 sums over
    the patch's inner part (border LK_MARGIN) of the outer products of (d/dx, d/dy, value, 1),
    from which `_lk_patch` builds its normal equations without a pass over the pixels
    (over `_lattice`'s pixels)."""
    gy, gx = np.gradient(p.astype(np.float64))
    sel = _lattice(p.shape[0], LK_MARGIN, LK_EVERY)
    B = np.stack([gx[sel], gy[sel], p[sel].astype(np.float64), np.ones(int(sel.sum()))])
    # (float32: the reference travels to every reader task with the job)
    return gx.astype(np.float32), gy.astype(np.float32), B @ B.T


def _lattice(P: int, m: int, k: int) -> np.ndarray:
    """Mask of the pixels (i, j) of a P x P patch's inner part (border m) with
    i + (k - 1) j = 0 mod k: one in k, in every row and every column (`_lk_patch`'s)."""
    j, i = np.mgrid[0:P, 0:P]
    sel = (i + (k - 1) * j) % k == 0
    sel[:m], sel[P - m:], sel[:, :m], sel[:, P - m:] = False, False, False, False
    return sel


@nb.njit(cache=True, nogil=True)
def _lk_patch(img, x0, y0, R, gx, gy, S, dx, dy, m, k, iters):
    """Gauss-Newton refinement of one patch's shift from (dx, dy): the frame at
    (x0 + i + dx, y0 + j + dy) (bilinear: one set of weights, a patch only translates) against
    gain * R[j, i] + offset over `_lattice(P, m, k)`. The Jacobian is the
    reference's (gain * gradient, -R, -1), so the normal matrix comes from S and each step
    is one pass over the pixels. Returns (dx, dy, sigma_px, last step px); sigma NaN when
    the patch leaves the frame or has too little texture to fix both directions."""
    P = R.shape[0]
    H, W = img.shape
    a, b = 1.0, 0.0
    sig, step = np.nan, np.nan
    A = np.empty((4, 4))
    sc = np.empty(4)
    v = np.empty(4)
    n = S[3, 3]   # the number of pixels compared
    for _ in range(iters):
        ix, iy = int(np.floor(dx)), int(np.floor(dy))
        fx, fy = dx - ix, dy - iy
        if (x0 + m + ix < 0 or y0 + m + iy < 0 or x0 + P - m + ix + 1 >= W
                or y0 + P - m + iy + 1 >= H):
            return dx, dy, np.nan, np.nan
        w00, w01 = (1 - fx) * (1 - fy), fx * (1 - fy)
        w10, w11 = (1 - fx) * fy, fx * fy
        s0 = s1 = s2 = s3 = ss = 0.0
        for j in range(m, P - m):
            yy = y0 + j + iy
            for i in range(m + (-(k - 1) * j - m) % k, P - m, k):
                xx = x0 + i + ix
                c = (w00 * img[yy, xx] + w01 * img[yy, xx + 1] + w10 * img[yy + 1, xx]
                     + w11 * img[yy + 1, xx + 1])
                rr = R[j, i]
                r = c - a * rr - b
                s0 += gx[j, i] * r
                s1 += gy[j, i] * r
                s2 += rr * r
                s3 += r
                ss += r * r
        # J = (a gx, a gy, -R, -1): A = D S D, J^T r = D (s0, s1, s2, s3), D = diag(a, a, -1, -1)
        sc[0], sc[1], sc[2], sc[3] = a, a, -1.0, -1.0
        for p in range(4):
            v[p] = -sc[p] * (s0 if p == 0 else s1 if p == 1 else s2 if p == 2 else s3)
            for q in range(4):
                A[p, q] = sc[p] * sc[q] * S[p, q]
        if not np.linalg.det(A) > 0:
            return dx, dy, np.nan, np.nan
        Ai = np.linalg.inv(A)
        d = Ai @ v
        dx += d[0]
        dy += d[1]
        a += d[2]
        b += d[3]
        step = np.hypot(d[0], d[1])
        s2r = ss / max(n - 4.0, 1.0)   # (the residual before this step: an upper bound)
        sig = np.sqrt(max(Ai[0, 0], Ai[1, 1]) * s2r)
        if step < 5e-3:
            break
    if not (0.7 < a < 1.4):
        return dx, dy, np.nan, step
    return dx, dy, sig, step


def _search(cur_view: np.ndarray, rp: np.ndarray, ref: dict):
    """(dx, dy) of one patch by phase correlation, or None: the full search."""
    if cur_view.dtype == np.float32 and cv2.meanStdDev(cur_view)[1][0, 0] < MIN_STD:
        return None   # (the cheap test on the frame's own view, before the copy)
    cur = np.ascontiguousarray(cur_view, dtype=np.float32)
    if cur_view.dtype != np.float32 and cur.std() < MIN_STD:
        return None
    (dx, dy), resp = cv2.phaseCorrelate(rp, cur, ref["window"])
    if resp < 0.2 or abs(dx) > 6 or abs(dy) > 6:
        return None
    return dx, dy


def register(image: np.ndarray, ref: dict, avoid, guess=None
             ) -> tuple[float, float, float] | None:
    """(dx, dy, turn_deg) of this frame's picture against the reference, or None when no
    background patch could be matched. `avoid`: a list of boxes (u0, u1, v0, v1)
    to keep clear of (the model, the lamp).

    `guess`: the previous frame's (dx, dy, turn_deg). The weave moves smoothly (hundredths of
    a pixel a frame), so each patch's shift is then refined from the guess's by Gauss-Newton
    (`_lk_patch`, a few hundred microseconds for all patches) instead of searched by phase
    correlation; a patch whose refinement fails (too little texture, off the frame, moved
    more than LK_STEP from the guess) is searched as without a guess, and so is the whole
    frame when a refined patch's shift leaves the fitted weave by more than LK_AGREE (a stale
    guess)."""
    cx, cy = ref["pp"]
    grads = ref.get("gradients") if guess is not None else None
    if grads is not None:
        img = image if image.dtype in (np.float32, np.float64) else image.astype(np.float32)
        gdx, gdy, gth = guess[0], guess[1], math.radians(guess[2])
    pts, shifts, warm = [], [], []
    for (x0, y0), rp in ref["patches"].items():
        if not _clear(x0, y0, avoid or []):
            continue
        px, py = x0 + PATCH / 2 - cx, y0 + PATCH / 2 - cy
        found = None
        if grads is not None:
            ex, ey = gdx - gth * py, gdy + gth * px
            gx, gy, S = grads[(x0, y0)]
            dx, dy, sig, step = _lk_patch(img, x0, y0, rp, gx, gy, S, ex, ey, LK_MARGIN,
                                          LK_EVERY, 3)
            if sig < 0.05 and step < 0.02 and math.hypot(dx - ex, dy - ey) < LK_STEP:
                found = (dx, dy)
        warm.append(found is not None)
        if found is None:
            found = _search(image[y0:y0 + PATCH, x0:x0 + PATCH], rp, ref)
        if found is None:
            warm.pop()
            continue
        pts.append((px, py))
        shifts.append(found)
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
    off = np.hypot(*(A @ sol - S.reshape(-1)).reshape(-1, 2).T)
    if grads is not None and off[np.array(warm)].max(initial=0.0) > LK_AGREE:
        # the patches disagree: a stale guess let some settle in a wrong dip; search them all
        return register(image, ref, avoid, None)
    return float(sol[0]), float(sol[1]), float(math.degrees(sol[2]))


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
