"""The synthetic base images draw the geometry they claim, to well below the tracker's
tolerances (area and first moments of the drawn coverage against the exact ellipse)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from annulus.track.top import artificial as art
from annulus.track.top.ellipse import Ellipse


def _grid(e: Ellipse, pad: float = 3.0):
    r = max(e.a, e.b) + pad
    yy, xx = np.mgrid[int(e.cy - r):int(e.cy + r) + 2, int(e.cx - r):int(e.cx + r) + 2]
    return xx.astype(float), yy.astype(float)


@pytest.mark.parametrize("a, q, theta, cx, cy", [
    (15.0, 0.87, 20.0, 50.3, 40.7),
    (50.0, 0.95, 133.0, 80.21, 70.77),
    (150.0, 0.866, 71.0, 200.4, 190.1),
    (300.0, 1.0, 0.0, 330.49, 320.02),
])
def test_ellipse_coverage_area_and_centroid(a, q, theta, cx, cy):
    e = Ellipse(cx, cy, a, a * q, theta)
    xx, yy = _grid(e)
    c = art._coverage(lambda x, y: art._ellipse_sd(e, x, y), xx.ravel(), yy.ravel(), 8)
    area = c.sum()
    # equivalent edge displacement: area error over the perimeter
    assert abs(area - math.pi * e.a * e.b) / e.perimeter < 2e-4
    assert abs((c * xx.ravel()).sum() / area - cx) < 1e-3
    assert abs((c * yy.ravel()).sum() / area - cy) < 1e-3


def test_supersampling_converged():
    e = Ellipse(40.37, 38.81, 30.0, 24.0, 33.0)
    xx, yy = _grid(e)
    sd = lambda x, y: art._ellipse_sd(e, x, y)
    c8 = art._coverage(sd, xx.ravel(), yy.ravel(), 8)
    c32 = art._coverage(sd, xx.ravel(), yy.ravel(), 32)
    assert np.max(np.abs(c8 - c32)) < 0.01
    # per-pixel differences must not add up to an edge shift
    assert abs(c8.sum() - c32.sum()) / e.perimeter < 1e-4


def test_light_is_pixel_integrated():
    xx, yy = np.mgrid[0:40, 0:40].astype(float)
    g = art._gauss_pix(xx.ravel(), yy.ravel(), 19.37, 20.81, 1.1, 100.0)
    assert g.sum() == pytest.approx(100.0 * 2 * math.pi * 1.1**2, rel=1e-9)
    assert (g * xx.ravel()).sum() / g.sum() == pytest.approx(19.37, abs=1e-9)
    assert (g * yy.ravel()).sum() / g.sum() == pytest.approx(20.81, abs=1e-9)


def test_scene_geometry():
    sc = art.tilted_base(300.2, 250.7, 200.0, 25.0, 40.0, bar_angle_deg=123.0,
                         light_offset_px=(6.0, -4.0), inner_offset_px=(0.2, -0.1))
    assert sc.outer.b / sc.outer.a == pytest.approx(math.cos(math.radians(25.0)))
    assert sc.inner.a == pytest.approx(sc.outer.a * 4 / 7)
    assert (sc.light_x, sc.light_y) == pytest.approx((300.2 + 0.2 + 6.0, 250.7 - 0.1 - 4.0))
    # the bar lies between the edges, along the stated image direction
    poly = art.bar_polygon(sc)
    d_out, _ = sc.outer.distance(poly[:, 0], poly[:, 1])
    d_in, _ = sc.inner.distance(poly[:, 0], poly[:, 1])
    assert np.all(d_out < 0) and np.all(d_in > 0)
    mx, my = art.bar_midpoint(sc)
    assert math.degrees(math.atan2(my - sc.outer.cy, mx - sc.outer.cx)) == pytest.approx(123.0)


def test_draw_levels_and_light():
    sc = art.tilted_base(200.3, 180.6, 160.0, 10.0, 0.0, light_offset_px=(5.0, 2.0),
                         light_peak_dn=400.0, halo_peak_dn=0.0)
    img = art.draw_base(sc, shape=(360, 400), background=0.25)
    assert img[5, 5] == pytest.approx(0.25 * art.EXPOSURE_DN)
    # annulus and interior levels, away from the edges, the bar and the light
    mx, my = sc.outer.scaled(5.5 / 7.0).point(math.radians(200.0))
    assert img[round(my), round(mx)] == pytest.approx(0.85 * art.EXPOSURE_DN)
    assert img[int(sc.inner.cy) - 15, int(sc.inner.cx) - 15] == pytest.approx(
        0.04 * art.EXPOSURE_DN, abs=0.5)
    # the light adds its drawn volume (the hole hides nothing of it here)
    dark = art.draw_base(art.tilted_base(200.3, 180.6, 160.0, 10.0, 0.0, light=False),
                         shape=(360, 400))
    assert (img - dark).sum() == pytest.approx(400.0 * 2 * math.pi, rel=1e-6)


def test_defects_shapes_and_quantize():
    rng_img = np.full((60, 80), 100.0)
    out = art.all_defects(rng_img, 1, specks=[(20.0, 30.0, 3.0, 15.0)], scratch_x=50.0)
    assert out.shape == rng_img.shape
    assert out[30, 20] == pytest.approx(15.0 * 1.0, abs=15)   # speck, then grain
    assert out[:, 50].mean() > out[:, 40].mean() + 20          # the scratch is bright
    q8, q16 = art.quantize(out, 8), art.quantize(out, 16)
    assert q8.dtype == np.uint8 and q16.dtype == np.uint16
    assert np.allclose(q16 / 257.0, out.clip(0, 255), atol=0.01)
    margin = art.film_margin(out, 24)
    assert np.all(margin[:, :24][margin[:, :24] != 250.0] == 12.0)
