"""Fusion on the project's rendered footage, against the renderer's truth: a short window
around side154's pass (all four overhead cameras and the side camera), the same window with
one overhead camera's real pose 1 deg off its sidecar, and clips missing or cut short.

Whole-drop numbers (alpha_t RMS over t >= 2 s, x(t), precession rate, Eq. (2)) take minutes
of rendering: benchmarks/fusion_accuracy.py."""

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from annulus.footage.sidecar import read_sidecar
from annulus.fuse import FUSED_COLUMNS, fuse_tracks
from annulus.fuse.fuse import write_outputs
from annulus.physics.effects import resolve_params
from annulus.pipeline.drop import fuse_drop, track_clip
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.scene import TOP_ORDER
from annulus.synth.truth import truth_on
from annulus.world.registry import WORLD

ROOT = Path(__file__).resolve().parents[1]
WINDOW = (6.05, 6.35)
CAMS = [*TOP_ORDER, "side154"]
SEED = 5
pytestmark = pytest.mark.slow


def _desc(effect="none", **params):
    d = load_description(ROOT / "pipelines" / "drop16.toml")
    p = tuple(sorted(resolve_params(effect, params).items())) if effect != "none" else ()
    return replace(d, effect=effect, effect_params=p, seed=SEED).with_film(defects="random")


def _track(out, cams, desc):
    tracks = {}
    for c in cams:
        clip = out / "clips" / c
        tracks[c], _ = track_clip(clip, read_sidecar(clip), desc.model, workers=2,
                                  progress=False)
    return tracks


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("fuse")
    d = _desc()
    render_drop(plan_drop(d, CAMS, WINDOW), out, workers=2, progress=False)
    return out, d, _track(out, CAMS, d)


def _alpha_errors(fd, out):
    traj = pd.read_csv(out / "truth" / "trajectory.csv")
    f = fd.table[np.isfinite(fd.table.alpha_t_deg)]
    tr = truth_on(traj, f.t_s.to_numpy())
    return f.alpha_t_deg.to_numpy() - tr.alpha_t_deg.to_numpy(), f, tr, traj


def _fuse(tracks, d):
    return fuse_tracks(tracks, d.model, WORLD.release_point_ft[2], WORLD.density_slug_ft3)


def test_clean_window_alpha_speed_and_outputs(clean, tmp_path):
    out, d, tracks = clean
    fd = _fuse(tracks, d)
    da, f, tr, traj = _alpha_errors(fd, out)
    assert len(f) >= 25
    assert np.sqrt(np.mean(da ** 2)) <= 0.06
    assert (f.n_cameras >= 3).mean() > 0.8
    assert not fd.used["excluded"] and fd.used["stations"] == ["side154"]
    # the side station: the c.g.'s height and speed against truth
    st = fd.stations["side154"]
    v = float(np.interp(st.t_s, traj.t_s, traj.speed_fps))
    assert abs(st.speed_fps / v - 1) <= 0.001          # the bound is 0.3 %
    assert abs(st.z_ft - float(np.interp(st.t_s, traj.t_s, traj.z_ft))) < 0.03
    # the fitted fall through the window
    assert np.max(np.abs(f.speed_fps / tr.speed_fps - 1)) <= 0.003
    z0 = float(traj.z_ft.iloc[0])
    assert np.max(np.abs(f.x_ft - (z0 - tr.z_ft))) <= 0.5
    # outputs
    csv, js = write_outputs(fd, tmp_path)
    tab = pd.read_csv(csv)
    assert list(tab.columns) == FUSED_COLUMNS
    rep = json.loads(js.read_text())
    assert set(rep["cameras"]) == set(CAMS)
    assert not any(b["flagged"] for b in rep["cameras"].values())
    for c in TOP_ORDER:  # over 0.3 s a 6-in camera's slow errors reach a few tenths
        assert rep["cameras"][c]["consensus"]["offset_deg"] < 0.4


def test_one_camera_turned_off_its_sidecar_is_flagged(clean, tmp_path):
    out, _, tracks = clean
    idx = 2
    bad = TOP_ORDER[idx]
    d = _desc("camera_pose_error", deg=1.0, camera_index=idx, az_deg=170.0)
    po = tmp_path / "pose"
    render_drop(plan_drop(d, [bad], WINDOW), po, workers=2, progress=False)
    tr = dict(tracks)
    tr[bad] = _track(po, [bad], d)[bad]
    fd = _fuse(tr, d)
    b = fd.bias[bad]
    assert b["flagged"] and not b["used"]
    assert b["consensus"]["excluded"]
    assert b["consensus"]["offset_deg"] == pytest.approx(1.0, abs=0.25)
    assert b["consensus"]["significance"] > 5
    assert all(not fd.bias[c]["flagged"] for c in TOP_ORDER if c != bad)
    assert any(bad in n and "excluded" in n for n in fd.notes)
    da, *_ = _alpha_errors(fd, out)
    assert np.sqrt(np.mean(da ** 2)) <= 0.06


def test_missing_and_cut_clips_still_fuse_and_say_so(clean, tmp_path):
    out, _, _ = clean
    v = tmp_path / "drop"
    shutil.copytree(out, v)
    shutil.rmtree(v / "clips" / "mitchel10")
    truth = pd.read_csv(v / "truth" / "milliken10.csv")
    for k in truth.frame[truth.t_s > 6.15]:
        (v / "clips" / "milliken10" / f"frame_{int(k):06d}.png").unlink()
    fd = fuse_drop(v / "manifest.toml", workers=2)
    assert fd.used["missing"] == ["clips/mitchel10"]
    assert "mitchel10" not in fd.used["attitude"]
    assert any("clip folder missing" in n for n in fd.notes)
    assert any(n.startswith("milliken10: data end at") for n in fd.notes)
    assert any(n.startswith("used: attitude") for n in fd.notes)
    assert fd.cameras["milliken10"].table.t_s.max() < 6.16
    da, f, *_ = _alpha_errors(fd, out)
    # after 6.15 s only the two 6-in cameras are left (about 0.1 deg each at 300 ft)
    assert np.sqrt(np.mean(da ** 2)) <= 0.15
    assert f.n_cameras.max() == 3
    assert math.isfinite(fd.stations["side154"].speed_fps)
