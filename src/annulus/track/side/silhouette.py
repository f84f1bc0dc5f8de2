"""Side cameras: the model's dark silhouette against the lit wall, per frame, to the c.g.'s
position in B, and the speed at the camera's station.

Image stage (`measure_silhouette`, one frame): the wall's level is a smooth surface (a
quadratic fitted to 8 x 8 block means, dark blocks left out: vignetting is quadratic about the
principal point); pixels darker than halfway to the silhouette's level (1/6 of the wall's: the
reflectances are 0.10 and 0.60) form components, and the largest of at least `MIN_AREA_PX` is
the model (dust specks are smaller, a scratch is not dark enough). Around it the wall is
fitted again, as a plane on a ring of pixels, and each pixel's coverage is
(wall - level) / (wall - silhouette). The coverage's sum and first moments give the area and
centroid; the centroid is exact under lens and motion blur (both keep the mean), and is the
silhouette's centroid at mid-exposure for uniform motion. The edges are also measured as
edges (`silhouette_edges`): where the picture crosses halfway between the wall's level and
the silhouette's own (measured inside it), which for a symmetric blur is the outline's edge
whatever the blur's width or the edge's profile; the midpoint of the top and bottom edges
over the middle columns and of the left and right edges over the widest rows.

Geometry stage (`side_geometry`, the clip): the centroid of the model's silhouette is not the
image of its c.g., and under perspective the difference depends on where the body is in the
picture and how it is tilted. So the c.g. is placed in a vertical plane facing the camera
(through the drop line by default, or through a lateral position given by the top cameras),
and moved in that plane until the centroid of its projected outline (clipped to the picture
where the frame cuts it) equals the measured one (`annulus.geometry.silhouette`). The area
the model predicts at that depth against the measured area gives an independent depth. The
edges give a second placement (`place_cg_edges`, z_edge_ft): the outline only carries the
measured edge midpoints to the c.g. Footage unlike the reader's outline (+-0.02 in on every
dimension, other edge profiles, lens blur 0.6-1.2 px) moves neither by more than 0.02 % in
speed (benchmarks/side_accuracy.py).

Station stage (`station`): a quadratic fit of the c.g.'s height over the pass gives the
vertical speed at the pass's middle; the lateral drift across the line of sight adds its part.
The same fit on the edges' heights gives `edge_speed_fps`, a check.

Status: ok; partial (the silhouette touches the picture's edge); no_model (nothing found);
damaged (unreadable, or a black or white splice frame). Pixels: (u, v) = (column, row),
origin at the centre of pixel (0, 0).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

from annulus.geometry.camera import Camera
from annulus.geometry.silhouette import (
    around,
    body_frame,
    clip_rect,
    moments,
    outline_among,
)
from annulus.track.order import median
from annulus.track.weave import unweave
from annulus.world.registry import WORLD, Model

MIN_AREA_PX = 60            # dust specks are at most pi 4^2 ~ 50 px
BLOCK_PX = 8
PAD_PX = 8                  # ROI margin around the dark component
BLUR_REACH_PX = 6           # coverage can be non-zero this far outside the 50 % contour
SIL_RATIO = WORLD.side_silhouette_reflectance / WORLD.side_wall_reflectance
SIDE_COLUMNS = ["frame", "t_s", "status", "cu_px", "cv_px", "sig_cu_px", "sig_cv_px",
                "area_px", "wall_dn", "contrast_dn", "top_v_px", "bottom_v_px", "left_u_px",
                "right_u_px", "x_ft", "y_ft", "z_ft", "range_ft", "sig_z_ft", "sig_lat_ft",
                "depth_ft", "depth_area_ft", "cg_u_px", "cg_v_px", "edge_u_px", "edge_v_px",
                "edge_band_px", "z_edge_ft"]


# ---------------------------------------------------------------- image stage


def _terms(u: np.ndarray, v: np.ndarray, deg: int) -> np.ndarray:
    """The plane's (deg 1) or quadratic's (deg 2) terms at points (u, v): one row a term."""
    rows = [np.ones_like(u), u, v]
    if deg >= 2:
        rows += [u * u, u * v, v * v]
    return np.stack(rows)


def _robust_fit(T: np.ndarray, y: np.ndarray, use: np.ndarray | None = None,
                iters: int = 3, k: float = 3.0):
    """Least squares of y on the terms T (one row a term) over the points `use` (all by
    default), with k-sigma rejection; returns (coefficients, residual sigma). The kept
    points are weights, not a copy: the wall's fit has 12 000 of them a frame."""
    use = np.ones(len(y), bool) if use is None else use
    keep = use
    c, s = np.zeros(len(T)), math.inf
    for _ in range(iters):
        if keep.sum() < len(T) + 2:
            break
        Tw = T * keep
        try:
            c = np.linalg.solve(Tw @ T.T, Tw @ y)
        except np.linalg.LinAlgError:
            c = np.linalg.lstsq(T[:, keep].T, y[keep], rcond=None)[0]
        r = np.abs(y - c @ T)
        s = 1.4826 * median(r[keep]) + 1e-6
        new = (r < k * s) & use
        if np.array_equal(new, keep):
            break   # the next pass would give the same c and s
        keep = new
    return c, s


@dataclass(frozen=True)
class WallLevel:
    """Smooth wall level over the picture: a quadratic in (u, v) scaled by 1/size."""

    coef: np.ndarray
    scale: float

    def grid(self, ua: int, ub: int, va: int, vb: int) -> np.ndarray:
        """Level over rows va..vb-1 and columns ua..ub-1 of the picture (u relative to its
        first column), term by term on the row and column coordinates: a window's design
        matrix would cost more than the rest of the frame's reading."""
        c0, c1, c2, c3, c4, c5 = self.coef
        u = np.arange(ua, ub) * self.scale
        v = (np.arange(va, vb) * self.scale)[:, None]
        return (c0 + u * (c1 + c3 * u)) + v * ((c2 + c4 * u) + c5 * v)


def wall_level(pic: np.ndarray) -> tuple[WallLevel, np.ndarray, np.ndarray] | None:
    """The wall's level from 8 x 8 block means of the picture, dark blocks (the model, dark
    dust) and bright ones (the lamp) left out. Returns (level, block means, block level), or
    None for a black or white (splice) frame."""
    h, w = pic.shape
    hb, wb = h // BLOCK_PX, w // BLOCK_PX
    # block means (area interpolation by a whole factor is exactly that)
    blocks = cv2.resize(pic[:hb * BLOCK_PX, :wb * BLOCK_PX].astype(np.float32, copy=False),
                        (wb, hb), interpolation=cv2.INTER_AREA).astype(np.float64)
    med = median(blocks)
    if not 30.0 < med < 250.0:
        return None
    P, sc = _block_design(h, w)
    ok = np.abs(blocks - med) < 0.15 * med
    c, _ = _robust_fit(P, blocks.ravel(), ok.ravel())
    return WallLevel(c, sc), blocks, (c @ P).reshape(hb, wb)


@functools.lru_cache(maxsize=8)
def _block_design(h: int, w: int) -> tuple[np.ndarray, float]:
    """The level's quadratic's terms at every block centre of an h x w picture (row-major) and the
    coordinate scale: the same for every frame of a clip."""
    hb, wb = h // BLOCK_PX, w // BLOCK_PX
    vb, ub = np.mgrid[0:hb, 0:wb]
    ub = (ub + 0.5) * BLOCK_PX - 0.5
    vb = (vb + 0.5) * BLOCK_PX - 0.5
    sc = 1.0 / max(h, w)
    P = _terms(ub.ravel() * sc, vb.ravel() * sc, 2)
    P.setflags(write=False)
    return P, sc


@dataclass(frozen=True)
class Silhouette:
    """One frame's silhouette. Centroid and extremes in full-frame pixels."""

    status: str
    cu_px: float = math.nan
    cv_px: float = math.nan
    sig_cu_px: float = math.nan
    sig_cv_px: float = math.nan
    area_px: float = math.nan
    wall_dn: float = math.nan
    contrast_dn: float = math.nan
    top_v_px: float = math.nan
    bottom_v_px: float = math.nan
    left_u_px: float = math.nan
    right_u_px: float = math.nan
    edge_u_px: float = math.nan
    edge_v_px: float = math.nan
    edge_band_px: float = math.nan

    def columns(self) -> dict:
        return dict(self.__dict__)


def _candidates(pic: np.ndarray, lev: WallLevel, blocks: np.ndarray, bl: np.ndarray):
    """Full-resolution dark components inside windows around dark blocks, largest first."""
    h, w = pic.shape
    dark_b = (blocks < 0.85 * bl).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(dark_b, connectivity=8)
    out = []
    for j in range(1, n):
        x, y, ww, hh = (int(stats[j, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                                   cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
        xa, xb = max((x - 2) * BLOCK_PX, 0), min((x + ww + 2) * BLOCK_PX, w)
        ya, yb = max((y - 2) * BLOCK_PX, 0), min((y + hh + 2) * BLOCK_PX, h)
        win = pic[ya:yb, xa:xb]
        dark = (win < lev.grid(xa, xb, ya, yb) * (0.5 * (1.0 + SIL_RATIO))).astype(np.uint8)
        m, lab2, st2, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
        if m <= 1:
            continue
        i = 1 + int(np.argmax(st2[1:, cv2.CC_STAT_AREA]))
        out.append((int(st2[i, cv2.CC_STAT_AREA]), xa, ya, lab2 == i))
    return sorted(out, key=lambda c: -c[0])


def _first_crossing(c: np.ndarray) -> np.ndarray:
    """Per column of c (rising from about 0 to about 1 down the rows), the sub-pixel row of
    its first 0.5 crossing (linear between the two samples about it); nan where none."""
    above = c >= 0.5
    k = np.argmax(above, axis=0)
    cols = np.arange(c.shape[1])
    good = above[k, cols] & (k > 0)
    k1 = np.maximum(k - 1, 0)
    a, b = c[k1, cols], c[k, cols]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = k1 + (0.5 - a) / (b - a)
    return np.where(good & (b > a), x, np.nan)


def _robust_line(x: np.ndarray, y: np.ndarray, at: float) -> float:
    """A straight line through (x, y) (4-sigma rejection), evaluated at `at`."""
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(y) < 3:
        return math.nan
    keep = np.ones(len(y), bool)
    for _ in range(3):
        c = np.polyfit(x[keep] - at, y[keep], 1)
        r = y - np.polyval(c, x - at)
        s = 1.4826 * float(np.median(np.abs(r[keep]))) + 0.02
        new = np.abs(r) < 4 * s
        if (new == keep).all() or new.sum() < 3:
            break
        keep = new
    return float(c[1])


def silhouette_edges(roi: np.ndarray, w_roi: np.ndarray, body: np.ndarray,
                     near: np.ndarray, cu_roi: float, cv_roi: float
                     ) -> tuple[float, float, float]:
    """The silhouette's edges as edges: (u, v, band) in ROI pixels.

    Each edge is where the picture crosses halfway between the wall's level (the plane
    fitted around the model) and the silhouette's own level (measured inside it, as a
    fraction of the wall's): for a symmetric blur (lens, and the shutter's motion blur about
    mid-exposure) that crossing is the outline's edge, whatever the blur's size or the
    edge's profile. v: the midpoint of the trailing (top) and leading (bottom) edges, per
    column within `band` of the column cu_roi, as a straight line in u taken at cu_roi;
    u: the midpoint of the left and right edges over the widest rows, as a line in v taken
    at the row cv_roi."""
    nan3 = (math.nan,) * 3
    # the silhouette's level: the pixels deepest inside it (blur reaches about 6 px in)
    dist = cv2.distanceTransform(body, cv2.DIST_L2, 3)
    inner = dist >= min(float(BLUR_REACH_PX), 0.8 * float(dist.max()))
    if inner.sum() < 5:
        return nan3
    ratio = median(roi[inner] / w_roi[inner])
    if not 0.0 <= ratio < 0.6:
        return nan3
    c = np.where(near, (w_roi - roi) / (w_roi * (1.0 - ratio)), 0.0)
    cols = np.flatnonzero(body.any(0))
    band = 0.3 * (cols[-1] - cols[0] + 1)
    j = np.flatnonzero(np.abs(np.arange(c.shape[1]) - cu_roi) <= band)
    if len(j) < 3:
        return nan3
    top = _first_crossing(c[:, j])
    bottom = c.shape[0] - 1 - _first_crossing(c[::-1, j])
    v = _robust_line(j.astype(float), 0.5 * (top + bottom), cu_roi)
    width = body.sum(1)
    i = np.flatnonzero(width >= 0.85 * width.max())
    left = _first_crossing(c[i].T)
    right = c.shape[1] - 1 - _first_crossing(c[i, ::-1].T)
    u = _robust_line(i.astype(float), 0.5 * (left + right), cv_roi)
    return u, v, float(band)


def measure_silhouette(img: np.ndarray, picture_columns: tuple[int, int]) -> Silhouette:
    """Find and measure the model's silhouette in one side-camera frame (float DN)."""
    u0, u1 = picture_columns
    pic = img[:, u0:u1]
    h, wpic = pic.shape
    wl = wall_level(pic)
    if wl is None:
        return Silhouette("damaged")
    lev, blocks, bl = wl
    cands = _candidates(pic, lev, blocks, bl)
    if not cands or cands[0][0] < MIN_AREA_PX:
        return Silhouette("no_model")
    _, xw, yw, comp = cands[0]
    rows, cols = np.flatnonzero(comp.any(1)), np.flatnonzero(comp.any(0))
    x, y = xw + cols[0], yw + rows[0]
    w, hh = cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1
    xa, xb = max(x - PAD_PX, 0), min(x + w + PAD_PX, wpic)
    ya, yb = max(y - PAD_PX, 0), min(y + hh + PAD_PX, h)
    roi = pic[ya:yb, xa:xb].astype(np.float64)
    body = np.zeros(roi.shape, np.uint8)
    body[yw + rows[0] - ya:yw + rows[-1] + 1 - ya, xw + cols[0] - xa:xw + cols[-1] + 1 - xa] = \
        comp[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    k = 2 * BLUR_REACH_PX + 1
    near = cv2.dilate(body, np.ones((k, k), np.uint8)).astype(bool)
    ring = ~near
    if ring.sum() < 20:
        return Silhouette("no_model")
    u = np.arange(xa, xb, dtype=float)
    v = np.arange(ya, yb, dtype=float)
    wall = lev.grid(xa, xb, ya, yb)
    # the wall under the model: a plane through the ring, relative to the smooth level
    rel = roi / wall
    rr, cr = np.nonzero(ring)
    c, s = _robust_fit(_terms(u[cr], v[rr], 1), rel[rr, cr])
    w_roi = wall * ((c[0] + c[1] * u) + c[2] * v[:, None])
    sil = SIL_RATIO * float(w_roi[near].mean())
    contrast = w_roi - sil
    cov = np.where(near, np.clip((w_roi - roi) / contrast, -0.5, 1.5), 0.0)
    area = float(cov.sum())
    if area < MIN_AREA_PX / 2:
        return Silhouette("no_model")
    U = u + u0   # full-frame columns; the moments by row and column sums
    cu, cv = float(cov.sum(0) @ U) / area, float(cov.sum(1) @ v) / area
    # noise: the ring's scatter (in coverage units) over the pixels summed
    sc = s * float(np.mean(wall)) / float(contrast.mean())
    su = sc * math.sqrt(float(near.sum(0) @ (U - cu) ** 2)) / area
    sv = sc * math.sqrt(float(near.sum(1) @ (v - cv) ** 2)) / area
    cut = (ya == 0 and near[0].any()) or (yb == h and near[-1].any()) or \
        (xa == 0 and near[:, 0].any()) or (xb == wpic and near[:, -1].any())
    rows = np.flatnonzero(body.any(1))
    cols = np.flatnonzero(body.any(0))
    eu, ev, band = (math.nan,) * 3 if cut else silhouette_edges(roi, w_roi, body, near,
                                                                  cu - u0 - xa, cv - ya)
    return Silhouette("partial" if cut else "ok", cu, cv, su, sv, area,
                      float(np.mean(w_roi[near])), float(contrast.mean()),
                      float(ya + rows[0]), float(ya + rows[-1]), float(u0 + xa + cols[0]),
                      float(u0 + xa + cols[-1]), eu + u0 + xa, ev + ya, band)


# ---------------------------------------------------------------- geometry stage


def sight_normal(cam: Camera) -> np.ndarray:
    """Horizontal unit vector along the camera's line of sight."""
    n = cam.forward.copy()
    n[2] = 0.0
    return n / np.linalg.norm(n)


def _on_plane(cam: Camera, uv: np.ndarray, n: np.ndarray, p0: np.ndarray) -> np.ndarray:
    d = cam.rays(uv)
    s = float(n @ (p0 - cam.C)) / float(n @ d)
    return cam.C + s * d


def _model_centroid(shape, P, rect):
    poly = shape(P)
    if rect is not None:
        poly = clip_rect(poly, *rect)
    return moments(poly)


def outline_steps(cam: Camera, model: Model, xb: np.ndarray):
    """`outline` of the body along `xb` at c.g. P, for the steps of one frame's placement:
    after a first full hull, each is taken over the last one's vertices and their
    neighbours on the surface grid (`around`). The steps move the body by hundredths of a
    pixel, so the hull's vertices stay among those; a tenth of the points is projected."""
    last = [None]
    frame = body_frame(xb)

    def shape(P):
        among = None if last[0] is None else around(model, last[0])
        poly, last[0] = outline_among(cam, model, P, xb, among, frame)
        return poly
    return shape


PLACE_TOL_PX = 2e-4   # error a placement may leave: a fortieth of the centroid's noise (rows)


def _placed(step: float, last: float) -> bool:
    """Whether a placement's iteration is done after a step of `step` px (the one before:
    `last`): the steps shrink at least geometrically, at the rate r = step / last, so the
    error left is at most step r / (1 - r); tested when there is a rate to go by."""
    if step < 1e-4:
        return True
    if not math.isfinite(last):
        return False
    r = step / last
    return r < 1.0 and step * r < PLACE_TOL_PX * (1.0 - r)


def place_cg(cam: Camera, model: Model, cu: float, cv: float, p0: np.ndarray,
             xb: np.ndarray, rect: tuple[float, float, float, float] | None = None,
             iters: int = 8, shape=None) -> tuple[np.ndarray, float, np.ndarray] | None:
    """The c.g. position in the vertical plane through p0 facing the camera whose outline's
    centroid is (cu, cv). Returns (position ft, predicted area px, c.g. image point) or None.
    `rect` (u0, u1, v0, v1) clips the outline as the picture's edge clips the silhouette;
    `shape`: the outline at a c.g. (default `outline_steps`'s).

    The c.g.'s image is moved by the centroid's miss through the centroid's response to it,
    learnt from the steps (Broyden's update, from the identity): a whole outline's centroid
    moves almost as the c.g.'s image does, but one the picture's edge cuts moves by a part
    only, and the plain fixed-point step would take tens of steps there."""
    n = sight_normal(cam)
    shape = shape or outline_steps(cam, model, xb)
    target = np.array([cu, cv], float)
    g = target.copy()
    P = _on_plane(cam, g, n, p0)
    area, last, J, before = math.nan, math.inf, np.eye(2), None
    for _ in range(iters):
        area, mu, mv = _model_centroid(shape, P, rect)
        if not (area > 0 and math.isfinite(mu)):
            return None
        d = target - (mu, mv)
        if before is not None:
            s, d0 = before
            J += np.outer((d0 - d) - J @ s, s) / float(s @ s)
        try:
            s = np.linalg.solve(J, d)
        except np.linalg.LinAlgError:
            s, J = d, np.eye(2)
        g = g + s
        P = _on_plane(cam, g, n, p0)
        step = float(np.hypot(*s))
        if _placed(step, last):
            break
        last, before = step, (s, d)
    area, _, _ = _model_centroid(shape, P, rect)
    return P, area, g


def _spans(poly: np.ndarray, x: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Least and greatest other coordinate of a convex polygon along the lines where
    coordinate `axis` equals each x (inf, -inf where a line misses it)."""
    p, q = poly, np.roll(poly, -1, axis=0)
    a, b = p[:, axis], q[:, axis]
    pa, pb = p[:, 1 - axis], q[:, 1 - axis]
    d = np.where(b != a, b - a, 1.0)
    t = (x[:, None] - a[None, :]) / d[None, :]
    hit = (t >= 0) & (t <= 1) & (b != a)[None, :]
    y = pa[None, :] + t * (pb - pa)[None, :]
    return np.where(hit, y, np.inf).min(axis=1), np.where(hit, y, -np.inf).max(axis=1)


def outline_edges(poly: np.ndarray, u_b: float, band: float, v_c: float
                  ) -> tuple[float, float]:
    """What `silhouette_edges` measures, on an outline polygon: (u, v), the midpoint of the
    left and right edges over the widest rows taken at row v_c, and the midpoint of the top
    and bottom edges over the columns within `band` of u_b, taken at u_b."""
    if len(poly) < 3:
        return math.nan, math.nan
    xs = np.linspace(u_b - band, u_b + band, 25)
    lo, hi = _spans(poly, xs, 0)
    ok = np.isfinite(lo) & np.isfinite(hi)
    if ok.sum() < 3:
        return math.nan, math.nan
    v = float(np.polyval(np.polyfit(xs[ok] - u_b, 0.5 * (lo + hi)[ok], 1), 0.0))
    ys = np.linspace(poly[:, 1].min(), poly[:, 1].max(), 200)[1:-1]
    left, right = _spans(poly, ys, 1)
    w = right - left
    fin = np.isfinite(w)
    if fin.sum() < 3:
        return math.nan, math.nan
    sel = fin & (w >= 0.85 * w[fin].max())
    if sel.sum() < 3:
        return math.nan, math.nan
    u = float(np.polyval(np.polyfit(ys[sel] - v_c, 0.5 * (left + right)[sel], 1), 0.0))
    return u, v


def place_cg_edges(cam: Camera, model: Model, edge_uv: tuple[float, float],
                   at_uv: tuple[float, float], band: float, p0: np.ndarray, xb: np.ndarray,
                   start: np.ndarray, iters: int = 6, shape=None) -> np.ndarray | None:
    """The c.g. in the vertical plane through p0 facing the camera whose outline's edges
    (`outline_edges`, taken at column at_uv[0] and row at_uv[1]) are where the silhouette's
    were measured (`edge_uv`); the outline serves only to carry the edges to the c.g. From
    the c.g. `start` (the centroid's placement); `shape` as `place_cg`'s."""
    n = sight_normal(cam)
    shape = shape or outline_steps(cam, model, xb)
    P = np.asarray(start, float)
    g = cam.project(P)
    last = math.inf
    for _ in range(iters):
        pu, pv = outline_edges(shape(P), at_uv[0], band, at_uv[1])
        if not (math.isfinite(pu) and math.isfinite(pv)):
            return None
        d = np.array([edge_uv[0] - pu, edge_uv[1] - pv])
        g = g + d
        P = _on_plane(cam, g, n, p0)
        step = float(np.hypot(*d))
        if _placed(step, last):
            break
        last = step
    return P


def side_geometry(meas: pd.DataFrame, cam: Camera, model: Model, picture_columns,
                  lateral=None, axis=None) -> pd.DataFrame:
    """c.g. position in B per frame (x_ft, y_ft, z_ft, range_ft, sig_z_ft, sig_lat_ft,
    depth_ft, depth_area_ft, cg_u_px, cg_v_px) from the silhouette measurements.

    Parameters
    ----------
    meas : DataFrame
        Rows with status, t_s, cu_px, cv_px, sig_cu_px, sig_cv_px, area_px.
    lateral : callable t -> (x, y) ft, optional
        Where the c.g. is horizontally (from the top cameras); default the drop line.
    axis : callable t -> unit x_b in B, optional
        The body's axis; default straight down.
    """
    u0, u1 = picture_columns
    rect = (u0 - 0.5, u1 - 0.5, -0.5, cam.height - 0.5)
    drop = np.array([WORLD.release_point_ft[0], WORLD.release_point_ft[1], 0.0])
    cols = ("x_ft", "y_ft", "z_ft", "range_ft", "sig_z_ft", "sig_lat_ft", "depth_ft",
            "depth_area_ft", "cg_u_px", "cg_v_px", "z_edge_ft")
    out = {c: np.full(len(meas), np.nan) for c in cols}
    n = sight_normal(cam)
    for i, r in enumerate(meas.itertuples(index=False)):
        if r.status not in ("ok", "partial") or not math.isfinite(r.cu_px):
            continue
        p0 = drop if lateral is None else np.array([*lateral(r.t_s), 0.0], float)
        xb = np.array([0.0, 0.0, -1.0]) if axis is None else np.asarray(axis(r.t_s), float)
        shape = outline_steps(cam, model, xb)   # both placements of this frame
        res = place_cg(cam, model, r.cu_px, r.cv_px, p0, xb,
                       rect if r.status == "partial" else None, shape=shape)
        if res is None:
            continue
        P, area, g = res
        depth = float(n @ (P - cam.C))
        scale = depth / cam.f_px
        out["x_ft"][i], out["y_ft"][i], out["z_ft"][i] = P
        out["range_ft"][i] = float(np.linalg.norm(P - cam.C))
        out["sig_z_ft"][i] = r.sig_cv_px * scale
        out["sig_lat_ft"][i] = r.sig_cu_px * scale
        out["depth_ft"][i] = depth
        if r.status == "ok" and r.area_px > 0:
            out["depth_area_ft"][i] = depth * math.sqrt(area / r.area_px)
        out["cg_u_px"][i], out["cg_v_px"][i] = g
        eu, ev, band = (getattr(r, c, math.nan) for c in ("edge_u_px", "edge_v_px",
                                                           "edge_band_px"))
        if r.status == "ok" and math.isfinite(eu) and math.isfinite(ev):
            ub, ue, ve, vc = _edge_points(r, eu, ev, (cam.cx, cam.cy))
            Pe = place_cg_edges(cam, model, (ue, ve), (ub, vc), band, p0, xb, P,
                                shape=shape)
            if Pe is not None:
                out["z_edge_ft"][i] = Pe[2]
    return meas.assign(**out)


def _edge_points(r, eu: float, ev: float, pp: tuple[float, float]):
    """The measured edge midpoints and the column and row they were taken at, carried back
    through the frame's gate weave as the centroid was: (u_b, u_e, v_e, v_c)."""
    cu, cv = getattr(r, "cu_raw_px", r.cu_px), getattr(r, "cv_raw_px", r.cv_px)
    shift = tuple(getattr(r, c, math.nan) for c in ("weave_dx_px", "weave_dy_px", "weave_deg"))
    if not all(math.isfinite(x) for x in (cu, cv, *shift)):
        return r.cu_px, eu, ev, r.cv_px
    ub, ve = unweave(cu, ev, shift, pp)
    ue, vc = unweave(eu, cv, shift, pp)
    return ub, ue, ve, vc


# ---------------------------------------------------------------- station stage


@dataclass(frozen=True)
class Station:
    """A side camera's pass: c.g. height and speed at the pass's middle time."""

    profile: str
    t_s: float
    z_ft: float
    sigma_z_ft: float
    vz_fps: float            # vertical velocity (negative: falling)
    speed_fps: float         # |v|: vertical and the drift across the line of sight
    sigma_speed_fps: float
    depth_ft: float          # camera to the plane the c.g. was placed in
    depth_area_ft: float     # the same from the silhouette's size (a check)
    n_frames: int
    n_rejected: int
    edge_speed_fps: float = math.nan  # the same fit on the heights from the edges (a check)


def _poly_fit(t, y, w, deg):
    A = np.vander(t, deg + 1, increasing=True)
    Aw = A * w[:, None]
    c, *_ = np.linalg.lstsq(Aw, y * w, rcond=None)
    return c, A


def station(table: pd.DataFrame, profile: str = "", min_frames: int = 8,
            edges: bool = True) -> Station | None:
    """Fit the pass's heights (ok frames) with a quadratic in time, 4-sigma rejection; the
    sigmas are scaled by the residuals' scatter and their frame-to-frame correlation. With
    `edges`, the heights placed from the silhouette's edges (z_edge_ft) are fitted alike for
    `edge_speed_fps`, an independent check of the speed."""
    d = table[(table.status == "ok") & np.isfinite(table.z_ft) & np.isfinite(table.t_s)]
    if len(d) < min_frames:
        return None
    t = d.t_s.to_numpy()
    tc = float(np.round(np.mean(t), 4))
    tt = t - tc
    z = d.z_ft.to_numpy()
    sig = np.where(np.isfinite(d.sig_z_ft), d.sig_z_ft, np.nanmedian(d.sig_z_ft)).astype(float)
    sig = np.maximum(sig, 1e-4)
    keep = np.ones(len(t), bool)
    for _ in range(4):
        c, A = _poly_fit(tt[keep], z[keep], 1 / sig[keep], 2)
        r = (z - np.vander(tt, 3, increasing=True) @ c) / sig
        s = max(1.0, float(np.sqrt(np.mean(r[keep] ** 2))))
        new = np.abs(r) < 4 * s
        if (new == keep).all():
            break
        keep = new
    A = np.vander(tt[keep], 3, increasing=True) / sig[keep, None]
    # residuals correlated frame to frame (what is left of gate weave, the wall's texture
    # under the model) carry less information than their number says
    rk = r[keep]
    rho = float(np.clip(np.corrcoef(rk[:-1], rk[1:])[0, 1], 0.0, 0.95)) if len(rk) > 4 else 0.0
    cov = np.linalg.inv(A.T @ A) * s * s * (1 + rho) / (1 - rho)
    # drift across the line of sight from the horizontal positions
    lat = np.column_stack([d.x_ft, d.y_ft])[keep]
    vh = np.array([np.polyfit(tt[keep], lat[:, j], 1)[0] for j in range(2)])
    vz = float(c[1])
    speed = math.sqrt(vz * vz + float(vh @ vh))
    edge = math.nan
    if edges and "z_edge_ft" in d and int(np.isfinite(d.z_edge_ft).sum()) >= min_frames:
        e = table[np.isfinite(table.z_edge_ft)]
        se = station(e.assign(z_ft=e.z_edge_ft), profile, min_frames, edges=False)
        edge = math.nan if se is None else se.speed_fps
    return Station(profile, tc, float(c[0]), float(math.sqrt(cov[0, 0])), vz, speed,
                   float(math.sqrt(cov[1, 1])), float(np.nanmedian(d.depth_ft)),
                   float(np.nanmedian(d.depth_area_ft)), int(keep.sum()), int((~keep).sum()),
                   edge)
