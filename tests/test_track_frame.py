"""measure_frame against drawn truth: noise-free geometry, every film defect at its largest,
dust on the light, partial bases, and the failure statuses.

Bounds are the issue-3 numbers (noise-free: ellipse centre and semi-axes <= 0.02 px, light
<= 0.02 px) or, with defects, the measured worst case of these fixed seeds with some margin
(stated next to each assertion).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from annulus.track.top import artificial as art
from annulus.track.top.frame import FrameMeasurement, measure_frame

SIZES = (30, 45, 60, 100, 200, 400, 600)
BLURS = (0.0, 0.6, 0.9, 1.2)
_BG = {}


def _background(mesh: bool) -> np.ndarray:
    if mesh not in _BG:
        _BG[mesh] = art.floor_texture(seed=11, mesh_period_px=45.0 if mesh else None)
    return _BG[mesh]


def scene(D: float, seed: int, *, saturated: bool | None = None, edge_margin: float = 30.0,
          max_offset: float = 0.45) -> art.BaseScene:
    """A random base of outer diameter D wholly inside the picture (fixed seed); the light is
    saturated for odd seeds (or as `saturated` says)."""
    rng = np.random.default_rng(seed)
    tilt = rng.uniform(0.0, 30.0)
    a = 0.5 * D
    cx = rng.uniform(24 + a + edge_margin, 1024 - a - edge_margin)
    cy = rng.uniform(a + edge_margin, 752 - a - edge_margin)
    r_in = 2.0 / 7.0 * D * math.cos(math.radians(tilt))
    ang, rr = rng.uniform(0, 2 * math.pi), rng.uniform(0, max_offset) * r_in
    # the light saturates out to ~330 ft, where the base is >= ~55 px across (WORLD.md
    # cameras); a saturated light in a smaller base is not in the footage
    sat = bool(seed % 2) and D >= 55 if saturated is None else saturated
    return art.tilted_base(
        cx, cy, D, tilt, rng.uniform(0, 180), bar_angle_deg=rng.uniform(0, 360),
        light_offset_px=(rr * math.cos(ang), rr * math.sin(ang)),
        inner_offset_px=tuple(rng.uniform(-0.3, 0.3, 2)),
        light_sigma_px=rng.uniform(0.8, 1.5), light_peak_dn=3000.0 if sat else 150.0)


def errors(m: FrameMeasurement, sc: art.BaseScene) -> dict:
    o, i = sc.outer, sc.inner
    out = {
        "outer_c": max(abs(m.cx_px - o.cx), abs(m.cy_px - o.cy)),
        "outer_ab": max(abs(m.a_px - o.a), abs(m.b_px - o.b)),
        "inner_c": max(abs(m.inner_cx_px - i.cx), abs(m.inner_cy_px - i.cy)),
        "inner_ab": max(abs(m.inner_a_px - i.a), abs(m.inner_b_px - i.b)),
        "fiducial_deg": abs((m.fiducial_deg - sc.bar_angle_deg + 180.0) % 360.0 - 180.0),
    }
    if sc.light_x is not None:
        out["light"] = math.hypot(m.light_x_px - sc.light_x, m.light_y_px - sc.light_y)
    return out


def noise_free_frame(D: float, k: int):
    sc = scene(D, 1000 * int(D) + k)
    img = art.lens_blur(art.draw_base(sc, background=_background(False)), BLURS[k % 4])
    return sc, art.film_margin(img)


def defect_frame(D: float, k: int, dust_on_light=None):
    """Every WORLD.md defect at its largest: blur 1.2, grain 4 DN, vignetting 15 %, flicker
    3 %, a 2-px +40 DN scratch through the base, mesh lines, three dust specks (one on the
    light unless dust_on_light says where), 8-bit quantisation."""
    seed = 5000 * int(D) + k
    rng = np.random.default_rng(seed + 1)
    sc = scene(D, seed)
    o = sc.outer
    # as in the footage: saturated beyond 90 px (10-in lens at 330 ft), unsaturated below
    # 55 px (6-in lens at 330 ft), either in between
    sc = replace(sc, light_peak_dn=3000.0 if D >= 90 or (D >= 55 and k % 2) else 150.0)
    if dust_on_light is None:
        r = rng.uniform(0.5, 2.0)
        dust_on_light = (r * math.cos(rng.uniform(0, 6.3)), r * math.sin(rng.uniform(0, 6.3)),
                         rng.uniform(1.0, 2.5), 15.0 if k % 2 else 240.0)
    dx, dy, rad, level = dust_on_light
    far = o.scaled(1.25).point(rng.uniform(0, 6.3))
    on_ring = o.scaled(5.5 / 7.0).point(sc.bar_param_rad + math.pi)
    specks = [(sc.light_x + dx, sc.light_y + dy, rad, level),
              (float(far[0]), float(far[1]), 4.0, 240.0),
              (float(on_ring[0]), float(on_ring[1]), 3.0, 15.0)]
    img = art.draw_base(sc, background=_background(True))
    img = art.all_defects(img, seed, specks=specks, scratch_x=o.cx + 0.2 * o.a)
    return sc, art.quantize(art.film_margin(img), 8)


@pytest.mark.parametrize("D", SIZES)
@pytest.mark.parametrize("k", range(4))
def test_noise_free_geometry(D, k):
    sc, img = noise_free_frame(D, k)
    m = measure_frame(img)
    assert m.status == "ok"
    e = errors(m, sc)
    assert e["outer_c"] <= 0.02 and e["outer_ab"] <= 0.02
    assert e["inner_c"] <= 0.02 and e["inner_ab"] <= 0.02
    assert e["light"] <= 0.02
    assert m.light_saturated == (sc.light_peak_dn > 255)
    # theta: meaningful once the ellipse is visibly elongated
    if sc.outer.b < 0.98 * sc.outer.a:
        dth = (m.theta_deg - sc.outer.theta_deg + 90.0) % 180.0 - 90.0
        assert abs(dth) < 1.0


@pytest.mark.parametrize("D", (100, 200, 400, 600))
@pytest.mark.parametrize("k", range(4))
def test_noise_free_fiducial(D, k):
    sc, img = noise_free_frame(D, k)
    e = errors(measure_frame(img), sc)
    assert e["fiducial_deg"] <= 0.05          # measured <= 0.02 deg at 100 px and up


def test_noise_free_8_and_16_bit_agree():
    sc, img = noise_free_frame(200, 1)
    m8 = measure_frame(art.quantize(img, 8))
    m16 = measure_frame(art.quantize(img, 16))
    assert m8.status == m16.status == "ok"
    e8, e16 = errors(m8, sc), errors(m16, sc)
    assert e8["outer_c"] <= 0.02 and e16["outer_c"] <= 0.02
    assert e8["light"] <= 0.02 and e16["light"] <= 0.02


# maximal-defect bounds (px unless _deg): about twice the worst case measured over seeds
# k = 0..7 of `defect_frame` (see the module docstring). Below 100 px a dark speck on the
# annulus opposite the bar can pass for it, so the fiducial is not bounded there.
DEFECT_BOUNDS = {
    60: {"outer_c": 0.07, "outer_ab": 0.08, "inner_c": 0.04, "inner_ab": 0.04},
    100: {"outer_c": 0.05, "outer_ab": 0.08, "inner_c": 0.02, "inner_ab": 0.02, "fiducial_deg": 0.15},
    200: {"outer_c": 0.06, "outer_ab": 0.06, "inner_c": 0.02, "inner_ab": 0.02, "fiducial_deg": 0.15},
    400: {"outer_c": 0.04, "outer_ab": 0.04, "inner_c": 0.02, "inner_ab": 0.02, "fiducial_deg": 0.03},
    600: {"outer_c": 0.05, "outer_ab": 0.05, "inner_c": 0.03, "inner_ab": 0.03, "fiducial_deg": 0.08},
}


@pytest.mark.parametrize("D", sorted(DEFECT_BOUNDS))
@pytest.mark.parametrize("k", range(3))
def test_all_defects(D, k):
    sc, img = defect_frame(D, k)
    m = measure_frame(img)
    assert m.status == "ok"
    e = errors(m, sc)
    for name, bound in DEFECT_BOUNDS[D].items():
        assert e[name] <= bound, name


def _one_deg_px(D: float, light_depth_in: float = 3.0) -> float:
    """Light displacement (px) of a 1-deg tilt for a base D px across (14-in base)."""
    return D / 14.0 * light_depth_in * math.sin(math.radians(1.0))


@pytest.mark.parametrize("D", (100, 200, 400))
@pytest.mark.parametrize("k", range(4))
def test_dust_on_light_is_not_a_degree_outlier(D, k):
    """A speck (radius 1-2.5 px, dark or bright, 0.5-2 px off the light): the centre stays
    within half a degree's worth of light displacement, or, when the speck hides most of the
    light, the frame says so (occluded, with an uncertainty that covers the error)."""
    sc, img = defect_frame(D, k)
    m = measure_frame(img)
    if m.status == "no_light":
        return
    e = errors(m, sc)["light"]
    assert e <= 0.5 * _one_deg_px(D) or (m.light_occluded and e <= 3 * m.sigma_light_x_px)


def test_speck_hiding_the_light_is_flagged():
    _sc, img = defect_frame(200, 3)   # a 2.4-px dark speck 0.4 px from a 0.8-px light
    m = measure_frame(img)
    assert m.light_occluded and m.sigma_light_x_px > 1.0


@pytest.mark.parametrize("D, cx, cy", [
    (500, 1024 - 150, 376), (500, 24 + 180, 376), (500, 512, 100), (600, 512, 700),
    (400, 1024 - 60, 376), (200, 1024 - 60, 376), (900, 512, 376), (60, 24 + 10, 376),
])
def test_partial_base(D, cx, cy):
    sc = art.tilted_base(cx, cy, D, 20.0, 35.0, bar_angle_deg=80.0, light_offset_px=(5, 3),
                         light_peak_dn=3000.0)
    img = art.all_defects(art.draw_base(sc, background=_background(True)), 3)
    m = measure_frame(art.quantize(art.film_margin(img)))
    assert m.status == "partial"
    o = sc.outer
    assert abs(m.cx_px - o.cx) < 0.15 and abs(m.cy_px - o.cy) < 0.15
    assert abs(m.a_px - o.a) < 0.15 and abs(m.b_px - o.b) < 0.15
    assert m.outer_arc_fraction < 0.9


def test_short_arc_is_partial_without_a_fit():
    sc = art.tilted_base(1024 + 200, 376, 600, 20.0, 35.0)
    m = measure_frame(art.quantize(art.film_margin(art.draw_base(sc, background=0.25))))
    assert m.status == "partial"
    assert m.outer is None


@pytest.mark.parametrize("kind", ["black", "white", "grey", "none", "truncated", "tiny",
                                  "nan", "3-d"])
def test_damaged_frames(kind):
    _sc, img = defect_frame(200, 0)
    frame = {"black": np.zeros((752, 1024), np.uint8),
             "white": np.full((752, 1024), 255, np.uint8),
             "grey": np.full((752, 1024), 128, np.uint16),
             "none": None,
             "truncated": np.where(np.arange(752)[:, None] < 500, img, 0).astype(np.uint8),
             "tiny": np.zeros((4, 4), np.uint8),
             "nan": np.where(np.arange(1024) == 500, np.nan, img.astype(float)),
             "3-d": np.zeros((752, 1024, 2, 2), np.uint8)}[kind]
    m = measure_frame(frame)
    assert m.status == "damaged" and not m.error


def test_colour_frame_is_read_as_grey():
    sc, img = defect_frame(200, 1)
    m = measure_frame(np.repeat(img[:, :, None], 3, axis=2))
    assert m.status == "ok" and errors(m, sc)["outer_c"] <= 0.06


def test_no_model():
    img = art.all_defects(_background(True) * art.EXPOSURE_DN, 2)
    assert measure_frame(art.quantize(art.film_margin(img))).status == "no_model"


def test_no_light():
    sc = art.tilted_base(500.0, 380.0, 200.0, 15.0, 10.0, light=False)
    img = art.all_defects(art.draw_base(sc, background=_background(True)), 4)
    m = measure_frame(art.quantize(art.film_margin(img)))
    assert m.status == "no_light"
    assert errors(m, sc)["outer_c"] < 0.06


def test_margin_is_ignored():
    """A bright film margin (lit timing lamp, over-exposed edge) must not matter."""
    sc, img = defect_frame(100, 1)
    img = img.copy()
    img[:, :24] = 255
    m = measure_frame(img)
    assert m.status == "ok" and errors(m, sc)["outer_c"] <= 0.1


def test_prior_gives_the_same_answer():
    """Starting from the last frame's ellipse (here: moved 2 px and 1 % larger) lands on a
    fit as good as the global search's, and within a few sigma of it (the sectors differ,
    so the grain does too)."""
    sc, img = defect_frame(200, 2)
    m0 = measure_frame(img)
    prior = replace(m0, cx_px=m0.cx_px + 2.0, cy_px=m0.cy_px - 1.0, a_px=m0.a_px * 1.01,
                    b_px=m0.b_px * 1.01, inner_cx_px=m0.inner_cx_px + 2.0)
    moved = measure_frame(img, prior=prior)
    assert moved.status == "ok"
    e = errors(moved, sc)
    for name in ("outer_c", "outer_ab", "inner_c", "inner_ab"):
        assert e[name] <= DEFECT_BOUNDS[200][name], name
    assert abs(moved.cx_px - m0.cx_px) < 4 * m0.sigma_cx_px
    assert abs(moved.light_x_px - m0.light_x_px) < 4 * m0.sigma_light_x_px


def test_uncertainties_are_honest():
    """Over the defect frames at 200 px the reported sigmas cover the errors."""
    z_c, z_l = [], []
    for k in range(6):
        sc, img = defect_frame(200, k, dust_on_light=(30.0, 30.0, 1.0, 15.0))  # speck off
        m = measure_frame(img)
        z_c.append(abs(m.cx_px - sc.outer.cx) / m.sigma_cx_px)
        z_l.append(abs(m.light_x_px - sc.light_x) / m.sigma_light_x_px)
    assert np.all(np.isfinite(z_c)) and np.all(np.isfinite(z_l))
    assert np.median(z_c) < 3.0 and np.median(z_l) < 3.0


def test_fiducial_without_a_dip_against_the_shoulders_medians(monkeypatch):
    """Bright specks on the bar's shoulders lift their means, not their medians: the dip
    against the means has mass, against the medians none. That is no fiducial, not a
    division by zero (which cost a rendered frame, its base clipped at the picture's
    corner, its whole measurement)."""
    from annulus.track.top import fiducial as fd
    from annulus.track.top.ellipse import Ellipse

    guess = 0.7

    def samples(image, e, t, radii_in, dn_scale, window):
        v = np.full((len(radii_in), len(t)), 200.0)
        far = np.abs(t - guess) > 0.9 * np.max(np.abs(t - guess))
        v[:, far] = 255.0
        return v

    monkeypatch.setattr(fd, "_sample", samples)
    f = fd.measure_fiducial(np.zeros((752, 1024)), Ellipse(500.0, 400.0, 90.0, 80.0, 10.0),
                            guess_t=guess, blur_px=1.0)
    assert math.isnan(f.angle_deg) and math.isnan(f.sigma_deg)
