"""Footage as WORLD.md describes it, per camera plan and per frame (no whole clips): clocks
within 3 % of nominal and starting 5-10 s before release, the segments, per-drop poses,
damaged frames, the render-only effects and the side cameras' silhouette."""

import math

import cv2
import numpy as np
import pytest

from annulus.geometry.camera import Camera
from annulus.synth.drop import make_body, plan_camera, plan_drop
from annulus.world import camera_profile, camera_profiles
from synthkit import clip_renderer, description, frame_at, scan_dn


@pytest.mark.parametrize("seed", range(6))
def test_clocks_segments_and_poses(seed):
    d = description(seed=seed, defects="random")
    plan = plan_drop(d)
    for cp in plan.cameras:
        nom = camera_profile(cp.profile).intrinsics.nominal_fps
        assert abs(cp.fps / nom - 1) < 0.03
        assert -10 <= cp.t_start_s <= -5
        rel, data = cp.release_frames, cp.data_frames
        assert np.all(np.abs(cp.t_mid(rel)) <= 0.5) and abs(cp.t_mid(rel[0]) + 0.5) <= 1.0 / cp.fps
        assert len(data) and data[0] > rel[-1] + 1  # a gap in frame numbers
        td = cp.t_mid(data)
        if cp.kind == "top":
            assert td[0] >= 1.0 and td[0] - 1.0 < 1.1 / cp.fps
            assert td[-1] <= plan.body.t_net_s and plan.body.t_net_s - td[-1] < 1.1 / cp.fps
        else:
            assert 0.1 < td[-1] - td[0] < 0.5
        # the sidecar's pose is the default moved a little; the picture uses it unchanged
        p0, p1 = camera_profile(cp.profile).pose, cp.stated.pose
        assert np.all(np.abs(np.subtract(p1.position_ft, p0.position_ft)) <= 0.3)
        assert np.all(np.abs(np.subtract(p1.look_at_ft, p0.look_at_ft)) <= 0.5)
        assert cp.true == cp.stated


def test_release_and_timing_lamps_per_frame():
    """The release lamp's flux is the fraction of the exposure before t = 0; the timing box
    reads 12 + 228 overlap / exposure."""
    cr = clip_renderer(description(defects="none", bit_depth=8), "mitchel6")
    cp = cr.plan
    k0 = int(math.floor(-cp.t_start_s * cp.fps))  # period containing t = 0
    cam = Camera.from_spec(cp.stated)
    lu, lv = np.round(cam.project(np.asarray(cp.stated.marks.release_lamp_ft))).astype(int)
    flux = {}
    for k in range(k0 - 2, k0 + 3):
        img, row = cr.frame(k)
        patch = scan_dn(img)[lv - 8:lv + 9, lu - 8:lu + 9]
        cr_bg = cr.optics.background[lv - 8:lv + 9, lu - 8:lu + 9]
        flux[k] = (patch - cr_bg).sum()
        box = scan_dn(img)[40:60, 2:22].mean()
        assert box == pytest.approx(12 + 228 * row["timing_overlap_s"] * 2 * cp.fps, abs=0.6)
    full = flux[k0 - 2]
    assert full > 1000 and abs(flux[k0 + 2]) < 30
    exp = cp.exposure(k0)
    frac = min(max(-exp.t_open / (exp.t_close - exp.t_open), 0), 1)
    assert flux[k0] / full == pytest.approx(frac, abs=0.02)
    assert flux[k0 + 1] / full == pytest.approx(0.0, abs=0.02)
    if frac < 1:  # released while the shutter was open: t = 0 to a fraction of the frame
        t0 = exp.t_open + flux[k0] / full * (exp.t_close - exp.t_open)
        assert abs(t0) < 2e-4
    else:  # released while it was shut
        assert exp.t_close <= 0 < cp.exposure(k0 + 1).t_open


@pytest.mark.parametrize("seed", [3, 5, 7, 11])
def test_release_lamp_fraction_reads_t0(seed):
    """Whenever t = 0 falls inside an exposure, the lamp's partial flux gives it."""
    cr = clip_renderer(description(seed=seed, defects="none", bit_depth=16), "mitchel10")
    cp = cr.plan
    k0 = int(math.floor(-cp.t_start_s * cp.fps))
    exp = cp.exposure(k0)
    cr.optics._bg = np.full((752, 1024), 50.0, np.float32)
    imgs = [scan_dn(cr.frame(k)[0]) - 50.0 for k in (k0 - 1, k0)]
    lu, lv = np.round(cr.optics.lamp_uv).astype(int)
    full, part = (im[lv - 8:lv + 9, lu - 8:lu + 9].sum() for im in imgs)
    t0 = exp.t_open + part / full * (exp.t_close - exp.t_open)
    if exp.t_close > 0:
        assert abs(t0) < 5e-5
    else:
        assert part / full == pytest.approx(1.0, abs=1e-3)


def test_damaged_frames_in_max():
    cr = clip_renderer(description(defects="max", bit_depth=8), "milliken6")
    dmg = cr.plan.film.damaged
    assert len(dmg) == 2
    for k, kind in dmg:
        img, row = cr.frame(k)
        data = cr.encode(k, img, kind)
        dec = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert row["damaged"] == kind
        if kind == "truncated":
            whole = cr.encode(k, img, "")
            assert len(data) < 0.75 * len(whole) and (dec is None or dec.shape != img.shape)
        else:
            assert np.all(dec == (0 if kind == "black" else 255))
    s = cr.plan.film
    assert (s.lens_sigma_px, s.grain_sigma_dn, s.flicker, s.weave_px, s.weave_deg,
            s.vignette) == (1.2, 4.0, 0.03, 1.5, 0.1, 0.15)


def test_light_offset_moves_only_the_light():
    eff = {"name": "light_offset", "params": {"offset_in": 0.25, "az_deg": 30.0}}
    a = clip_renderer(description(defects="none"), "mitchel10")
    b = clip_renderer(description(defects="none", effect=eff), "mitchel10")
    for cr in (a, b):
        cr.optics._bg = np.full((752, 1024), 60.0, np.float32)
    k = frame_at(a.plan, 4.0)
    ia, ra = a.frame(k)
    ib, rb = b.frame(k)
    for key in ("outer_cx_px", "outer_cy_px", "inner_a_px", "alpha_t_deg", "roll_deg"):
        assert ra[key] == rb[key]
    shift = math.hypot(ra["light_x_px"] - rb["light_x_px"], ra["light_y_px"] - rb["light_y_px"])
    scale = ra["outer_a_px"] / 7.0  # px per inch at the base
    assert shift == pytest.approx(0.25 * scale, rel=0.25)
    diff = np.argwhere(ia != ib)
    mid = np.array([ra["light_y_px"] + rb["light_y_px"], ra["light_x_px"] + rb["light_x_px"]]) / 2
    assert len(diff) and np.max(np.linalg.norm(diff - mid, axis=1)) < 30


def test_camera_pose_error_moves_the_picture_not_the_sidecar():
    eff = {"name": "camera_pose_error", "params": {"deg": 1.0, "az_deg": 40.0,
                                                   "camera_index": 1}}
    d0, d1 = description(), description(effect=eff)
    body = make_body(d0)
    for prof in camera_profiles():
        p0, p1 = plan_camera(d0, body, prof), plan_camera(d1, body, prof)
        assert p1.stated == p0.stated
        if prof != "mitchel10":
            assert p1.true == p1.stated
            continue
        f0, f1 = Camera.from_spec(p1.stated).forward, Camera.from_spec(p1.true).forward
        assert math.degrees(math.acos(np.clip(f0 @ f1, -1, 1))) == pytest.approx(1.0, abs=1e-6)
    cr0, cr1 = clip_renderer(d0, "mitchel10"), clip_renderer(d1, "mitchel10")
    k = frame_at(cr0.plan, 6.0)
    r0 = cr0.truth_row(k, cr0.plan.exposure(k), 0.0, "")
    r1 = cr1.truth_row(k, cr1.plan.exposure(k), 0.0, "")
    moved = math.hypot(r1["base_x_px"] - r0["base_x_px"], r1["base_y_px"] - r0["base_y_px"])
    assert moved == pytest.approx(25400 * math.tan(math.radians(1.0)), rel=0.05)


def test_side_camera_silhouette():
    cr = clip_renderer(description(defects="none", bit_depth=8), "side356")
    cp = cr.plan
    k = int(cp.data_frames[len(cp.data_frames) // 2])
    img, row = cr.frame(k)
    assert row["in_picture"]
    dark = scan_dn(img) < 60
    dark[:, :24] = False  # the film margin
    ys, xs = np.nonzero(dark)
    assert len(xs) > 300  # ~ 14 in x 4 in at 30 ft, f = 1600 px
    assert abs(np.median(xs) - row["base_x_px"]) < 40 and abs(np.median(ys) - row["base_y_px"]) < 40
    pic = scan_dn(img)[:, 24:]
    assert np.percentile(pic, 50) == pytest.approx(153, abs=6)  # the lit wall
