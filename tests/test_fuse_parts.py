"""Fusion's parts on synthetic inputs of known answer: the drag-model trajectory, the camera
consensus check and combination, the clock check, the paper's rates and Eq. (2)."""

import math

import numpy as np
import pandas as pd
import pytest

from annulus.fuse.axes import axis_of, local_fit, tilt_of
from annulus.fuse.consensus import check_cameras, combine, error_scales
from annulus.fuse.paper import paper_quantities
from annulus.fuse.timeline import check_clocks
from annulus.fuse.trajectory import HeightTrack, distance, fit_trajectory, speed
from annulus.physics.closed_form import closed_form
from annulus.track.clock import Clock
from annulus.track.run import ClipTrack
from annulus.track.side.silhouette import Station
from annulus.world.registry import WORLD, camera_profile, model

VT, T0 = 64.5, 0.004


def _station(p, t, rng, sz=0.005, sv=0.01):
    return Station(p, t, 466.0 - float(distance(t, VT, T0)) + rng.normal(0, sz), sz,
                   -float(speed(t, VT, T0)), float(speed(t, VT, T0)) + rng.normal(0, sv), sv,
                   30.0, 30.0, 90, 0)


def _heights(p, eps, rng, t0=1.5, cam_z=472.0):
    t = np.arange(t0, 8.4, 0.01)
    z = 466.0 - distance(t, VT, T0)
    zm = cam_z - (cam_z - z) * (1 + eps) + rng.normal(0, 0.2, len(t))
    return HeightTrack(p, t, zm, cam_z)


def test_closed_form_fall_matches_paper_fig1():
    # Fig. 1: 110 ft dropped and ~88-91 % of terminal speed 3 s after release
    assert distance(3.0, 65.0, 0.0) == pytest.approx(110, abs=4)
    assert speed(3.0, 65.0, 0.0) / 65.0 == pytest.approx(0.90, abs=0.02)
    t = np.linspace(0.5, 8, 50)
    v_num = np.gradient(distance(t, VT, 0.0), t)
    assert np.allclose(v_num[1:-1], speed(t, VT, 0.0)[1:-1], rtol=2e-3)


def test_trajectory_fit_recovers_fall_and_range_scales():
    rng = np.random.default_rng(4)
    st = [_station("side356", 3.0, rng), _station("side154", 6.2, rng)]
    tr = [_heights("a", 0.002, rng), _heights("b", -0.003, rng), _heights("c", 0.0, rng)]
    f = fit_trajectory(st, tr, 466.0)
    assert f.vt_fps == pytest.approx(VT, rel=2e-4)
    assert f.t0_s == pytest.approx(T0, abs=2e-3)
    t = np.arange(0, 8.5, 0.1)
    assert np.max(np.abs(f.distance(t) - distance(t, VT, T0))) < 0.05
    assert f.range_scale["a"] == pytest.approx(0.002, abs=4e-4)
    assert f.range_scale["b"] == pytest.approx(-0.003, abs=4e-4)
    assert np.all(f.sigma_speed(t[t > 1]) > 0)
    # top heights alone (no stations): the scale is not free, the fit still runs and says so
    f2 = fit_trajectory([], [_heights("c", 0.0, rng)], 466.0)
    assert f2.vt_fps == pytest.approx(VT, rel=2e-3)
    assert f2.notes


def _precessing_tilt(t, amp_deg=6.0, rps=0.5):
    a = math.radians(amp_deg) * np.exp(2j * math.pi * rps * t)
    return np.column_stack([np.tan(np.abs(a)) * np.cos(np.angle(a)),
                            np.tan(np.abs(a)) * np.sin(np.angle(a))])


@pytest.mark.parametrize("bad,offset_deg", [(None, 0.0), ("c2", 1.0), ("c0", 0.6)])
def test_consensus_flags_the_offset_camera(bad, offset_deg):
    rng = np.random.default_rng(7)
    t = np.arange(2.0, 8.0, 0.01)
    truth = _precessing_tilt(t)
    tilts = {}
    for c in ("c0", "c1", "c2", "c3"):
        # white noise plus a slow wander, as real cameras have
        slow = 0.0005 * np.column_stack([np.sin(1.3 * t + hash(c) % 7), np.cos(0.9 * t)])
        tilts[c] = truth + rng.normal(0, 0.0008, truth.shape) + slow
    if bad:
        az = math.radians(40)
        tilts[bad] = tilts[bad] + math.radians(offset_deg) * np.array([math.cos(az),
                                                                       math.sin(az)])
    kept, rep = check_cameras(t, tilts)
    if bad is None:
        assert kept == ["c0", "c1", "c2", "c3"]
        assert all(not b.excluded for b in rep.values())
    else:
        assert bad not in kept and len(kept) == 3
        assert rep[bad].excluded
        assert rep[bad].offset_deg == pytest.approx(offset_deg, abs=0.05)
        assert rep[bad].offset_az_deg == pytest.approx(40, abs=5)
        assert rep[bad].significance > 10
        assert all(not rep[c].excluded for c in kept)


def test_two_cameras_that_disagree_are_reported_not_dropped():
    t = np.arange(2.0, 6.0, 0.01)
    rng = np.random.default_rng(1)
    a = _precessing_tilt(t) + rng.normal(0, 0.0005, (len(t), 2))
    b = a + math.radians(1.0) * np.array([1.0, 0.0]) + rng.normal(0, 0.0005, (len(t), 2))
    kept, rep = check_cameras(t, {"a": a, "b": b})
    assert kept == ["a", "b"]
    assert "cannot tell" in rep["a"].reason or "cannot tell" in rep["b"].reason


def test_combine_rejects_an_outlying_camera_and_weights_by_error():
    n = 50
    v = {c: np.zeros((n, 2)) for c in "abcd"}
    s = {c: np.full(n, 0.01) for c in "abcd"}
    v["d"][10] = [0.5, 0.0]          # one wild value
    v["c"][:] = 0.004                # a camera off by less than its error
    s["c"][:] = 0.02
    m, sig, used = combine(v, s)
    assert used[10] == 3 and abs(m[10, 0]) < 0.003
    assert np.all(used[np.arange(n) != 10] == 4)
    w = np.array([1, 1, 0.25, 1]) / 3.25
    assert m[0, 0] == pytest.approx(w[2] * 0.004)
    assert sig[0] == pytest.approx(0.01 / math.sqrt(3.25))


def test_error_scales_find_the_noisier_camera():
    rng = np.random.default_rng(3)
    t = np.arange(0, 3, 0.01)
    v = {c: rng.normal(0, s, (len(t), 2)) for c, s in (("a", 0.01), ("b", 0.01), ("c", 0.04))}
    stated = {c: np.full(len(t), 0.01) for c in v}
    eff = error_scales(t, v, stated)
    assert np.median(eff["c"]) == pytest.approx(0.04, rel=0.2)
    assert np.median(eff["a"]) == pytest.approx(0.01, rel=0.3)


def test_local_fit_and_tilt_coordinates():
    t = np.sort(np.random.default_rng(0).uniform(0, 1, 200))
    y = 1 + 2 * t + 3 * t ** 2
    g = np.array([0.3, 0.5])
    val, sig, slope, _ = local_fit(t, y, np.full(len(t), 0.01), g, 0.05)
    assert np.all(sig > 0)
    assert np.allclose(val, 1 + 2 * g + 3 * g ** 2, atol=1e-9)
    assert np.allclose(slope, 2 + 6 * g, atol=1e-6)
    xb = axis_of(np.array([[0.1, -0.05]]))
    assert np.allclose(tilt_of(xb), [[0.1, -0.05]])
    assert xb[0, 2] < 0 and np.isclose(np.linalg.norm(xb), 1.0)


def _top_track(profile, t, z, shift=0.0):
    spec = camera_profile(profile)
    tab = pd.DataFrame({"frame": np.arange(len(t)), "t_s": t + shift, "status": "ok",
                        "base_z_ft": z + model("model3").cg_to_base_ft})
    lamp = math.nan if shift else 0.0
    return ClipTrack(tab, Clock(-5.0, 100.0, 1e-6, 1e-5, lamp, 80), spec, ())


def test_clock_check_moves_a_camera_by_whole_timing_periods():
    rng = np.random.default_rng(2)
    t = np.arange(2.0, 8.0, 0.0101)
    z = 466.0 - distance(t, VT, 0.0)
    tracks = {p: _top_track(p, t, z + rng.normal(0, 0.2, len(t)), 0.3 if p == "mitchel10"
                            else 0.0) for p in ("mitchel6", "mitchel10", "milliken6")}
    out, checks = check_clocks(tracks, model("model3"))
    assert checks["mitchel10"].shift_s == pytest.approx(-0.3)
    assert checks["mitchel10"].offset_ms == pytest.approx(300, abs=15)
    assert np.allclose(out["mitchel10"].table.t_s, t)
    assert checks["mitchel6"].shift_s == 0.0 and abs(checks["mitchel6"].offset_ms) < 5


def test_paper_rates_and_eq2_round_trip():
    m = model("model3")
    p = 2 * math.pi * 1.32
    cf = closed_form(m, p, -0.10, V_fps=64.0)
    t = np.arange(2.0, 8.5, 0.01)
    x = 64.0 * t - 60.0
    phase = np.degrees(-cf.phi2 * x) + np.random.default_rng(5).normal(0, 0.3, len(t))
    fused = pd.DataFrame({"t_s": t, "x_ft": x, "speed_fps": 64.0, "alpha_t_deg": 6.0,
                          "phase_deg": (phase + 180) % 360 - 180, "p_rps": 1.32})
    q = paper_quantities(fused, m, WORLD.density_slug_ft3, 3.0)
    assert q.phi2_rad_ft == pytest.approx(cf.phi2, rel=1e-3)
    assert q.precession_rps == pytest.approx(-cf.phi2 * 64.0 / (2 * math.pi), rel=1e-3)
    assert q.roll_rps == pytest.approx(1.32)
    assert q.cmalpha_eq2 == pytest.approx(m.Cmalpha, rel=3e-3)
    assert q.cmalpha_eq2_paper == pytest.approx(m.Cmalpha, rel=3e-3)
    assert 0 < q.sigma_phi2_rad_ft < 1e-3
