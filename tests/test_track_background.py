"""The outer edge against a known background: a mesh line of the net lying along the edge of
a small (far) base pulls a plain step fit outward; with the background from a frame without
the model (`annulus.track.weave.with_background`, carried through the weave) it does not.

Truth is the drawn geometry (`annulus.track.top.artificial`); the line's place is drawn at random
within 3 px of the edge, and the code under test is only handed the two images.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest

from annulus.track.top import artificial as art
from annulus.track.top.frame import measure_frame
from annulus.track.weave import background_roi, reference, with_background

PP = (524.0, 376.0)


def _lines(refl: np.ndarray, ys, width: float = 2.0, level: float = 0.50) -> np.ndarray:
    """Horizontal mesh lines (box-filtered stripes) at rows ys of a reflectance array."""
    rows = np.arange(refl.shape[0], dtype=float)[:, None]
    out = refl.copy()
    for y in ys:
        cov = np.clip(0.5 * width + 0.5 - np.abs(rows - y), 0.0, 1.0)
        out = out * (1 - cov) + level * cov
    return out


def _case(seed: int):
    rng = np.random.default_rng(seed)
    D = rng.uniform(36.0, 48.0)
    sc = art.tilted_base(rng.uniform(400, 640), rng.uniform(300, 450), D, rng.uniform(5, 15),
                         rng.uniform(0, 180), bar_angle_deg=rng.uniform(0, 360),
                         light_offset_px=tuple(rng.uniform(-1.5, 1.5, 2)),
                         light_sigma_px=1.0, light_peak_dn=150.0)
    o = sc.outer
    ry = math.hypot(o.a * math.sin(math.radians(o.theta_deg)),
                    o.b * math.cos(math.radians(o.theta_deg)))   # half height of the ellipse
    gaps = rng.uniform(0.5, 3.0, 2)
    bg = _lines(art.floor_texture(seed=seed, mesh_period_px=None),
                (o.cy - ry - 1.0 - gaps[0], o.cy + ry + 1.0 + gaps[1]))
    frame = art.draw_base(sc, background=bg)
    empty = bg * art.EXPOSURE_DN
    frame, empty = (art.quantize(art.film_margin(art.all_defects(im, seed + k, gain=g)), 8)
                    for k, (im, g) in enumerate(((frame, 1.02), (empty, 0.99))))
    return sc, frame.astype(np.float32), empty.astype(np.float32)


@pytest.mark.slow  # about 25 s on a loaded machine
def test_mesh_line_along_the_edge():
    errs = {"plain": [], "known": []}
    for seed in range(8):
        sc, frame, empty = _case(seed)
        ref = with_background(reference(empty, (24, 1024), PP), empty)
        o = sc.outer
        known = partial(background_roi, ref, (0.0, 0.0, 0.0))
        for name, bg in (("plain", None), ("known", known)):
            m = measure_frame(frame, background=bg)
            assert m.status == "ok"
            errs[name].append(max(abs(m.cx_px - o.cx), abs(m.cy_px - o.cy),
                                  abs(m.a_px - o.a), abs(m.b_px - o.b)))
    # measured over these seeds: plain up to 0.21 px, with the background up to 0.056 px
    assert max(errs["plain"]) > 0.15   # the lines do pull a plain step fit
    assert max(errs["known"]) <= 0.07
    assert np.mean(errs["known"]) < 0.6 * np.mean(errs["plain"])


def test_background_follows_the_weave():
    """The background carried through a known shift and turn lands where the frame has it."""
    _, _, empty = _case(0)
    ref = with_background(reference(empty, (24, 1024), PP), empty)
    shift = (1.2, -0.7, 0.08)
    roi, x0, y0 = background_roi(ref, shift, (300, 340, 200, 240))
    # the pixel at (u, v) of the weaved frame shows the reference at unweave(u, v)
    from annulus.track.weave import unweave

    u, v = x0 + 17, y0 + 23
    xr, yr = unweave(u, v, shift, PP)
    j, i = int(math.floor(xr)), int(math.floor(yr))
    fx, fy = xr - j, yr - i
    bil = ((1 - fx) * (1 - fy) * empty[i, j] + fx * (1 - fy) * empty[i, j + 1]
           + (1 - fx) * fy * empty[i + 1, j] + fx * fy * empty[i + 1, j + 1])
    assert abs(roi[23, 17] - bil) < 0.05


def test_empty_frame_is_no_model_at_a_glance_and_a_small_base_is_not():
    """Against the reduced background a frame with only weave, flicker, grain and a speck
    is no_model; the smallest base WORLD.md allows (30 px across) is still found."""
    from annulus.track.top.locate import has_new_bright, reduce_picture

    rng = np.random.default_rng(3)
    bg = art.floor_texture(seed=5)
    empty = art.quantize(art.film_margin(art.all_defects(bg * art.EXPOSURE_DN, 1)), 8)
    small_empty = reduce_picture(empty.astype(np.float32))
    shifted = np.roll(bg, (1, 1), axis=(0, 1)) * art.EXPOSURE_DN   # a 1.4-px weave
    frame = art.all_defects(shifted, 2, gain=1.03, specks=[(500.0, 300.0, 4.0, 240.0)],
                            scratch_x=600.0)
    frame = art.quantize(art.film_margin(frame), 8).astype(np.float32)
    assert not has_new_bright(reduce_picture(frame), small_empty)   # the search is skipped
    assert measure_frame(frame, empty=small_empty).status == "no_model"
    sc = art.tilted_base(rng.uniform(300, 700), rng.uniform(200, 500), 30.0, 10.0, 40.0,
                         light_peak_dn=150.0)
    img = art.draw_base(sc, background=np.roll(bg, (1, 1), axis=(0, 1)))
    img = art.quantize(art.film_margin(art.all_defects(img, 4)), 8).astype(np.float32)
    assert has_new_bright(reduce_picture(img), small_empty)
    m = measure_frame(img, empty=small_empty)
    assert m.status in ("ok", "no_light")
    assert abs(m.cx_px - sc.outer.cx) < 0.2 and abs(m.cy_px - sc.outer.cy) < 0.2
