"""Side cameras: the silhouette's outline and moments, the reader on drawn pictures of known
geometry, and on the project's rendered clips against the renderer's truth (clock, gate
weave, c.g. height, station speed), through the annulus-track command too."""

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from annulus.cli.track import main as track_main
from annulus.footage.sidecar import read_sidecar
from annulus.geometry.camera import Camera
from annulus.geometry.silhouette import clip_rect, moments, outline
from annulus.pipeline.drop import track_clip
from annulus.synth.description import load_description
from annulus.synth.drop import ClipRenderer, plan_drop, render_drop, side_view_interval
from annulus.synth.scene import SideLook, surface_points_body
from annulus.track.side.measure import measure_side
from annulus.track.side.silhouette import (
    SIDE_COLUMNS,
    measure_silhouette,
    place_cg,
    place_cg_edges,
    side_geometry,
    station,
)
from annulus.track.weave import reference
from annulus.world.registry import camera_profile, model

ROOT = Path(__file__).resolve().parents[1]
M3 = model("model3")


def test_polygon_moments_and_clipping():
    sq = np.array([[0, 0], [4, 0], [4, 2], [0, 2]], float)
    assert moments(sq) == pytest.approx((8.0, 2.0, 1.0))
    half = clip_rect(sq, -1, 2, -1, 5)
    assert moments(half) == pytest.approx((4.0, 1.0, 1.0))
    assert len(clip_rect(sq, 5, 6, 0, 1)) == 0


def test_outline_of_an_upright_body_is_symmetric_and_sized():
    cam = Camera.from_spec(camera_profile("side356"))
    cg = np.array([0.0, 0.0, 356.0])
    poly = outline(cam, M3, cg, np.array([0.0, 0.0, -1.0]))
    _, cu, cv = moments(poly)
    u_cg, v_cg = cam.project(cg)
    assert cu == pytest.approx(u_cg, abs=1e-3)      # the view's mirror symmetry
    width = np.ptp(poly[:, 0])
    assert width == pytest.approx(cam.f_px * M3.d_ft / 30.0, rel=0.01)
    # seen edge-on the base plane is the top edge; the wide base pulls the area's centroid
    # to within a pixel of the c.g. (which lies 0.19 d behind the nose)
    scale = cam.f_px / 30.0
    assert poly[:, 1].min() == pytest.approx(v_cg - M3.cg_to_base_ft * scale, abs=0.15)
    assert 0 < cv - v_cg < 1.5


def _draw(cam, cg, xb, v_fps, fps, rng, wall=153.0, grain=3.0, blur=1.0, cut_top=False):
    """A side frame: the silhouette (coverage averaged over the open shutter) on a vignetted,
    textured wall, lens blur and grain; 8-bit like a scan."""
    h, w = cam.height, cam.width
    S = 8
    cov = np.zeros((h, w), np.float32)
    n = 9
    for k in range(n):
        P = cg + np.array([0, 0, -v_fps * (k / (n - 1) - 0.5) * 0.5 / fps])
        poly = outline(cam, M3, P, xb)
        q = (poly + 0.5) * S - 0.5
        x0, y0 = int(q[:, 0].min() // S) - 2, int(q[:, 1].min() // S) - 2
        x1, y1 = int(q[:, 0].max() // S) + 3, int(q[:, 1].max() // S) + 3
        lay = np.zeros(((y1 - y0) * S, (x1 - x0) * S), np.uint8)
        pts = np.round((q - [x0 * S, y0 * S]) * 16).astype(np.int32)
        cv2.fillConvexPoly(lay, pts, 1, lineType=cv2.LINE_8, shift=4)
        c = lay.reshape(y1 - y0, S, x1 - x0, S).mean(axis=(1, 3))
        ya, yb, xa, xb_ = max(y0, 0), min(y1, h), max(x0, 0), min(x1, w)
        cov[ya:yb, xa:xb_] += c[ya - y0:yb - y0, xa - x0:xb_ - x0] / n
    vv, uu = np.mgrid[0:h, 0:w]
    vig = 1 - 0.1 * ((uu - 524) ** 2 + (vv - 376) ** 2) / (524 ** 2 + 376 ** 2)
    tex = 1 + 0.02 * np.sin(uu / 23.0) * np.cos(vv / 31.0)
    wall_img = wall * vig * tex
    sil = wall / 6 * vig
    img = wall_img + cov * (sil - wall_img)
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), blur)
    img[:, :24] = 12.0
    img += grain * np.sqrt(np.maximum(img, 0) / 255) * rng.standard_normal(img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.float32)


@pytest.mark.parametrize("dz,dy,tilt_deg", [(0.0, 0.0, 0.0), (5.5, -0.8, 6.0), (-6.0, 0.6, 9.0),
                                            (2.0, 1.5, 3.0)])
def test_reader_recovers_the_cg_of_a_drawn_silhouette(dz, dy, tilt_deg):
    rng = np.random.default_rng(abs(int(10 * dz + 100 * dy + tilt_deg)))
    spec = camera_profile("side356")
    cam = Camera.from_spec(spec)
    cg = np.array([0.0, dy, 356.0 + dz])
    th = math.radians(tilt_deg)
    xb = np.array([math.sin(th) * 0.6, math.sin(th) * 0.8, -math.cos(th)])
    img = _draw(cam, cg, xb, 60.0, 400.0, rng)
    s = measure_silhouette(img, spec.intrinsics.picture_columns)
    assert s.status == "ok"
    res = place_cg(cam, M3, s.cu_px, s.cv_px, np.array([0.0, 0.0, 0.0]), xb)
    P, area, _ = res
    # the plane through the drop line is where the c.g. is (x = 0 here)
    assert P[2] == pytest.approx(cg[2], abs=0.004)
    assert P[1] == pytest.approx(cg[1], abs=0.004)
    assert s.area_px == pytest.approx(area, rel=0.03)
    assert 0 < s.sig_cv_px < 0.05
    # the same from the silhouette's edges, the outline only carrying them to the c.g.
    Pe = place_cg_edges(cam, M3, (s.edge_u_px, s.edge_v_px), (s.cu_px, s.cv_px),
                        s.edge_band_px, np.zeros(3), xb, P)
    assert Pe[2] == pytest.approx(cg[2], abs=0.004)
    assert Pe[1] == pytest.approx(cg[1], abs=0.008)


def test_silhouette_edges_do_not_move_with_the_blur():
    """The edges are 50 % crossings between levels measured around and inside the model:
    a wider lens blur (WORLD.md: 0.6-1.2 px) leaves them where they were."""
    spec = camera_profile("side356")
    cam = Camera.from_spec(spec)
    cg = np.array([0.0, 0.3, 352.0])
    th = math.radians(5.0)
    xb = np.array([math.sin(th), 0.0, -math.cos(th)])
    e = []
    for blur in (0.6, 1.2):
        img = _draw(cam, cg, xb, 60.0, 400.0, np.random.default_rng(7), blur=blur)
        s = measure_silhouette(img, spec.intrinsics.picture_columns)
        e.append((s.edge_u_px, s.edge_v_px))
    assert np.all(np.isfinite(e))
    assert np.abs(np.subtract(*e)).max() < 0.03


def test_reader_statuses_on_empty_cut_and_splice_frames():
    spec = camera_profile("side356")
    cam = Camera.from_spec(spec)
    rng = np.random.default_rng(0)
    empty = _draw(cam, np.array([0.0, 0.0, 400.0]), np.array([0, 0, -1.0]), 60.0, 400.0, rng)
    assert measure_silhouette(empty, spec.intrinsics.picture_columns).status == "no_model"
    # a speck of dust is not the model
    cv2.circle(empty, (300, 300), 3, 15.0, -1)
    assert measure_silhouette(empty, spec.intrinsics.picture_columns).status == "no_model"
    top = np.array([0.0, 0.0, 356.0 + 376.0 / cam.f_px * 30.0 + 0.05])
    cut = _draw(cam, top, np.array([0, 0, -1.0]), 60.0, 400.0, rng)
    s = measure_silhouette(cut, spec.intrinsics.picture_columns)
    assert s.status == "partial"
    rect = (23.5, 1023.5, -0.5, cam.height - 0.5)
    P, _, _ = place_cg(cam, M3, s.cu_px, s.cv_px, np.zeros(3), np.array([0, 0, -1.0]), rect)
    assert P[2] == pytest.approx(top[2], abs=0.05)  # partial frames: a few hundredths
    black = np.zeros((cam.height, cam.width), np.float32)
    assert measure_silhouette(black, spec.intrinsics.picture_columns).status == "damaged"
    assert measure_silhouette(black + 255, spec.intrinsics.picture_columns).status == "damaged"


# ---------------------------------------------------------------- rendered clips


@pytest.fixture(scope="module")
def side_render(tmp_path_factory):
    out = tmp_path_factory.mktemp("side")
    d = load_description(ROOT / "pipelines" / "drop16.toml")
    d = replace(d, effect="none", effect_params=(), seed=16).with_film(defects="random")
    render_drop(plan_drop(d, ["side356"], (2.9, 3.1)), out, workers=2, progress=False)
    clip = out / "clips" / "side356"
    res, _ = track_clip(clip, read_sidecar(clip), d.model, workers=2, progress=False)
    return out, d, res


@pytest.mark.slow
def test_side_clip_clock_weave_and_statuses(side_render):
    out, _, res = side_render
    truth = pd.read_csv(out / "truth" / "side356.csv")
    m = res.table.merge(truth, on="frame", suffixes=("", "_true"))
    assert list(res.table.columns[:len(SIDE_COLUMNS)]) == SIDE_COLUMNS
    assert np.nanmax(np.abs(m.t_s - m.t_s_true)) < 5e-4
    fps = tomllib.loads((out / "truth" / "side356.toml").read_text())["fps_true"]
    assert res.clock.fps == pytest.approx(fps, rel=2e-5)
    assert abs(res.clock.release_lamp_t_s) < 1.5 / fps
    st = m.status.value_counts()
    assert st["ok"] >= 60 and st["release_segment"] > 300
    assert (m[m.damaged.fillna("") != ""].status == "damaged").all()
    ok = m[m.status == "ok"]
    # the weave is read against the first frame, whose own weave stays as a constant
    e = ok.weave_dy_px - ok.weave_dy_px_true
    assert abs(e.mean()) < 1.5 and e.std() < 0.15
    assert (ok.weave_dx_px - ok.weave_dx_px_true).std() < 0.15
    # the window lies inside the pass: the silhouette is never cut by the picture's edge
    assert not (m.status == "partial").any()


@pytest.mark.slow
def test_side_clip_heights_and_station_speed_against_truth(side_render):
    out, d, res = side_render
    traj = pd.read_csv(out / "truth" / "trajectory.csv")
    t = traj.t_s.to_numpy()
    ok = res.table[res.table.status == "ok"]
    # drop line's plane, axis vertical: heights within 0.1 ft, speed within 2 %
    zt = np.interp(ok.t_s, t, traj.z_ft)
    assert np.max(np.abs(ok.z_ft - zt)) < 0.1
    st = station(res.table, "side356")
    v = float(np.interp(st.t_s, t, traj.speed_fps))
    assert abs(st.speed_fps / v - 1) < 0.02
    # with the lateral position and the axis where they really are, the speed is exact
    # to 0.05 % and the heights to 0.02 ft
    from annulus.physics.sixdof import simulate

    sim = simulate(d.sim_params())

    def lateral(tt):
        return float(np.interp(tt, t, traj.x_ft)), float(np.interp(tt, t, traj.y_ft))

    def axis(tt):
        return sim.states_at(np.array([tt]))[2][0][:, 0]

    spec = res.spec
    g = side_geometry(res.table, Camera.from_spec(spec), d.model,
                      spec.intrinsics.picture_columns, lateral, axis)
    gok = g[g.status == "ok"]
    assert np.max(np.abs(gok.z_ft - np.interp(gok.t_s, t, traj.z_ft))) < 0.02
    st2 = station(g, "side356")
    assert abs(st2.speed_fps / v - 1) < 5e-4
    assert st2.sigma_speed_fps / v < 5e-4
    # and from the silhouette's edges (the clip's own clock and gate weave)
    assert np.max(np.abs(gok.z_edge_ft - np.interp(gok.t_s, t, traj.z_ft))) < 0.03
    assert abs(st2.edge_speed_fps / v - 1) < 5e-4
    # the silhouette's size says how far it is, to about 1 %
    assert st2.depth_area_ft == pytest.approx(st2.depth_ft, rel=0.015)


@pytest.mark.slow
def test_annulus_track_reads_a_side_clip(side_render, tmp_path, capsys):
    out, _, res = side_render
    csv = tmp_path / "side.csv"
    assert track_main([str(out / "clips" / "side356"), "--out", str(csv), "--workers", "1"]) == 0
    tab = pd.read_csv(csv)
    assert list(tab.columns[:len(SIDE_COLUMNS)]) == SIDE_COLUMNS
    assert (tab.status == "ok").sum() == (res.table.status == "ok").sum()
    assert "station at t =" in capsys.readouterr().err


# ---------------------------------------------------------------- footage unlike the reader's


def test_side_look_changes_only_what_it_names():
    assert np.array_equal(surface_points_body(M3), surface_points_body(M3, look=SideLook()))
    pts = surface_points_body(M3, look=SideLook(base_radius_in=0.02, nose_to_base_in=-0.02))
    rho = np.hypot(pts[:, 1], pts[:, 2]) * 12
    assert rho.max() - np.hypot(*surface_points_body(M3)[:, 1:].T).max() * 12 == \
        pytest.approx(0.02, abs=1e-9)
    assert pts[:, 0].max() * 12 == pytest.approx(M3.nose_to_base_in - 0.02, abs=1e-9)
    assert pts[:, 0].min() == 0.0                # the base plane stays where the bench puts it


def _read_pass(desc, profile, span):
    """The middle `span` of a side camera's pass, rendered in memory and read frame by frame
    with the tracker's reader (gate weave against the first release frame); the c.g. placed
    with the true lateral position and axis at the true stamps. (geometry table, trajectory)"""
    plan0 = plan_drop(desc, [profile])
    a, b = side_view_interval(plan0.cameras[0].true, plan0.body)
    mid, half = 0.5 * (a + b), 0.5 * span * (b - a)
    plan = plan_drop(desc, [profile], (mid - half, mid + half))
    cp = plan.cameras[0]
    cr = ClipRenderer(cp, plan.body, desc)
    intr = cp.stated.intrinsics
    ref = reference(cr.frame(int(cp.release_frames[0]))[0].astype(np.float32),
                    intr.picture_columns, intr.principal_point_px, texture="wall")
    rows = []
    for k in cp.frames[len(cp.release_frames):]:
        img, tr = cr.frame(int(k))
        if tr["damaged"]:
            continue
        cols, status = measure_side(img.astype(np.float32), intr.picture_columns, ref,
                                    intr.principal_point_px)
        rows.append({"frame": int(k), "t_s": tr["t_s"], "status": status, **cols})
    traj = plan.body.traj

    def lateral(tt):
        return tuple(traj.states_at(np.array([tt]))[0][0, :2])

    def axis(tt):
        return traj.states_at(np.array([tt]))[2][0][:, 0]

    g = side_geometry(pd.DataFrame(rows), Camera.from_spec(cp.stated), desc.model,
                      intr.picture_columns, lateral, axis)
    return g, traj


TOL = 0.02  # in: a careful machinist's tolerance on the outline
SLANT_DEG = math.degrees(TOL / ((7.0 - 1.75) / math.sin(math.radians(60.0))))


@pytest.mark.slow
@pytest.mark.parametrize("mid,profile,seed,look", [
    ("model3", "side356", 31, SideLook(TOL, -TOL, SLANT_DEG, TOL, -TOL, edge_soft_px=0.5,
                                       lens_sigma_px=1.2)),
    ("model3", "side154", 32, SideLook(-TOL, TOL, -SLANT_DEG, -TOL, TOL, edge_gamma=1.4,
                                       lens_sigma_px=0.6, wall_texture=0.3)),
    ("model1", "side356", 33, SideLook(-TOL, -TOL, 0.0, TOL, TOL, edge_soft_px=0.3,
                                       edge_gamma=0.7, lens_sigma_px=1.0,
                                       vignette_after_weave=True)),
])
def test_side_speed_and_heights_on_footage_unlike_the_readers_outline(mid, profile, seed, look):
    """The outline off by the tolerance everywhere at once (a sharp edge rounded by it), an
    edge drawn as another profile (a logistic ramp, a gamma on the coverage), lens blur at
    both ends of WORLD.md's range, motion blur, a fainter wall, vignetting that the gate
    weave does not move: the station speed stays within 0.05 % of the truth (the fall
    channel's budget is 0.1 %) and the heights within 0.05 ft."""
    d = load_description(ROOT / "pipelines" / "drop16.toml")
    d = replace(d, model=model(mid), effect="none", effect_params=(), seed=seed,
                side_look=look)
    g, traj = _read_pass(d, profile, 0.6)
    ok = g[g.status == "ok"]
    assert len(ok) > 35
    r = traj.states_at(ok.t_s.to_numpy())[0]
    assert np.max(np.abs(ok.z_ft - r[:, 2])) < 0.05
    st = station(g, profile)
    rs, vs, _, _ = traj.states_at(np.array([st.t_s]))
    assert abs(st.speed_fps / np.linalg.norm(vs[0]) - 1) < 5e-4
    assert abs(st.z_ft - rs[0, 2]) < 0.03
    # the heights placed from the silhouette's edges agree, and so does their speed
    assert np.isfinite(ok.z_edge_ft).mean() > 0.9
    assert np.nanmax(np.abs(ok.z_edge_ft - r[:, 2])) < 0.05
    assert abs(st.edge_speed_fps / np.linalg.norm(vs[0]) - 1) < 5e-4


@pytest.mark.parametrize("profile,tilt_deg", [("side356", 0.0), ("side356", 8.0),
                                              ("side154", 4.0)])
def test_a_placement_steps_outline_is_the_full_hulls(profile, tilt_deg):
    """The placement's steps take each hull over the last one's vertices and their
    neighbours: along steps of up to half a pixel, and after a jump of 0.05 ft, the polygon
    is the full hull's, vertex for vertex."""
    from annulus.track.side.silhouette import outline_steps

    cam = Camera.from_spec(camera_profile(profile))
    th = math.radians(tilt_deg)
    xb = np.array([math.sin(th) * 0.6, math.sin(th) * 0.8, -math.cos(th)])
    P = np.array([0.3, -0.4, float(profile[4:]) + 1.0])
    shape = outline_steps(cam, M3, xb)
    for step in [0.0, 0.002, -0.001, 0.004, 0.05, -0.003]:
        P = P + step * np.array([0.3, 1.0, -0.7])
        assert np.array_equal(shape(P), outline(cam, M3, P, xb))


def test_the_walls_level_on_a_grid_is_its_quadratic_and_the_weighted_fit_the_subsets():
    """`WallLevel.grid` (term by term on the rows and columns) is the quadratic evaluated
    pixel by pixel, and `_robust_fit` over the points `use` (weights) is the fit of those
    points alone, down to the rejection: a dark blob of outliers among them is left out."""
    from annulus.track.side.silhouette import WallLevel, _robust_fit, _terms

    rng = np.random.default_rng(3)
    coef = np.array([150.0, -20.0, 12.0, 30.0, -8.0, 25.0])
    lev = WallLevel(coef, 1.0 / 800)
    vv, uu = np.mgrid[40:90, 300:380]
    direct = (coef @ _terms(uu.ravel() / 800.0, vv.ravel() / 800.0, 2)).reshape(uu.shape)
    assert np.allclose(lev.grid(300, 380, 40, 90), direct, rtol=0, atol=1e-10)

    u, v = rng.uniform(0, 1, 3000), rng.uniform(0, 1, 3000)
    T = _terms(u, v, 2)
    y = coef @ T + rng.normal(0, 0.5, u.size)
    y[:200] -= 60.0                       # the model's blocks
    use = rng.uniform(size=u.size) < 0.7  # what the caller lets in
    c, s = _robust_fit(T, y, use)
    c_sub, s_sub = _robust_fit(T[:, use], y[use])
    assert np.allclose(c, c_sub, rtol=0, atol=1e-9) and abs(s - s_sub) < 1e-12
    assert np.allclose(c, coef, atol=2.0) and abs(s / 0.5 - 1) < 0.1


@pytest.mark.parametrize("profile,tilt_deg,cut", [("side356", 0.0, False),
                                                  ("side154", 6.0, False),
                                                  ("side356", 3.0, True),
                                                  ("side154", 0.0, True)])
def test_a_placement_finds_the_cg_within_its_tolerance(profile, tilt_deg, cut):
    """Placed from its outline's centroid in the plane through it, the c.g.'s image comes
    back within PLACE_TOL_PX of the truth, on a whole outline and on one the picture's top
    edge cuts through its upper third (there the centroid follows the c.g. by about 0.4
    only: the plain fixed-point step's 6 steps had left 0.2 px); and from the outline's
    edges as `silhouette_edges` would give them."""
    from annulus.track.side.silhouette import PLACE_TOL_PX, outline_edges

    cam = Camera.from_spec(camera_profile(profile))
    th = math.radians(tilt_deg)
    xb = np.array([math.sin(th) * 0.6, math.sin(th) * 0.8, -math.cos(th)])
    P = np.array([0.3, -0.4, float(profile[4:]) + 1.0])
    poly = outline(cam, M3, P, xb)
    rect = None
    if cut:
        v0 = float(poly[:, 1].min() + 0.3 * np.ptp(poly[:, 1]))
        rect, poly = (-1e9, 1e9, v0, 1e9), clip_rect(poly, -1e9, 1e9, v0, 1e9)
    _, cu, cv = moments(poly)
    placed = place_cg(cam, M3, cu, cv, P, xb, rect)
    assert placed is not None
    assert np.linalg.norm(placed[2] - cam.project(P)) < PLACE_TOL_PX
    if cut:
        return
    ub, band = cu, 0.3 * float(np.ptp(poly[:, 0]))
    edges = outline_edges(poly, ub, band, cv)
    start = P + np.array([0.0, 0.0, 0.01])   # 0.01 ft above: where the centroid put it
    Pe = place_cg_edges(cam, M3, edges, (ub, cv), band, P, xb, start)
    assert np.linalg.norm(cam.project(Pe) - cam.project(P)) < PLACE_TOL_PX
