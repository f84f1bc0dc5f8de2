"""annulus-synth end to end on a short window of one camera: the clip folder, sidecar and
manifest as WORLD.md gives them, the two segments, the lamps read from the frames, the true
rate from the timing pulses, and the same bytes from a second, single-process render."""

import math

import cv2
import numpy as np
import pandas as pd
import pytest

from annulus.cli.synth import main
from annulus.footage.manifest import read_manifest
from annulus.footage.sidecar import read_sidecar
from annulus.geometry.camera import Camera
from annulus.synth.description import load_description
from annulus.synth.drop import ClipRenderer, frame_name, plan_drop
from annulus.world.fields import load_toml
from synthkit import box_mean

pytestmark = pytest.mark.slow

DESC = """
[drop]
id = "t16"
model = "model3"
roll_rps = 1.32
seed = 16
nominal_roll_rps = 1.30
[coefficients]
Cdyn = -0.10
[effect]
name = "periodic_forcing"
params = { cm = 0.004, freq_hz = 0.83 }
"""
CAM = "mitchel10"
WINDOW = (4.0, 4.1)


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth")
    (d / "drop.toml").write_text(DESC)
    rc = main([str(d / "drop.toml"), "--out", str(d / "out"), "--cameras", CAM, "--window",
               f"{WINDOW[0]}:{WINDOW[1]}", "--workers", "2", "--quiet"])
    assert rc == 0
    return d


def _truth(out):
    return pd.read_csv(out / "out" / "truth" / f"{CAM}.csv", keep_default_na=False)


def _frames(out, df):
    folder = out / "out" / "clips" / CAM
    return {int(k): cv2.imread(str(folder / frame_name(k)), cv2.IMREAD_UNCHANGED)
            for k in df.frame}


def test_layout_manifest_and_sidecar(out):
    o = out / "out"
    m = read_manifest(o / "manifest.toml")
    assert m.id == "t16" and m.model.id == "model3" and m.nominal_roll_rps == 1.30
    assert m.top == (f"clips/{CAM}",) and m.side == ()
    spec = read_sidecar(o / "clips" / CAM)
    plan = plan_drop(load_description(out / "drop.toml"), [CAM])
    assert spec == plan.cameras[0].stated
    for name in ("description.toml", "trajectory.csv", f"{CAM}.csv", f"{CAM}.toml"):
        assert (o / "truth" / name).exists()
    assert load_toml(o / "truth" / "description.toml")["effect"]["name"] == "periodic_forcing"
    tt = load_toml(o / "truth" / f"{CAM}.toml")
    assert abs(tt["fps_true"] / 100 - 1) < 0.03 and -10 <= tt["t_start_s"] <= -5
    traj = pd.read_csv(o / "truth" / "trajectory.csv")
    assert np.allclose(np.diff(traj.t_s), 0.01)


def test_two_segments(out):
    df = _truth(out)
    files = sorted(p.name for p in (out / "out" / "clips" / CAM).glob("frame_*.png"))
    assert files == [frame_name(k) for k in df.frame]
    rel, data = df[df.segment == "release"], df[df.segment == "data"]
    assert np.all(np.abs(rel.t_s) <= 0.5) and 95 <= len(rel) <= 105
    assert np.all((data.t_s >= WINDOW[0]) & (data.t_s <= WINDOW[1])) and len(data) >= 9
    assert data.frame.min() - rel.frame.max() > 300
    assert np.all(np.diff(rel.frame) == 1) and np.all(np.diff(data.frame) == 1)


def test_lamps_give_release_and_rate(out):
    df = _truth(out)
    ok = df[df.damaged == ""]
    imgs = _frames(out, ok)
    spec = read_sidecar(out / "out" / "clips" / CAM)
    u, v = np.round(Camera.from_spec(spec).project(np.asarray(spec.marks.release_lamp_ft)))
    u, v = int(u), int(v)
    box = np.array([box_mean(imgs[k], spec.marks.timing_lamp_box_px) for k in ok.frame])
    lamp = np.array([imgs[k][v - 6:v + 7, u - 6:u + 7].astype(float).sum() for k in ok.frame])
    rel = (ok.segment == "release").to_numpy()
    lamp = lamp / ok.gain.to_numpy()  # flicker, from the truth
    lamp = lamp - np.median(lamp[rel & (ok.t_s > 0.01).to_numpy()])  # the dark lamp's scene
    # the lamp: lit before release, dark after, a partial frame across t = 0
    lit, dark = lamp[rel & (ok.t_s < -0.01).to_numpy()], lamp[rel & (ok.t_s > 0.01).to_numpy()]
    assert lit.min() > 0.5 * lit.mean() and np.abs(dark).max() < 0.1 * lit.mean()
    k = np.flatnonzero(rel & (np.abs(ok.t_s.to_numpy()) < 0.005))
    if len(k):
        frac = lamp[k[0]] / np.median(lit)
        assert frac == pytest.approx(ok.release_lamp_frac.iloc[k[0]], abs=0.03)
    # the timing box follows the pulses' overlap with each exposure
    tt = load_toml(out / "out" / "truth" / f"{CAM}.toml")
    e = 0.5 / tt["fps_true"]
    want = 12 + 228 * ok.timing_overlap_s.to_numpy() / e
    assert np.abs(box - want).max() < 2.0
    # the true rate from the pulses: frames between pulse centroids
    kk = ok.frame.to_numpy()[rel]
    w = np.clip(box[rel] - 12, 0, None)
    cents, run = [], []
    for k_, w_ in zip(kk, w):
        if w_ > 5:
            run.append((k_, w_))
        elif run:
            a = np.array(run)
            cents.append((a[:, 0] * a[:, 1]).sum() / a[:, 1].sum())
            run = []
    slope = np.polyfit(np.arange(len(cents)), cents, 1)[0]  # frames per 0.1 s
    assert len(cents) >= 8
    assert slope * 10 == pytest.approx(tt["fps_true"], rel=2e-3)
    assert abs(slope * 10 / 100 - 1) < 0.03


def test_same_bytes_from_one_process(out):
    df = _truth(out)
    plan = plan_drop(load_description(out / "drop.toml"), [CAM], WINDOW)
    cr = ClipRenderer(plan.cameras[0], plan.body, plan.desc)
    folder = out / "out" / "clips" / CAM
    for k in (int(df.frame.iloc[0]), int(df.frame.iloc[len(df) // 2]), int(df.frame.iloc[-1])):
        img, row = cr.frame(k)
        assert cr.encode(k, img, row["damaged"]) == (folder / frame_name(k)).read_bytes()


def test_data_frames_show_the_base(out):
    df = _truth(out)
    row = df[df.segment == "data"].iloc[0]
    img = _frames(out, df[df.frame == row.frame])[int(row.frame)]
    if row.damaged:
        pytest.skip("a damaged frame")
    x, y = int(round(row.outer_cx_px)), int(round(row.outer_cy_px))
    ring = (row.outer_a_px + row.inner_a_px) / 2
    t = np.linspace(0, 2 * np.pi, 90)
    vals = img[np.round(y + ring * np.sin(t)).astype(int), np.round(x + ring * np.cos(t)).astype(int)]
    assert np.median(vals) > 150  # the white annulus
    assert img[int(round(row.inner_cy_px)), int(round(row.inner_cx_px))] > 200 or \
        math.isfinite(row.light_x_px)


@pytest.mark.parametrize("args,msg", [
    (["nope.toml", "--out", "x"], "file not found"),
    (["DESC", "--out", "x", "--window", "3"], "--window"),
    (["DESC", "--out", "x", "--cameras", "hubble"], "unknown camera"),
    (["DESC"], "required"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, args, msg):
    (tmp_path / "d.toml").write_text(DESC)
    args = [str(tmp_path / "d.toml") if a == "DESC" else a for a in args]
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and err.count("\n") == 1
