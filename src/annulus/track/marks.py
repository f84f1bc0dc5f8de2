"""Reading the marks in a frame: the timing box in the margin and the release lamp."""

from __future__ import annotations

import numpy as np


def box_level(image: np.ndarray, box: tuple[int, int, int, int]) -> float:
    """Mean level inside the timing box (x0, y0, x1, y1), shrunk by a pixel to stay clear of
    its edges."""
    x0, y0, x1, y1 = box
    h, w = image.shape
    x0, x1 = max(0, x0 + 1), min(w, x1 - 1) if x1 - x0 > 2 else min(w, x1)
    y0, y1 = max(0, y0 + 1), min(h, y1 - 1) if y1 - y0 > 2 else min(h, y1)
    if x1 <= x0 or y1 <= y0:
        return float("nan")
    return float(image[y0:y1, x0:x1].mean())


def _brightest_spot(image: np.ndarray, x0: int, x1: int, y0: int, y1: int
                    ) -> tuple[np.ndarray, float] | None:
    import cv2

    if x1 - x0 < 5 or y1 - y0 < 5:
        return None
    win = np.ascontiguousarray(image[y0:y1, x0:x1], dtype=np.float32)
    # a small spot against its surroundings: difference of Gaussians
    dog = cv2.GaussianBlur(win, (0, 0), 1.5) - cv2.GaussianBlur(win, (0, 0), 6.0)
    iy, ix = np.unravel_index(int(np.argmax(dog)), dog.shape)
    return np.array([x0 + ix, y0 + iy], float), float(dog[iy, ix])


def find_lamp(image: np.ndarray, guess_xy: np.ndarray, search_px: int = 25,
              picture: tuple[int, int] = (24, 1024), min_contrast: float = 15.0
              ) -> np.ndarray | None:
    """The release lamp's pixel in a lit frame: the strongest small bright spot within
    search_px of where the sidecar's pose puts it, else anywhere in the picture (a camera
    whose real pose is off its sidecar sees the lamp hundreds of pixels away)."""
    h, w = image.shape
    gx, gy = float(guess_xy[0]), float(guess_xy[1])
    if np.isfinite(gx) and np.isfinite(gy):
        near = _brightest_spot(image, int(max(picture[0], gx - search_px)),
                               int(min(picture[1], w, gx + search_px + 1)),
                               int(max(0, gy - search_px)), int(min(h, gy + search_px + 1)))
        if near is not None and near[1] >= min_contrast:
            return near[0]
    far = _brightest_spot(image, picture[0], min(picture[1], w), 0, h)
    if far is not None and far[1] >= min_contrast:
        return far[0]
    return None


def find_lamp_by_change(lit: np.ndarray, dark: np.ndarray, guess_xy: np.ndarray,
                        picture: tuple[int, int] = (24, 1024), min_contrast: float = 15.0
                        ) -> np.ndarray | None:
    """The release lamp as the small spot that goes dark between a frame before release
    (`lit`) and one after it (`dark`): the strongest spot of their difference, near the
    sidecar's guess first, else anywhere. Static bright features (net crossings, a lit
    patch of wall) cancel; None when the lamp is outside the picture."""
    diff = np.asarray(lit, np.float32) - np.asarray(dark, np.float32)
    return find_lamp(diff, guess_xy, picture=picture, min_contrast=min_contrast)


def lamp_level(image: np.ndarray, xy: np.ndarray | None, r: int = 3) -> float:
    """Lamp light: mean of a (2r+1)² window at xy minus the median of the ring around it."""
    if xy is None:
        return float("nan")
    h, w = image.shape
    x, y = int(round(xy[0])), int(round(xy[1]))
    R = 3 * r
    if not (R <= x < w - R and R <= y < h - R):
        return float("nan")
    win = image[y - R:y + R + 1, x - R:x + R + 1]
    core = win[R - r:R + r + 1, R - r:R + r + 1]
    mask = np.ones(win.shape, bool)
    mask[R - 2 * r:R + 2 * r + 1, R - 2 * r:R + 2 * r + 1] = False
    return float(core.mean() - np.median(win[mask]))
