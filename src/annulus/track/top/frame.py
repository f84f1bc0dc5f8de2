"""One frame in, one measurement out: the stages of `annulus.track` put together.

Pixel convention: (x, y) = (column, row), origin at the centre of pixel (0, 0), y down.
Ellipse angles follow `annulus.track.top.ellipse` (major axis from +x toward +y, [0, 180));
the fiducial angle follows `annulus.track.top.fiducial` (image direction atan2(dy, dx) from the
outer centre, [0, 360)). DN values are on the 8-bit scale (16-bit frames divided by 257).

Status, in order of precedence: "damaged" (no array, blank, all black or white, truncated),
"no_model", "partial" (the outer ellipse is cut by the picture's edge; whatever could be
fitted is reported), "no_light" (base measured, no light found), "ok". Failure is a status,
never an exception.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np

from annulus.track.order import small_median as median
from annulus.track.top.ellipse import Ellipse, EllipseFit, fit_edge
from annulus.track.top.fiducial import Fiducial, coarse_param, measure_fiducial
from annulus.track.top.light import Light, edge_step, measure_light
from annulus.track.top.locate import Location, has_new_bright, locate, reduce_picture

log = logging.getLogger(__name__)

STATUSES = ("ok", "partial", "no_model", "no_light", "damaged")
INNER_RATIO = 4.0 / 7.0
NAN = math.nan


@dataclass(frozen=True)
class FrameMeasurement:
    """Everything measured in one frame; NaN where a quantity was not measured.

    Outer / inner ellipses (cx, cy, a >= b, theta) with 1-sigma uncertainties from the fit
    residuals; the light's centre (`light_occluded`: a dust speck hides part of it and its
    sigma is widened); the fiducial's image angle; and diagnostics: edge blur
    (fitted erf width of the edges, px), fraction of each edge's parameter circle used,
    annulus, background and interior levels (8-bit DN), edge fit RMS (px); `error` holds
    the text of an unexpected internal error (then status is "no_model").
    """

    status: str
    cx_px: float = NAN
    cy_px: float = NAN
    a_px: float = NAN
    b_px: float = NAN
    theta_deg: float = NAN
    sigma_cx_px: float = NAN
    sigma_cy_px: float = NAN
    sigma_a_px: float = NAN
    sigma_b_px: float = NAN
    sigma_theta_deg: float = NAN
    inner_cx_px: float = NAN
    inner_cy_px: float = NAN
    inner_a_px: float = NAN
    inner_b_px: float = NAN
    inner_theta_deg: float = NAN
    sigma_inner_cx_px: float = NAN
    sigma_inner_cy_px: float = NAN
    sigma_inner_a_px: float = NAN
    sigma_inner_b_px: float = NAN
    sigma_inner_theta_deg: float = NAN
    light_x_px: float = NAN
    light_y_px: float = NAN
    sigma_light_x_px: float = NAN
    sigma_light_y_px: float = NAN
    light_peak_dn: float = NAN
    light_saturated: bool = False
    light_occluded: bool = False
    fiducial_deg: float = NAN
    sigma_fiducial_deg: float = NAN
    fiducial_x_px: float = NAN
    fiducial_y_px: float = NAN
    edge_blur_px: float = NAN
    outer_arc_fraction: float = NAN
    inner_arc_fraction: float = NAN
    outer_rms_px: float = NAN
    inner_rms_px: float = NAN
    white_dn: float = NAN
    background_dn: float = NAN
    interior_dn: float = NAN
    error: str = ""

    @property
    def outer(self) -> Ellipse | None:
        if not math.isfinite(self.cx_px):
            return None
        return Ellipse(self.cx_px, self.cy_px, self.a_px, self.b_px, self.theta_deg)

    @property
    def inner(self) -> Ellipse | None:
        if not math.isfinite(self.inner_cx_px):
            return None
        return Ellipse(self.inner_cx_px, self.inner_cy_px, self.inner_a_px, self.inner_b_px,
                       self.inner_theta_deg)

    @property
    def has_light(self) -> bool:
        return math.isfinite(self.light_x_px)

    def as_dict(self) -> dict:
        return asdict(self)


def _as_grey(image):
    """(2-D array, dn_scale) or None when the input is not an image."""
    if image is None:
        return None
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if a.ndim != 2 or min(a.shape) < 16:
        return None
    if a.dtype == np.uint8:
        return a, 1.0
    if a.dtype == np.uint16:
        return a, 257.0
    if np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer):
        f = a.astype(np.float32, copy=False)   # the frame source's arrays already are
        # (OpenCV's sum: a third of numpy's pairwise one, and every frame pays it)
        if np.issubdtype(a.dtype, np.floating) and not math.isfinite(cv2.sumElems(f)[0]):
            return None   # NaN or inf pixels (or beyond any scale): not a scan
        return f, 1.0
    return None


def _damaged(img: np.ndarray, c0: int, c1: int, dn_scale: float) -> bool:
    pic = img[:, c0:c1]
    if pic.size == 0:
        return True
    sub = pic[::8, ::8].astype(np.float32) / dn_scale
    if not np.isfinite(sub).all():
        return True
    m, s = float(sub.mean()), float(sub.std())
    if s < 1.0 or m < 2.0 or m > 250.0:
        return True
    # a truncated file decodes with its last rows zero; real picture rows always have grain
    return bool(np.all(pic[-3:] == 0))


def _exclusion(phi_bar: float | None, e: Ellipse, blur: float, r_edge_in: float):
    """Sector about the fiducial bar's image direction to leave out of an edge fit."""
    if phi_bar is None:
        return ()
    ppi = e.a / 7.0   # px per inch along the major axis
    return ((phi_bar, (0.3 + (3.0 * blur + 2.0) / max(ppi, 1e-6)) / r_edge_in),)


def _light_exclusion(img, e: Ellipse, dn_scale: float, reach_px: float, blur: float,
                     white_dn: float):
    """Sector of the inner edge near a bright light (its glow spoils the edge profile).

    The brightest pixel well inside the hole (clear of the edge's blur) stands for the
    light if it is at least 8 DN and 8 % of the annulus contrast above the hole's median;
    its glow radius is that of its saturated plateau plus 4 px. Returns () when there is no
    light or its glow stays clear of the edge band.
    """
    r = e.b - 2.5 * blur - 1.0
    if r < 1.0:
        return ()
    x0, x1 = max(int(e.cx - r * e.a / e.b), 0), min(int(e.cx + r * e.a / e.b) + 1, img.shape[1])
    y0, y1 = max(int(e.cy - r * e.a / e.b), 0), min(int(e.cy + r * e.a / e.b) + 1, img.shape[0])
    if x1 - x0 < 3 or y1 - y0 < 3:
        return ()
    roi = img[y0:y1, x0:x1]
    inside = np.zeros(roi.shape, np.uint8)
    cv2.ellipse(inside, (round((e.cx - x0) * 16), round((e.cy - y0) * 16)),
                (round(r * e.a / e.b * 16), round(r * 16)), e.theta_deg, 0, 360, 1,
                -1, cv2.LINE_8, 4)
    vals = roi[inside > 0]
    if vals.size < 5:
        return ()
    base = float(median(vals[:: max(1, vals.size // 400)].astype(np.float64))) / dn_scale
    masked = np.where(inside > 0, roi, 0)
    iy, ix = np.unravel_index(int(np.argmax(masked)), roi.shape)
    peak = float(roi[iy, ix]) / dn_scale
    if not peak > base + max(8.0, 0.08 * (white_dn - base)):
        return ()
    lx, ly = ix + x0, iy + y0
    n_sat = int(np.count_nonzero(roi[max(iy - 6, 0):iy + 7, max(ix - 6, 0):ix + 7]
                                 >= roi[iy, ix] - 0.5 * dn_scale)) if peak > 250 else 0
    glow = math.sqrt(n_sat / math.pi) + 4.0
    R = 0.5 * (e.a + e.b)
    rho = math.hypot(lx - e.cx, ly - e.cy)
    if R - rho > glow + reach_px:
        return ()
    reach = glow + reach_px
    cosa = (R * R + rho * rho - reach * reach) / max(2 * R * rho, 1e-9)
    half = math.pi if cosa <= -1 else math.acos(min(cosa, 1.0))
    half = min(half, 0.35 * math.pi)   # leave enough of the edge
    return ((math.atan2(ly - e.cy, lx - e.cx), half),)


def _without_light(img, e: Ellipse, dn_scale: float, blur: float, wd: float):
    """(float32 copy of the hole's neighbourhood minus the fitted light, x0, y0) or None."""
    lt = measure_light(img, e, edge_blur_px=blur, dn_scale=dn_scale)
    if not lt:
        return None
    r = max(e.a, e.b) + wd + 4.0
    x0, x1 = max(int(e.cx - r), 0), min(int(e.cx + r) + 2, img.shape[1])
    y0, y1 = max(int(e.cy - r), 0), min(int(e.cy + r) + 2, img.shape[0])
    sub = img[y0:y1, x0:x1].astype(np.float32) / np.float32(dn_scale)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    # the annulus hides the light outside the hole (it sits behind the base plane)
    d, _ = e.distance(xx, yy)
    seen = 1.0 - edge_step(d, blur)
    sub -= (lt.render(xx, yy) * seen).astype(np.float32)
    return np.ascontiguousarray(sub), x0, y0


def _shifted(f: EllipseFit, x0: float, y0: float) -> EllipseFit:
    e = f.ellipse
    pts = None if f.points is None else f.points + np.array([x0, y0, 0.0])
    return replace(f, ellipse=replace(e, cx=e.cx + x0, cy=e.cy + y0), points=pts)


def _cut(e: Ellipse, window) -> bool:
    x0, x1, y0, y1 = window
    r = math.hypot(e.a * math.cos(math.radians(e.theta_deg)),
                   e.b * math.sin(math.radians(e.theta_deg)))
    ry = math.hypot(e.a * math.sin(math.radians(e.theta_deg)),
                    e.b * math.cos(math.radians(e.theta_deg)))
    return (e.cx - r < x0 + 1 or e.cx + r > x1 - 2 or e.cy - ry < y0 + 1
            or e.cy + ry > y1 - 2)


INNER_ONE_PASS_B = 20.0  # px: an inner edge (guessed from the fitted outer one) this big: one pass
MIN_ARC_FULL = 0.5      # fraction of an edge's parameter circle a free fit must use
MIN_ARC_PARTIAL = 0.3   # ... when the base is cut by the picture edge
MIN_ARC_SHAPED = 0.12   # ... when shape and angle come from the other edge or the prior


def _fit_base(img, outer0: Ellipse, inner0: Ellipse | None, window, dn_scale, partial,
              shape_prior: Ellipse | None = None, close: bool = True, background=None):
    """Fine fits of both edges and the fiducial; returns (outer, inner, fiducial).

    A free fit needs enough arc; an edge with less borrows b/a and the angle from the other
    edge (or the previous frame) and fits only its centre and size. `close`: outer0 is
    within a pixel or two (locate's moments, or the previous frame's fit: the base moves
    and grows less than that in a frame), well inside the 5-px band, so one band pass is
    enough; the inner edge, guessed from the fitted outer one, always is. `background(box)` gives the
    background behind the base over a box of this frame (`weave.background_roi`), or None.
    """
    ring = (1 - INNER_RATIO) * outer0.a
    t_bar = coarse_param(img, outer0, dn_scale=dn_scale, window=window)
    phi_bar = None if t_bar is None else outer0.direction_of_param(t_bar)
    blur = 1.2   # until measured: the largest lens blur of WORLD.md
    hw = float(np.clip(0.3 * ring, 2.5, 5.0))
    min_arc = MIN_ARC_PARTIAL if partial else MIN_ARC_FULL

    r_bg = outer0.a + 24.0
    bg = None if background is None else background(
        (outer0.cx - r_bg, outer0.cx + r_bg, outer0.cy - r_bg, outer0.cy + r_bg))

    def outer_fit(guess, **kw):
        return fit_edge(img, guess, "outer", half_width=hw, dark_width=max(hw, 6.0),
                        window=window, dn_scale=dn_scale, slope=True, background=bg,
                        exclude=_exclusion(phi_bar, guess, blur, 6.5), **kw)

    def inner_fit(guess, **kw):
        wd = float(np.clip(0.3 * guess.b, hw, 6.0))
        if fo and hw < 3.5:   # a narrow band: take the blur from the outer edge
            kw["blur_px"] = fo.edge_width_px
        excl = _exclusion(phi_bar, outer0, blur, 4.5)
        white = fo.levels[1] if fo else 200.0
        lexcl = _light_exclusion(img, guess, dn_scale, wd + 2.0 * blur, blur, white)
        if lexcl:
            # the light's glow reaches the edge band: fit the edge on a copy of the hole's
            # neighbourhood with the fitted light taken out (its sector if that fails)
            cut = _without_light(img, guess, dn_scale, blur, wd)
            if cut is not None:
                sub, x0, y0 = cut
                g = replace(guess, cx=guess.cx - x0, cy=guess.cy - y0)
                win = (window[0] - x0, window[1] - x0, window[2] - y0, window[3] - y0)
                f = fit_edge(sub, g, "inner", half_width=hw, dark_width=wd, window=win,
                             dn_scale=1.0, exclude=excl, **kw)
                if f:
                    return _shifted(f, x0, y0)
            excl = excl + lexcl
        return fit_edge(img, guess, "inner", half_width=hw, dark_width=wd, window=window,
                        dn_scale=dn_scale, exclude=excl, **kw)

    # one band pass suffices from a close guess; ellipses under 20 px are cheap, keep two
    fo = outer_fit(outer0, min_arc=min_arc,
                   passes=1 if close and not partial and outer0.b > 20 else 2)
    if fo:
        blur = fo.edge_width_px
        guess_in = fo.ellipse.scaled(INNER_RATIO)
    elif fo.rejected is not None:   # a short arc still places the hole better than locate
        guess_in = fo.rejected.scaled(INNER_RATIO)
    else:
        guess_in = inner0 if inner0 is not None else outer0.scaled(INNER_RATIO)
    fi = inner_fit(guess_in, min_arc=min_arc, passes=1 if fo and guess_in.b > INNER_ONE_PASS_B else 2)
    if partial:
        fixed = (True, True, True, False, False)
        if not fo:
            ref = fi.ellipse if fi else shape_prior
            if ref is not None:
                g = fi.ellipse.scaled(1 / INNER_RATIO) if fi else outer0
                fo = outer_fit(g, min_arc=MIN_ARC_SHAPED, free=fixed, shape_from=ref)
        if not fi:
            ref = fo.ellipse if fo else shape_prior
            if ref is not None:
                g = fo.ellipse.scaled(INNER_RATIO) if fo else guess_in
                fi = inner_fit(g, min_arc=MIN_ARC_SHAPED, free=fixed, shape_from=ref)
    fid = Fiducial()
    if fo:
        guess = None if phi_bar is None else fo.ellipse.param_of_direction(phi_bar)
        fid = measure_fiducial(img, fo.ellipse, guess_t=guess, blur_px=fo.edge_width_px,
                               dn_scale=dn_scale, window=window)
    return fo, fi, fid


def measure_frame(image: np.ndarray | None, picture_columns=(24, 1024),
                  prior: FrameMeasurement | None = None, background=None,
                  empty: np.ndarray | None = None) -> FrameMeasurement:
    """Measure the base, light and fiducial in one frame; never raises.

    Parameters
    ----------
    image : 2-D grey frame (uint8, uint16 or float on the 8-bit scale); None or anything
        unreadable gives status "damaged".
    picture_columns : [first, end) columns of the picture (the rest is film margin).
    prior : the previous frame's measurement; when it has an outer ellipse the search
        starts from it (the global search runs only if that fails).
    background : callable giving the background behind the base over a box of this frame
        as (array, x0, y0) or None (`annulus.track.weave.background_roi`); the outer edge's
        fit then knows the floor's pattern and the net's mesh lines beside it.
    empty : the background reduced as `locate.reduce_picture` reduces a frame; a frame
        with nothing new and bright against it is "no_model" without the search.

    Returns
    -------
    FrameMeasurement
        An unexpected internal error on a readable frame gives status "no_model" with the
        error's text in `error` (and a logged warning), so a clip's loop never stops.
    """
    try:
        return _measure(image, picture_columns, prior, background, empty)
    except Exception as exc:  # noqa: BLE001 - a frame's failure is a status, not a crash
        log.warning("measure_frame failed: %r", exc)
        return FrameMeasurement("no_model", error=repr(exc))


def _measure(image, picture_columns, prior, background=None, empty=None) -> FrameMeasurement:
    g = _as_grey(image)
    if g is None:
        return FrameMeasurement("damaged")
    img, dn_scale = g
    img = np.ascontiguousarray(img)
    H, W = img.shape
    c0, c1 = max(int(picture_columns[0]), 0), min(int(picture_columns[1]), W)
    if _damaged(img, c0, c1, dn_scale):
        return FrameMeasurement("damaged")
    window = (c0, c1, 0, H)
    fo = fi = None
    fid = Fiducial()
    loc: Location | None = None
    if prior is not None and prior.outer is not None:
        partial = _cut(prior.outer, window)
        fo, fi, fid = _fit_base(img, prior.outer, prior.inner, window, dn_scale, partial,
                                prior.outer, background=background)
        if not fo or not fi:
            fo = fi = None
    if fo is None:
        small = reduce_picture(img, (c0, c1), dn_scale)
        if empty is not None and not has_new_bright(small, empty):
            return FrameMeasurement("no_model")
        loc = locate(img, (c0, c1), dn_scale, small)
        if not loc:
            return FrameMeasurement("no_model")
        fo, fi, fid = _fit_base(img, loc.outer, loc.inner, window, dn_scale,
                                loc.status == "partial", background=background)
        if not fo and not fi:   # found, but too little of it to fit
            return FrameMeasurement("partial" if loc.status == "partial" else "no_model")
    partial = (bool(fo) and _cut(fo.ellipse, window)) or (not fo and bool(fi))
    kw = {}
    if fo:
        kw.update(_ellipse_fields("", fo))
        kw.update(edge_blur_px=fo.edge_width_px, outer_arc_fraction=fo.arc_fraction,
                  outer_rms_px=fo.rms_px, background_dn=fo.levels[0], white_dn=fo.levels[1])
    if fi:
        kw.update(_ellipse_fields("inner_", fi))
        kw.update(inner_arc_fraction=fi.arc_fraction, inner_rms_px=fi.rms_px,
                  interior_dn=fi.levels[0])
        if not fo:
            kw.setdefault("edge_blur_px", fi.edge_width_px)
    if fid:
        kw.update(fiducial_deg=fid.angle_deg, sigma_fiducial_deg=fid.sigma_deg,
                  fiducial_x_px=fid.x_px, fiducial_y_px=fid.y_px)
    lt = Light(reason="no inner edge")
    if fi:
        guess = None
        if prior is not None and prior.has_light:
            guess = (prior.light_x_px, prior.light_y_px)
        lt = measure_light(img, fi.ellipse, edge_blur_px=fi.edge_width_px,
                           interior_dn=fi.levels[0], white_dn=fi.levels[1],
                           dn_scale=dn_scale, guess=guess)
    if lt:
        kw.update(light_x_px=lt.x_px, light_y_px=lt.y_px, sigma_light_x_px=lt.sigma_x_px,
                  sigma_light_y_px=lt.sigma_y_px, light_peak_dn=lt.peak_dn,
                  light_saturated=lt.saturated, light_occluded=lt.occluded)
    status = "partial" if partial else ("ok" if lt else "no_light")
    return FrameMeasurement(status, **kw)


def _ellipse_fields(prefix: str, f: EllipseFit) -> dict:
    e = f.ellipse
    names = ("cx_px", "cy_px", "a_px", "b_px", "theta_deg")
    vals = (e.cx, e.cy, e.a, e.b, e.theta_deg)
    out = {prefix + n: v for n, v in zip(names, vals)}
    out.update({"sigma_" + prefix + n: s for n, s in zip(names, f.sigma)})
    return out
