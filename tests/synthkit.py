"""Helpers for the renderer's tests: descriptions, one-frame renders and measurements of the
annulus and the light that use only the pictures' own levels (no tracker)."""

import math

import numpy as np

from annulus.geometry.conic import circle_conic
from annulus.synth.description import description_from_dict
from annulus.synth.drop import ClipRenderer, make_body, plan_camera
from annulus.synth.scene import IN
from annulus.world import WORLD

WHITE = 255 * WORLD.annulus_reflectance
HOLE = 255 * WORLD.interior_reflectance


def description(seed=3, alpha0=4.0, effect=None, defects="none", bit_depth=16, mb=True,
                model="model3", roll_rps=1.32):
    d = {"drop": {"id": "t", "model": model, "roll_rps": roll_rps, "seed": seed},
         "coefficients": {"Cdyn": -0.10}, "release": {"alpha0_deg": alpha0},
         "film": {"defects": defects, "bit_depth": bit_depth, "motion_blur": mb}}
    if effect:
        d["effect"] = effect
    return description_from_dict(d)


def clip_renderer(desc, profile, window=None):
    body = make_body(desc)
    cp = plan_camera(desc, body, profile, window)
    return ClipRenderer(cp, body, desc)


def frame_at(cp, t):
    """The film frame whose stamp is nearest t."""
    return int(round((t - cp.t_start_s) * cp.fps - 0.25))


def conic_inside(cr, k, radius_in):
    """Mask of pixel centres inside the true image of the base circle of this radius."""
    exp = cr.plan.exposure(k)
    s = cr.body.states([exp.t_mid])
    c = cr.body.base_centre(s)[0]
    Cm = circle_conic(cr.cam, c, np.cross(s.yb[0], s.zb[0]), radius_in * IN)
    v, u = np.mgrid[0:cr.cam.height, 0:cr.cam.width]
    X = np.stack([u, v, np.ones_like(u)], -1).astype(float)
    q = np.einsum("...i,ij,...j->...", X, Cm, X)
    uc, vc = cr.cam.project(c)
    sign = np.sign(q[int(round(vc)), int(round(uc))])
    return q * sign > 0


def annulus_centres(cr, k, bg=60.0):
    """Centres of the outer and inner ellipses from area moments of the rendered coverage,
    on a uniform background `bg` and without the light: the outer disc's coverage is 1
    inside r = 6.75 in and (I - bg) / (white - bg) outside; the hole's is (white - I) /
    (white - interior) inside r = 4.25 in (both masks lie on flat white)."""
    cr.optics._bg = np.full((cr.cam.height, cr.cam.width), bg, np.float32)
    img = cr.optics.picture(cr.plan.exposure(k), light=False, lamp=False).astype(float)
    v, u = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    disc = np.where(conic_inside(cr, k, 6.75), 1.0, np.clip((img - bg) / (WHITE - bg), 0, 1))
    hole = np.where(conic_inside(cr, k, 4.25), np.clip((WHITE - img) / (WHITE - HOLE), 0, 1),
                    0.0)
    return ((disc * u).sum() / disc.sum(), (disc * v).sum() / disc.sum(),
            (hole * u).sum() / hole.sum(), (hole * v).sum() / hole.sum())


def light_centroid(img, x, y, r):
    """Intensity-weighted centroid, interior level subtracted, over a disc of radius r about
    (x, y) (which must lie inside the hole)."""
    u0, v0 = int(round(x)), int(round(y))
    vv, uu = np.mgrid[v0 - r:v0 + r + 1, u0 - r:u0 + r + 1]
    w = img[v0 - r:v0 + r + 1, u0 - r:u0 + r + 1] - HOLE
    w = w * ((uu - x) ** 2 + (vv - y) ** 2 <= r * r)
    return (w * uu).sum() / w.sum(), (w * vv).sum() / w.sum()


def scan_dn(img):
    """A scanned frame in 8-bit DN units (16-bit divided by 257)."""
    return img.astype(float) / (257.0 if img.dtype == np.uint16 else 1.0)


def box_mean(img, box):
    x0, y0, x1, y1 = box
    return float(scan_dn(img)[y0:y1, x0:x1].mean())


def hole_room(row, x, y):
    """Pixels from (x, y) to the inner ellipse's edge (a lower bound: its minor axis)."""
    return row["inner_b_px"] - math.hypot(x - row["inner_cx_px"], y - row["inner_cy_px"])
