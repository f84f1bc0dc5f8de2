"""annulus-track on a rendered clip written as video files (issue 16): MJPEG-AVI and MP4 (VP9
and mp4v), the release and data segments as one reel is scanned, and the data segment alone.
The segments come from the pictures, t = 0 from the lamps and the fall; the data frames are
measured as from the PNG clip."""

import shutil
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from annulus.cli.track import main
from annulus.footage.sidecar import read_sidecar
from annulus.pipeline.drop import track_clip
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.truth import track_errors

ROOT = Path(__file__).resolve().parents[1]
CAM = "mitchel10"
pytestmark = pytest.mark.slow

# (fourcc, extension, writer backend, writer parameters). MJPEG at quality 100 (an archival
# scan); MP4 as VP9 at CRF 4 (the opencv-python wheel has no H.264 encoder; VP9 is its modern
# inter-frame one) and as mp4v, whose quality OpenCV cannot set (about 0.1 bit a pixel here).
CODECS = {
    "mjpg": ("MJPG", "avi", cv2.CAP_OPENCV_MJPEG, [cv2.VIDEOWRITER_PROP_QUALITY, 100], True),
    "mp4v": ("mp4v", "mp4", cv2.CAP_FFMPEG, [cv2.VIDEOWRITER_PROP_IS_COLOR, 0], False),
    "vp09": ("vp09", "mp4", cv2.CAP_FFMPEG,
             [cv2.VIDEOWRITER_PROP_IS_COLOR, 0, cv2.VIDEOWRITER_PROP_CRF, 4], False),
}


def _write_video(files, path, codec):
    fourcc, _, api, params, colour = CODECS[codec]
    w = cv2.VideoWriter(str(path), api, cv2.VideoWriter_fourcc(*fourcc), 100.0, (1024, 752),
                        params)
    assert w.isOpened()
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None:  # a truncated scan: the reel carries a black frame (a splice)
            img = np.zeros((752, 1024), np.uint8)
        if img.dtype == np.uint16:
            img = np.clip(np.round(img / 257.0), 0, 255).astype(np.uint8)
        w.write(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if colour else img)
    w.release()


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("vid")
    d = load_description(ROOT / "pipelines" / "drop16.toml")
    d = replace(d, effect="none", effect_params=(), seed=5).with_film(defects="random")
    render_drop(plan_drop(d, [CAM], (4.0, 4.6)), out, workers=2, progress=False)
    folder = out / "clips" / CAM
    truth = pd.read_csv(out / "truth" / f"{CAM}.csv", keep_default_na=False)
    png, _ = track_clip(folder, read_sidecar(folder), d.model, workers=1, progress=False)
    files = {int(p.stem.split("_")[1]): p for p in folder.glob("frame_*.png")}
    videos = {}
    for codec in CODECS:
        for part in ("reel", "data"):
            nums = sorted(files) if part == "reel" else \
                sorted(k for k in files if k >= truth.frame[truth.segment == "data"].min())
            v = out / "videos" / f"{codec}_{part}"
            v.mkdir(parents=True)
            shutil.copy(folder / "camera.toml", v)
            path = v / f"scan.{CODECS[codec][1]}"
            _write_video([files[k] for k in nums], path, codec)
            videos[codec, part] = (path, np.asarray(nums))
    return out, d, truth, png, videos


def _tracked(clip, codec, part, workers=1):
    _, d, _, _, videos = clip
    path, nums = videos[codec, part]
    res, _ = track_clip(path, read_sidecar(path.parent), d.model, workers=workers,
                        progress=False)
    t = res.table
    assert list(t.frame) == list(range(len(nums)))  # a video's frames as decoded
    return res, t.assign(frame=nums[t.frame.to_numpy()])  # film numbers, to meet the truth


@pytest.mark.parametrize("part", ["reel", "data"])
@pytest.mark.parametrize("codec", sorted(CODECS))
def test_video_measures_the_data_frames(clip, codec, part):
    _, _, truth, png, _ = clip
    res, t = _tracked(clip, codec, part)
    m = t.merge(truth, on="frame", suffixes=("", "_true"))
    data = (m.segment == "data").to_numpy()
    assert (m.status[data] == "ok").mean() >= 0.95
    assert (m.status[~data].isin(["release_segment", "damaged"])).all()
    # t = 0: from the release lamp across the gap (reel), or not on the film at all (data);
    # the pulse either way from the fall, said so in one note
    assert np.abs(m.t_s - m.t_s_true).max() < 1e-3
    unknown = [n for n in res.notes if "not on the film" in n]
    assert len(unknown) == 1 and "taken from the fall" in unknown[0]
    assert any(n.startswith("video: frames ") for n in res.notes)
    c, c_png = track_errors(t, truth), track_errors(png.table, truth)
    assert c["n_ok"] >= 0.95 * c_png["n_ok"]
    assert c["alpha_rms_deg"] <= 0.10   # the tracker's bar for the 10-in camera


@pytest.mark.parametrize("codec", [
    "mjpg", "vp09",
    pytest.param("mp4v", marks=pytest.mark.xfail(
        strict=True, reason="OpenCV's mp4v writer (no quality setting, ~0.1 bit a pixel) "
                            "leaves alpha_t RMS 2.9-3.8x the PNG clip's "
                            "(benchmarks/video_scan.py); MP4 meets the bar as VP9")),
])
def test_alpha_within_1p5x_of_the_png_clip(clip, codec):
    _, _, truth, png, _ = clip
    for part in ("reel", "data"):
        _, t = _tracked(clip, codec, part)
        assert track_errors(t, truth)["alpha_rms_deg"] <= 1.5 * track_errors(png.table, truth)[
            "alpha_rms_deg"], part


def test_video_on_the_reader_pool(clip):
    """Each run of a video seeks to its first frame: two workers give one worker's table."""
    one, _ = _tracked(clip, "mp4v", "reel", workers=1)
    two, _ = _tracked(clip, "mp4v", "reel", workers=2)
    pd.testing.assert_frame_equal(one.table, two.table, check_exact=True)


def test_cli_on_a_video_folder(clip, capsys):
    _, _, _, _, videos = clip
    folder = videos["mp4v", "data"][0].parent
    assert main([str(folder), "--camera", CAM, "--model", "model3"]) == 0
    cap = capsys.readouterr()
    t = pd.read_csv(pd.io.common.StringIO(cap.out))
    assert (t.status == "ok").mean() >= 0.95
    assert "not measured" not in cap.err
    assert sum("not on the film" in ln for ln in cap.err.splitlines()) == 1


def test_release_segment_alone_is_said_so(clip, tmp_path, capsys):
    out, _, truth, _, _ = clip
    folder = out / "clips" / CAM
    rel = truth.frame[truth.segment == "release"]
    path = tmp_path / "scan.avi"
    shutil.copy(folder / "camera.toml", tmp_path)
    _write_video([folder / f"frame_{k:06d}.png" for k in rel], path, "mjpg")
    assert main([str(path), "--camera", CAM, "--model", "model3"]) == 0
    err = capsys.readouterr().err
    assert "every frame is in the release segment" in err
    assert "the model was not measured" not in err


def test_a_manifest_lists_a_video_clip(clip, tmp_path):
    """A clip folder holding a video is a manifest's clip like a folder of frames; the model
    is found from the manifest for the folder and for the video file in it."""
    from annulus.footage.manifest import model_for_clip, read_manifest

    _, _, _, _, videos = clip
    path = videos["mjpg", "data"][0]
    drop = tmp_path / "drop"
    shutil.copytree(path.parent, drop / "clips" / CAM)
    (drop / "manifest.toml").write_text(
        '[drop]\nid = "v"\nmodel = "model3"\nnominal_roll_rps = 1.3\n'
        f'[clips]\ntop = ["clips/{CAM}"]\n')
    m = read_manifest(drop / "manifest.toml")
    assert m.top == (f"clips/{CAM}",)
    for c in (drop / "clips" / CAM, drop / "clips" / CAM / path.name):
        assert model_for_clip(c, None).id == "model3"


def test_side_camera_reel(tmp_path):
    """A side camera's reel (400 fps, the model in view only in its data segment) as MJPEG:
    the same data frames measured as from its PNG frames, the same station."""
    from annulus.track.side.silhouette import station

    d = load_description(ROOT / "pipelines" / "drop16.toml")
    d = replace(d, effect="none", effect_params=(), seed=5).with_film(defects="random")
    render_drop(plan_drop(d, ["side356"], (2.5, 3.5)), tmp_path, workers=2, progress=False)
    folder = tmp_path / "clips" / "side356"
    truth = pd.read_csv(tmp_path / "truth" / "side356.csv", keep_default_na=False)
    png, _ = track_clip(folder, read_sidecar(folder), d.model, workers=1, progress=False)
    path = tmp_path / "video" / "scan.avi"
    path.parent.mkdir()
    shutil.copy(folder / "camera.toml", path.parent)
    _write_video([folder / f"frame_{k:06d}.png" for k in truth.frame], path, "mjpg")
    res, _ = track_clip(path, read_sidecar(path.parent), d.model, workers=1, progress=False)
    t = res.table.assign(frame=truth.frame.to_numpy()[res.table.frame.to_numpy()])
    m = t.merge(truth, on="frame", suffixes=("", "_true"))
    measured = m.status.isin(["ok", "partial"])
    assert measured.sum() >= 0.95 * png.table.status.isin(["ok", "partial"]).sum()
    assert np.abs(m.t_s - m.t_s_true)[measured].max() < 1e-3
    a, b = station(t, "side356"), station(png.table, "side356")
    assert abs(a.t_s - b.t_s) < 0.01 and abs(a.z_ft - b.z_ft) < 0.1
    assert abs(a.speed_fps - b.speed_fps) < 3 * b.sigma_speed_fps
