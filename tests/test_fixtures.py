"""The readers, the fusion and annulus-track on the committed fixtures (fixtures/: drop 16 on
clean film; the top cameras' data 5.5-6.5 s, both side cameras' passes), against the
renderer's truth that comes with them: fast, nothing is rendered."""

import tomllib

import numpy as np
import pandas as pd
import pytest

from annulus.footage.sidecar import read_sidecar
from annulus.fuse import fuse_tracks
from annulus.pipeline.drop import track_clip
from annulus.synth.truth import track_errors, truth_on
from annulus.track.run import CHUNK, COLUMNS, STATUSES
from annulus.track.side.silhouette import SIDE_COLUMNS, station
from annulus.world.registry import WORLD
from fixturekit import FIXTURES, SIDE, TOP

FUSED = (*TOP, "side154")
# to keep this fast: the top clips' data cut to side154's pass, every release segment to
# +-0.25 s (the pulses at -0.2 ... 0.2 s and the lamp going dark), as a shorter scan would be
TOP_WINDOW = (5.95, 6.45)
RELEASE_S = 0.25


def _true_fps(cam):
    return tomllib.loads((FIXTURES / "truth" / f"{cam}.toml").read_text())["fps_true"]


def _track(fixture_drop, cam, workers=1):
    clip = fixture_drop.clip(cam, TOP_WINDOW if cam in TOP else None,
                             RELEASE_S if cam in FUSED else None)
    return track_clip(clip, read_sidecar(clip), fixture_drop.model, workers=workers,
                      progress=False)[0]


@pytest.fixture(scope="module")
def tracks(fixture_drop):
    return {cam: _track(fixture_drop, cam) for cam in FUSED}


def test_the_fixtures_are_small_and_complete():
    size = sum(f.stat().st_size for f in FIXTURES.rglob("*") if f.is_file())
    assert size < 6e6
    for cam in (*TOP, *SIDE):
        assert (FIXTURES / "clips" / f"{cam}.tar.xz").is_file()
        assert (FIXTURES / "truth" / f"{cam}.csv").is_file()


# clean film: alpha_t 0.0015-0.0019 deg RMS (10-in), 0.0026-0.0036 (6-in); phase 0.012-0.026
# deg, range 0.005 %, roll rate 0.004 %, time 0.003 ms. Bounds about 3x that.
@pytest.mark.parametrize("cam,limit", [("mitchel10", 0.006), ("milliken10", 0.006),
                                       ("mitchel6", 0.012), ("milliken6", 0.012)])
def test_top_reader_against_truth(tracks, fixture_drop, cam, limit):
    res = tracks[cam]
    truth = fixture_drop.truth(cam)
    t = res.table
    assert list(t.columns[:len(COLUMNS)]) == COLUMNS and set(t.status) <= set(STATUSES)
    rel = t.merge(truth, on="frame").segment == "release"
    assert (t.status[rel.to_numpy()] == "release_segment").all()
    c = track_errors(t, truth)
    assert c["n_ok"] == truth.t_s.between(*TOP_WINDOW).sum()   # every data frame
    assert c["alpha_rms_deg"] <= limit
    assert c["phase_rms_deg"] <= 0.08
    assert c["range_rms_pct"] <= 0.02
    assert abs(c["roll_rate_err_pct"]) <= 0.015
    assert c["time_max_err_ms"] <= 0.01
    assert res.clock.fps == pytest.approx(_true_fps(cam), rel=2e-5)


# side356's 498 frames take about 25 s to unpack and read on a loaded machine
@pytest.mark.parametrize("cam", ["side154", pytest.param("side356", marks=pytest.mark.slow)])
def test_side_reader_against_truth(tracks, fixture_drop, cam):
    res = tracks[cam] if cam in tracks else _track(fixture_drop, cam)
    truth = fixture_drop.truth(cam)
    m = res.table.merge(truth, on="frame", suffixes=("", "_true"))
    assert list(res.table.columns[:len(SIDE_COLUMNS)]) == SIDE_COLUMNS
    assert np.nanmax(np.abs(m.t_s - m.t_s_true)) < 2e-4
    assert res.clock.fps == pytest.approx(_true_fps(cam), rel=2e-5)
    ok = m[m.status == "ok"]
    assert len(ok) >= 0.8 * (truth.segment == "data").sum()
    traj = fixture_drop.trajectory()
    # the drop line's plane and the axis vertical assumed (test_track_side.py's bounds):
    # clean film gives 0.07-0.13 ft and 1.0-1.7 %
    assert np.max(np.abs(ok.z_ft - np.interp(ok.t_s, traj.t_s, traj.z_ft))) < 0.2
    st = station(res.table, cam)
    assert abs(st.speed_fps / np.interp(st.t_s, traj.t_s, traj.speed_fps) - 1) < 0.02


def test_fusion_against_truth(tracks, fixture_drop):
    fd = fuse_tracks({c: tracks[c] for c in FUSED}, fixture_drop.model,
                     WORLD.release_point_ft[2], WORLD.density_slug_ft3)
    traj = fixture_drop.trajectory()
    f = fd.table[np.isfinite(fd.table.alpha_t_deg)]
    tr = truth_on(traj, f.t_s.to_numpy())
    assert len(f) >= 45 and (f.n_cameras >= 3).mean() > 0.9
    assert np.sqrt(np.mean((f.alpha_t_deg.to_numpy() - tr.alpha_t_deg.to_numpy()) ** 2)) <= 0.03
    assert not fd.used["excluded"] and fd.used["stations"] == ["side154"]
    st = fd.stations["side154"]
    assert abs(st.speed_fps / np.interp(st.t_s, traj.t_s, traj.speed_fps) - 1) <= 0.002
    assert np.max(np.abs(f.speed_fps / tr.speed_fps - 1)) <= 0.003
    assert np.max(np.abs(f.x_ft - (traj.z_ft.iloc[0] - tr.z_ft))) <= 0.5
    assert not any(b["flagged"] for b in fd.bias.values())


def test_results_do_not_depend_on_the_workers(tracks, fixture_drop):
    """Each run of CHUNK frames starts from no prior on any number of workers, so one worker
    and two give the same table, value for value."""
    two = _track(fixture_drop, "mitchel10", workers=2)
    assert len(two.table) > CHUNK
    pd.testing.assert_frame_equal(tracks["mitchel10"].table, two.table, check_exact=True)


# ---------------------------------------------------------------- annulus-track

CLI_WINDOW = (5.5, 5.9)   # the release segment and 40 data frames


def test_cli_csv_recording_and_damaged_frames(fixture_drop, tmp_path, capsys):
    """A truncated scan and two splices (black, white) are flagged damaged, not fatal; the
    CSV has the track's columns and the recording the camera's and the track's entities."""
    import shutil

    import cv2
    from rerun.chunk import RrdReader

    from annulus.cli.track import main

    clip = tmp_path / "mitchel10"
    shutil.copytree(fixture_drop.clip("mitchel10", CLI_WINDOW), clip)
    frames = sorted(clip.glob("frame_*.png"))
    victim, black, white = frames[-10], frames[-20], frames[-15]
    victim.write_bytes(victim.read_bytes()[:5000])
    cv2.imwrite(str(black), np.zeros((752, 1024), np.uint8))
    cv2.imwrite(str(white), np.full((752, 1024), 255, np.uint8))
    rrd, csv = tmp_path / "t.rrd", tmp_path / "t.csv"
    assert main([str(clip), "--camera", "mitchel10", "--model", "model3", "--rerun", str(rrd),
                 "--out", str(csv)]) == 0
    t = pd.read_csv(csv)
    assert list(t.columns[:len(COLUMNS)]) == COLUMNS
    t = t.set_index("frame")
    for f in (victim, black, white):
        assert t.loc[int(f.stem.split("_")[1]), "status"] == "damaged"
    truth = fixture_drop.truth("mitchel10").set_index("frame")
    ok = t[t.status == "ok"]
    assert len(ok) == 40 - 3
    # 0.020 deg: a 0.4-s segment broken by three frames smooths less well than the whole one
    assert np.sqrt(np.mean((ok.alpha_t_deg - truth.alpha_t_deg[ok.index]) ** 2)) <= 0.05
    err = capsys.readouterr().err
    assert victim.name in err and "Traceback" not in err
    paths = {str(p) for p in RrdReader(rrd).store().schema().entity_paths()}
    for p in ("/camera/mitchel10/image", "/camera/mitchel10/annulus", "/camera/mitchel10/light",
              "/camera/mitchel10/fiducial", "/track/alpha_t/mitchel10",
              "/track/phase/mitchel10", "/track/roll/mitchel10"):
        assert p in paths


@pytest.mark.parametrize("args,msg", [
    (["{clip}", "--camera", "milliken10"], "sidecar says 'mitchel10'"),
    (["{missing}", "--camera", "mitchel10"], "clip not found"),
    (["{clip}", "--camera", "mitchel10", "--workers", "0"], "--workers"),
    (["{clip}", "--camera", "nope"], "invalid choice"),
])
def test_cli_bad_input_is_one_line_exit_2(fixture_drop, tmp_path, capsys, args, msg):
    from annulus.cli.track import main

    clip = fixture_drop.clip("mitchel10", CLI_WINDOW)
    argv = [a.format(clip=clip, missing=tmp_path / "gone") for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err
