"""Gate weave from the whole picture (the side cameras' lit wall, under 1 % contrast).

A side camera measures speed from the silhouette's image motion over a fraction of a second,
so a slow 1-px weave (WORLD.md: up to 1.5 px and 0.1 deg, smooth from frame to frame) is a
speed error of tenths of a percent. The lit wall's texture is weak (under 1 % contrast), too
weak for phase correlation of small patches, so each frame is registered to the clip's first
frame (before release, no model in view) as a whole: Gauss-Newton on 4x block-averaged,
lightly smoothed copies for a shift (dx, dy) and a turn about the principal point, leaving
out the model's region, bright spots (the release lamp), a scratch's columns and outlying
pixels (dust). A smooth brightness change (a quadratic in the picture, `SHADING`) is fitted
with it, so that only the wall's texture carries the shift: vignetting that stays with the
scan rather than the picture, or a scanner's uneven light, does not pull it (on such
footage the term takes the weave's error from 0.1-0.5 px to 0.05-0.2 px, and the station
speed's from up to 0.07 % to 0.04 %, the more the fainter the wall's texture; a wall with
none leaves nothing to register). The registration's error is about 0.05-0.1 px on the
renderer's walls.

Convention as the package's (`annulus.track.weave`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from annulus.geometry.lstsq import normal_lstsq
from annulus.track.order import median

DOWN = 4
SMOOTH_PX = 1.0
SHADING = True  # fit a quadratic brightness change with the shift
# done when a step moves the picture less than this (downsampled px; 0.02 px at full
# size): the robust weights alone move the solution by about 0.01 px from step to step
STEP_DONE = 5e-3


@dataclass(frozen=True)
class WallReference:
    """A downsampled, normalised picture without the model, and its gradients."""

    img: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    valid: np.ndarray
    u0: int                       # first picture column (full resolution)
    centre: tuple[float, float]   # principal point, downsampled coordinates
    basis: np.ndarray             # (9, h, w): the Jacobian's columns, `_basis`
    normal: np.ndarray            # (9, 9): their normal matrix over the valid pixels

    def __getstate__(self) -> dict:
        # the basis is made again where the reference arrives (a reader task's pickle would
        # carry 3.4 MB more)
        return {k: v for k, v in self.__dict__.items() if k not in ("basis", "normal")}

    def __setstate__(self, state: dict) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, v)
        basis = _basis(self.gx, self.gy, self.centre)
        object.__setattr__(self, "basis", basis)
        object.__setattr__(self, "normal", _normal(basis, self.valid))


def _down(pic: np.ndarray) -> np.ndarray:
    h, w = pic.shape
    d = cv2.resize(pic.astype(np.float32), (w // DOWN, h // DOWN), interpolation=cv2.INTER_AREA)
    return cv2.GaussianBlur(d, (0, 0), SMOOTH_PX).astype(np.float64)


def _to_down(u: float, v: float, u0: int) -> tuple[float, float]:
    return ((u - u0) - (DOWN - 1) / 2) / DOWN, (v - (DOWN - 1) / 2) / DOWN


def reference(img: np.ndarray, picture_columns: tuple[int, int],
              principal_point: tuple[float, float]) -> WallReference | None:
    """The registration reference from a frame without the model (bright spots left out)."""
    u0, u1 = picture_columns
    d = _down(img[:, u0:u1])
    med = median(d)
    if not 30.0 < med < 250.0:
        return None
    d = d / med
    valid = np.abs(d - 1.0) < 0.12
    valid = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    valid[:3], valid[-3:], valid[:, :3], valid[:, -3:] = False, False, False, False
    gy, gx = np.gradient(d)
    centre = _to_down(*principal_point, u0)
    basis = _basis(gx, gy, centre)
    return WallReference(d, gx, gy, valid, u0, centre, basis, _normal(basis, valid))


def _normal(basis: np.ndarray, valid: np.ndarray) -> np.ndarray:
    B = basis[:, valid]
    return B @ B.T


def _basis(gx: np.ndarray, gy: np.ndarray, centre: tuple[float, float]) -> np.ndarray:
    """The residual's derivatives by (dx, dy, turn) and the brightness terms (1, then the
    quadratic's five), each a picture: the same for every frame, so made once."""
    h, w = gx.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(float)
    cx, cy = centre
    jth = gx * (vv - cy) - gy * (uu - cx)
    xs, ys = (uu - cx) / w, (vv - cy) / w
    return np.stack([gx, gy, jth, np.ones_like(xs), xs, ys, xs * xs, xs * ys, ys * ys])


def _solve(basis: np.ndarray, normal: np.ndarray, valid: np.ndarray, use: np.ndarray,
           y: np.ndarray) -> np.ndarray:
    """Least squares of `y` on the basis over the pixels `use` (a part of `valid`, over
    which `normal` is the basis's normal matrix): that matrix less the few valid pixels
    left out (the model, dust), so that only those are gathered, not the whole picture."""
    B = basis[:, valid & ~use]
    rhs = basis.reshape(len(basis), -1) @ np.where(use, y, 0.0).ravel()
    try:
        return np.linalg.solve(normal - B @ B.T, rhs)
    except np.linalg.LinAlgError:
        return normal_lstsq(basis[:, use].T, y[use])


def register(img: np.ndarray, ref: WallReference,
             exclude=(), iters: int = 5, shading: bool = SHADING, guess=None
             ) -> tuple[float, float, float] | None:
    """(dx px, dy px, turn deg) of the frame's picture against the reference.

    `exclude`: boxes (u0, u1, v0, v1), full-resolution pixels, left out (the model);
    `guess`: where the search starts (the frame before's weave: it is smooth from frame to
    frame, so a warm start needs fewer steps)."""
    u1 = ref.u0 + ref.img.shape[1] * DOWN
    d = _down(img[:, ref.u0:u1])
    h, w = d.shape
    ok = ref.valid.copy()
    for box in exclude:
        a0, b0 = _to_down(box[0], box[2], ref.u0)
        a1, b1 = _to_down(box[1], box[3], ref.u0)
        ok[max(int(b0) - 2, 0):max(int(b1) + 3, 0), max(int(a0) - 2, 0):max(int(a1) + 3, 0)] = False
    med = median(d[ok]) if ok.any() else 0.0
    if not med > 0:
        return None
    d = d / med
    cx, cy = ref.centre
    basis = ref.basis if shading else ref.basis[:4]
    p = np.zeros(3)  # dx, dy (downsampled px), turn (rad)
    if guess is not None and all(math.isfinite(g) for g in guess):
        p[:] = guess[0] / DOWN, guess[1] / DOWN, -math.radians(guess[2])
    for it in range(iters):
        M = cv2.getRotationMatrix2D((cx, cy), math.degrees(p[2]), 1.0)
        M[0, 2] += p[0]
        M[1, 2] += p[1]
        warped = cv2.warpAffine(d, M, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_REFLECT)
        r = warped - ref.img
        if it == 0:
            # a scratch: a few columns whose residual stands out all the way down
            col = np.median(np.where(ok, r, 0.0), axis=0)
            s = 1.4826 * np.median(np.abs(col - np.median(col))) + 1e-9
            bad = np.convolve(np.abs(col - np.median(col)) > 4 * s, np.ones(3), "same") > 0
            ok &= ~bad[None, :]
        rs = r[ok]
        m = median(rs)
        s = 1.4826 * median(np.abs(rs - m)) + 1e-9
        use = ok & (np.abs(r - m) < 4 * s)
        if np.count_nonzero(use) < 100:
            return None
        sol = _solve(basis, ref.normal[:len(basis), :len(basis)], ref.valid, use, -r)
        p += sol[:3]
        if abs(sol[0]) + abs(sol[1]) < STEP_DONE:
            break
    # p[2] is the angle of cv2.getRotationMatrix2D: the package's turn is its negative
    return float(p[0] * DOWN), float(p[1] * DOWN), -math.degrees(p[2])
