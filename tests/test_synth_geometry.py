"""Renderer geometry: on noise-free frames the annulus ellipses' centres and the light's
centroid agree with the truth projection to 0.05 px, near and far, with and without tilt, with
and without motion blur (WORLD.md's 180-deg shutter)."""

import numpy as np
import pytest

from annulus.geometry.conic import circle_conic, conic_to_ellipse
from annulus.synth.scene import base_ellipse
from synthkit import (
    annulus_centres,
    clip_renderer,
    description,
    frame_at,
    hole_room,
    light_centroid,
    scan_dn,
)

TOL = 0.05

CASES = [  # profile, t_s, alpha0_deg, motion blur: near (62 ft), mid, far (450 ft), tilted
    ("mitchel6", 2.0, 4.0, True),
    ("mitchel10", 4.0, 4.0, True),
    ("mitchel10", 8.3, 4.0, True),
    ("mitchel6", 8.3, 4.0, False),
    ("milliken6", 6.0, 14.0, True),
    ("milliken10", 4.0, 14.0, False),
]


@pytest.mark.parametrize("profile,t,alpha0,mb", CASES)
def test_annulus_and_light_on_truth(profile, t, alpha0, mb):
    cr = clip_renderer(description(alpha0=alpha0, mb=mb), profile)
    cr.optics._bg = np.full((752, 1024), 60.0, np.float32)  # the floor is not under test
    k = frame_at(cr.plan, t)
    exp = cr.plan.exposure(k)
    row = cr.truth_row(k, exp, 0.0, "")
    a = row["outer_a_px"]
    assert 26 + a < row["outer_cx_px"] < 1020 - a and 2 + a < row["outer_cy_px"] < 750 - a
    img, _ = cr.frame(k)
    lx, ly = row["light_x_px"], row["light_y_px"]
    r = int(min(16, hole_room(row, lx, ly) - 3))
    assert row["light_visible"] and r >= 5
    cx, cy = light_centroid(scan_dn(img), lx, ly, r)
    assert abs(cx - lx) < TOL and abs(cy - ly) < TOL
    ox, oy, ix, iy = annulus_centres(cr, k)
    assert abs(ox - row["outer_cx_px"]) < TOL and abs(oy - row["outer_cy_px"]) < TOL
    assert abs(ix - row["inner_cx_px"]) < TOL and abs(iy - row["inner_cy_px"]) < TOL


def test_tilt_separates_light_from_centre():
    """With tilt the light (3 in behind the base) sits off the hole's centre by parallax."""
    cr = clip_renderer(description(alpha0=14.0), "milliken6")
    k = frame_at(cr.plan, 6.0)
    row = cr.truth_row(k, cr.plan.exposure(k), 0.0, "")
    assert row["alpha_t_deg"] > 10
    off = np.hypot(row["light_x_px"] - row["inner_cx_px"], row["light_y_px"] - row["inner_cy_px"])
    assert off > 1.0


def test_circle_conic_matches_projected_points():
    cr = clip_renderer(description(alpha0=14.0), "mitchel10")
    k = frame_at(cr.plan, 5.0)
    s = cr.body.states([cr.plan.t_mid(k)])
    c = cr.body.base_centre(s)[0]
    cx, cy, a, b, th = base_ellipse(cr.cam, c, s.yb[0], s.zb[0], 7.0)
    ang = np.linspace(0, 2 * np.pi, 50)
    P = c + (7.0 / 12) * (np.cos(ang)[:, None] * s.yb[0] + np.sin(ang)[:, None] * s.zb[0])
    uv = cr.cam.project(P)
    t = np.radians(th)
    du, dv = uv[:, 0] - cx, uv[:, 1] - cy
    x = du * np.cos(t) + dv * np.sin(t)
    y = -du * np.sin(t) + dv * np.cos(t)
    assert np.allclose((x / a) ** 2 + (y / b) ** 2, 1.0, atol=1e-9)
    Cm = circle_conic(cr.cam, c, np.cross(s.yb[0], s.zb[0]), 7.0 / 12)
    assert conic_to_ellipse(-Cm) == pytest.approx(conic_to_ellipse(Cm))
