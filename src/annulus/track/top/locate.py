"""Find the model's base in a frame at any scale and give a coarse ellipse for it.

Pixel convention: (x, y) = (column, row), origin at the centre of pixel (0, 0), y down.

The white annulus (reflectance 0.85) is far brighter than the floor and net (0.15-0.35), so
it is the largest bright connected region of a 2x-reduced picture that encloses a hole (the
dark interior). Thresholds are tried from high to low between the background median and the
picture's (3x3 median-filtered) maximum, so a bright dust speck or the light does not decide
the level; a horizontal opening is tried when a vertical scratch joins the base to the picture
edge. A whole base gives
its ellipse from the moments of the filled region. A base cut by the picture edge is fitted
(algebraic ellipse fit) to its boundary points that lie on the region's convex hull and off
the picture edge, which keeps the outer arc and drops the chord and any inner-edge points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from annulus.track.top.ellipse import Ellipse

FACTOR = 2                      # reduction of the search image
MIN_DIAMETER_PX = 24.0          # smallest base looked for (WORLD: 30 px and up)
FRACTIONS = (0.5, 0.35, 0.22)   # threshold levels between background and maximum
INNER_RATIO = 4.0 / 7.0         # annulus inner / outer radius


@dataclass(frozen=True)
class Location:
    """Coarse position of the base. Falsy when status is "no_model".

    status: "ok" (whole outer ellipse in the picture), "partial" (cut by the picture edge)
    or "no_model". background_dn / white_dn: levels in 8-bit DN near the base.
    """

    status: str
    outer: Ellipse | None = None
    inner: Ellipse | None = None
    white_dn: float = math.nan
    background_dn: float = math.nan
    arc_fraction: float = 1.0

    def __bool__(self) -> bool:
        return self.status != "no_model"


def reduce_picture(image: np.ndarray, picture_columns=(24, 1024), dn_scale: float = 1.0):
    """The picture area reduced FACTOR x FACTOR (area mean), as 8-bit-scale uint8."""
    c0, c1 = picture_columns
    pic = image[:, c0:c1]
    h, w = pic.shape[:2]
    h2, w2 = h // FACTOR, w // FACTOR
    small = cv2.resize(pic[: h2 * FACTOR, : w2 * FACTOR], (w2, h2), interpolation=cv2.INTER_AREA)
    if small.dtype != np.uint8:
        small = np.clip(small.astype(np.float32) / dn_scale, 0, 255).astype(np.uint8)
    return small


NEW_DN = 50.0      # the white annulus stands >= 70 DN above the floor or a mesh line
NEW_MIN_PX = 30    # reduced pixels: a 30-px base's annulus covers about 120, a speck 12


def has_new_bright(small: np.ndarray, empty: np.ndarray) -> bool:
    """Whether the reduced picture has something bright the reduced picture without the
    model (`empty`, the same scan's background) has not: NEW_MIN_PX pixels NEW_DN brighter.
    Weave, flicker, grain, a scratch and the dark release lamp stay below it; a base of any
    size WORLD.md allows is well above it."""
    if small.shape != empty.shape:
        return True
    d = small.astype(np.int16) - empty.astype(np.int16)
    return int(np.count_nonzero(d > NEW_DN)) >= NEW_MIN_PX


def _to_full(x: float, y: float, c0: int, f: int = FACTOR, r0: int = 0):
    """Reduced-image pixel centre to full-image pixel coordinates."""
    return f * x + 0.5 * (f - 1) + c0, f * y + 0.5 * (f - 1) + r0


def _moments_ellipse(m: dict) -> tuple[float, float, float, float, float] | None:
    if m["m00"] <= 0:
        return None
    cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
    mu20, mu02, mu11 = m["mu20"] / m["m00"], m["mu02"] / m["m00"], m["mu11"] / m["m00"]
    tr, det = mu20 + mu02, mu20 * mu02 - mu11**2
    disc = math.sqrt(max(tr * tr / 4 - det, 0.0))
    l1, l2 = tr / 2 + disc, tr / 2 - disc
    if l2 <= 0:
        return None
    theta = 0.5 * math.degrees(math.atan2(2 * mu11, mu20 - mu02))
    return cx, cy, 2 * math.sqrt(l1), 2 * math.sqrt(l2), theta  # disc: var = r^2 / 4


def _hull_arc_points(contour: np.ndarray, shape) -> np.ndarray:
    """Contour points on the convex hull and off the image border (the outer arc)."""
    pts = contour.reshape(-1, 2).astype(float)
    h, w = shape
    off = (pts[:, 0] > 1.5) & (pts[:, 0] < w - 2.5) & (pts[:, 1] > 1.5) & (pts[:, 1] < h - 2.5)
    hull = cv2.convexHull(contour.reshape(-1, 1, 2)).reshape(-1, 2).astype(float)
    if len(hull) < 3:
        return pts[:0]
    dist = np.full(len(pts), np.inf)
    for i in range(len(hull)):
        p0, p1 = hull[i], hull[(i + 1) % len(hull)]
        seg = p1 - p0
        ln2 = float(seg @ seg)
        if ln2 == 0:
            continue
        tt = np.clip(((pts - p0) @ seg) / ln2, 0, 1)
        dist = np.minimum(dist, np.hypot(*(pts - (p0 + tt[:, None] * seg)).T))
    return pts[off & (dist < 1.5)]


def _arc_fraction(pts: np.ndarray, cx: float, cy: float) -> float:
    ang = np.arctan2(pts[:, 1] - cy, pts[:, 0] - cx)
    return np.unique(np.floor((ang + math.pi) / (2 * math.pi) * 36).astype(int)).size / 36.0


def _candidates(small: np.ndarray, T: float, opened: bool = False, factor: int = FACTOR):
    """Bright regions at threshold T: (area, contour, hole contours, touches_border).

    With `opened`, a 1x3 horizontal opening first removes thin vertical lines (a scratch);
    it is not the default because it also cuts the thin white bridges beside the fiducial
    bar of a small base.
    """
    mask = (small > T).astype(np.uint8)
    if opened:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((1, 3), np.uint8))
    contours, hier = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hier is None:
        return []
    hier = hier[0]
    h, w = small.shape
    amin = math.pi * (MIN_DIAMETER_PX / factor / 2) ** 2 * 0.5
    out = []
    for i, c in enumerate(contours):
        if hier[i][3] != -1:
            continue
        area = cv2.contourArea(c)
        if area < amin:
            continue
        holes = []
        j = hier[i][2]
        while j != -1:
            holes.append(contours[j])
            j = hier[j][0]
        x, y, bw, bh = cv2.boundingRect(c)
        touches = x <= 1 or y <= 1 or x + bw >= w - 1 or y + bh >= h - 1
        out.append((area, c, holes, touches))
    out.sort(key=lambda r: -r[0])
    return out


def _ring_ellipses(area, contour, holes):
    """(outer, inner) ellipses in reduced pixels if the region looks like the annulus."""
    if not holes:
        return None
    hole = max(holes, key=cv2.contourArea)
    ha = cv2.contourArea(hole)
    if not 0.06 * area < ha < 0.6 * area:
        return None
    eo = _moments_ellipse(cv2.moments(contour))
    ei = _moments_ellipse(cv2.moments(hole))
    if eo is None or ei is None:
        return None
    # polygon moments run through boundary pixel centres: the region is half a pixel larger
    eo = (eo[0], eo[1], eo[2] + 0.5, eo[3] + 0.5, eo[4])
    ei = (ei[0], ei[1], ei[2] - 0.5, ei[3] - 0.5, ei[4])
    fill = (area + 0.5 * cv2.arcLength(contour, True)) / (math.pi * eo[2] * eo[3])
    if not (0.8 < fill < 1.2 and eo[3] > 0.45 * eo[2]):
        return None
    if math.hypot(ei[0] - eo[0], ei[1] - eo[1]) > 0.3 * eo[2]:
        return None
    return eo, ei


def _ellipse_full(e, c0: int, f: int = FACTOR, r0: int = 0) -> Ellipse:
    x, y = _to_full(e[0], e[1], c0, f, r0)
    return Ellipse.normalized(x, y, f * e[2], f * e[3], e[4])


def locate(image: np.ndarray, picture_columns=(24, 1024), dn_scale: float = 1.0,
           small: np.ndarray | None = None) -> Location:
    """Coarse ellipse of the base in a frame, or status "no_model".

    Parameters
    ----------
    image : 2-D grey frame (uint8, uint16 or float).
    picture_columns : [first, end) columns of the picture; the film margin is ignored.
    dn_scale : divisor bringing values to the 8-bit scale (257 for 16-bit).
    small : the reduced picture, if the caller already has it (`reduce_picture`).

    Returns
    -------
    Location
    """
    c0 = int(picture_columns[0])
    if small is None:
        small = reduce_picture(image, picture_columns, dn_scale)
    _h, _w = small.shape
    bg = float(np.median(small[::4, ::4]))
    top = float(cv2.medianBlur(small, 3).max())
    if top - bg < 20:
        return Location("no_model")
    partial_cand = None
    for f in FRACTIONS:
        T = bg + f * (top - bg)
        for opened in (False, True):
            for area, c, holes, touches in _candidates(small, T, opened):
                ring = _ring_ellipses(area, c, holes)
                if ring is not None and not touches:
                    eo, ei = ring
                    return Location("ok", _ellipse_full(eo, c0), _ellipse_full(ei, c0),
                                    _median_in(small, c), bg)
                if (opened and touches and partial_cand is None
                        and area > 2 * math.pi * (MIN_DIAMETER_PX / FACTOR / 2) ** 2):
                    partial_cand = (area, c, holes, T)
        if partial_cand is not None:
            break
    if partial_cand is None:
        # a small base can lose its ring in the reduction (blur, bar, a scratch across the
        # hole): look again at full resolution around the largest compact bright blobs
        for area, c, holes, touches in _candidates(small, bg + 0.35 * (top - bg))[:3]:
            x, y, bw, bh = cv2.boundingRect(c)
            if touches or max(bw, bh) * FACTOR > 140:
                continue
            loc = _small_base(image, c0, dn_scale, x, y, bw, bh, bg, top)
            if loc is not None:
                return loc
        return Location("no_model")
    return _partial(small, partial_cand, c0, bg)


def _small_base(image, c0, dn_scale, x, y, bw, bh, bg, top) -> Location | None:
    """Ring search at full resolution in the region of a blob of the reduced picture."""
    m = 8
    X0, Y0 = max(c0 + FACTOR * x - m, c0), max(FACTOR * y - m, 0)
    X1 = min(c0 + FACTOR * (x + bw) + m, image.shape[1])
    Y1 = min(FACTOR * (y + bh) + m, image.shape[0])
    roi = image[Y0:Y1, X0:X1]
    if roi.dtype != np.uint8:
        roi = np.clip(roi.astype(np.float32) / dn_scale, 0, 255).astype(np.uint8)
    for f in FRACTIONS:
        for opened in (False, True):
            for area, c, holes, touches in _candidates(roi, bg + f * (top - bg), opened, 1):
                ring = _ring_ellipses(area, c, holes)
                if ring is not None and not touches:
                    eo, ei = ring
                    return Location("ok", _ellipse_full(eo, X0, 1, Y0),
                                    _ellipse_full(ei, X0, 1, Y0), _median_in(roi, c), bg)
    return None


def _median_in(small: np.ndarray, contour: np.ndarray) -> float:
    x, y, bw, bh = cv2.boundingRect(contour)
    m = np.zeros((bh, bw), np.uint8)
    cv2.drawContours(m, [contour - [x, y]], -1, 1, -1)
    vals = small[y:y + bh, x:x + bw][m > 0]
    return float(np.percentile(vals, 75)) if vals.size else math.nan


def _partial(small, cand, c0, bg) -> Location:
    area, c, holes, _T = cand
    pts = _hull_arc_points(c, small.shape)
    if len(pts) < 12:
        return Location("no_model")
    try:
        (ex, ey), (d1, d2), ang = cv2.fitEllipseDirect(pts.astype(np.float32))
    except cv2.error:
        return Location("no_model")
    if not (np.isfinite([ex, ey, d1, d2]).all() and min(d1, d2) > 0.45 * max(d1, d2) > 0):
        return Location("no_model")
    arc = _arc_fraction(pts, ex, ey)
    if arc < 0.2:
        return Location("no_model")
    outer = _ellipse_full((ex, ey, d1 / 2 + 0.5, d2 / 2 + 0.5, ang), c0)
    inner = None
    if holes:
        hole = max(holes, key=cv2.contourArea)
        ei = _moments_ellipse(cv2.moments(hole))
        if ei is not None and cv2.contourArea(hole) > 0.05 * area:
            inner = _ellipse_full((ei[0], ei[1], ei[2] - 0.5, ei[3] - 0.5, ei[4]), c0)
    return Location("partial", outer, inner, _median_in(small, c), bg, arc)
