"""annulus-track on the project's own rendered clips: accuracy against the renderer's truth,
statuses, marks, the rerun recording, and bad input."""

import shutil
import tomllib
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
from annulus.track.run import CHUNK, COLUMNS, STATUSES

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _render(out, cams, window, defects, seed=5, effect="none"):
    d = load_description(ROOT / "pipelines" / "drop16.toml")
    d = replace(d, effect=effect, effect_params=(), seed=seed).with_film(defects=defects)
    render_drop(plan_drop(d, cams, window), out, workers=2, progress=False)
    return d


@pytest.fixture(scope="module")
def random_clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("rnd")
    d = _render(out, ["mitchel10", "milliken6"], (4.0, 4.6), "random")
    return out, d


@pytest.fixture(scope="module")
def max_clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("max")
    d = _render(out, ["milliken10", "mitchel6"], (4.5, 5.0), "max", seed=9)
    return out, d


@pytest.fixture(scope="module")
def far_clip(tmp_path_factory):
    """The last 0.6 s before the net (410-460 ft): the base 40-65 px across, the net's mesh
    lines as wide as its edge blur, every defect at its largest."""
    out = tmp_path_factory.mktemp("far")
    d = _render(out, ["mitchel6", "milliken10"], (7.8, 8.4), "max", seed=13)
    return out, d


def _check(out, d, cam, limit):
    clip = out / "clips" / cam
    res, _ = track_clip(clip, read_sidecar(clip), d.model, workers=1, progress=False)
    truth = pd.read_csv(out / "truth" / f"{cam}.csv")
    c = track_errors(res.table, truth)
    assert c["n_ok"] >= 40
    assert c["alpha_rms_deg"] <= limit
    assert c["phase_rms_deg"] <= 2.0
    assert c["range_rms_pct"] <= 0.5
    assert abs(c["roll_rate_err_pct"]) <= 0.2
    assert c["time_max_err_ms"] <= 2.0
    fps = tomllib.loads((out / "truth" / f"{cam}.toml").read_text())["fps_true"]
    assert abs(res.clock.fps / fps - 1) <= 2e-4
    return res, c


@pytest.mark.parametrize("cam,limit", [("mitchel10", 0.10), ("milliken6", 0.18)])
def test_accuracy_with_random_defects(random_clip, cam, limit):
    out, d = random_clip
    res, _ = _check(out, d, cam, limit)
    t = res.table
    assert list(t.columns[: len(COLUMNS)]) == COLUMNS
    assert set(t.status) <= set(STATUSES) and "release_segment" in set(t.status)
    assert np.all(np.diff(t.t_s) > 0)


@pytest.mark.parametrize("cam,limit", [("milliken10", 0.10), ("mitchel6", 0.18)])
def test_accuracy_with_every_defect_at_its_largest(max_clip, cam, limit):
    out, d = max_clip
    res, _ = _check(out, d, cam, limit)
    truth = pd.read_csv(out / "truth" / f"{cam}.csv", keep_default_na=False)
    damaged = truth.frame[truth.damaged.astype(str) != ""]
    got = res.table.set_index("frame").loc[damaged, "status"]
    assert (got == "damaged").all()


def test_cli_csv_and_rerun_recording(random_clip, tmp_path, capsys):
    from rerun.chunk import RrdReader

    out, _ = random_clip
    rrd = tmp_path / "t.rrd"
    rc = main([str(out / "clips" / "mitchel10"), "--camera", "mitchel10", "--rerun", str(rrd),
               "--out", str(tmp_path / "t.csv")])
    assert rc == 0
    t = pd.read_csv(tmp_path / "t.csv")
    assert list(t.columns[: len(COLUMNS)]) == COLUMNS
    paths = set(RrdReader(rrd).store().schema().entity_paths())
    paths = {str(p) for p in paths}
    for p in ("/camera/mitchel10/image", "/camera/mitchel10/annulus", "/camera/mitchel10/light",
              "/camera/mitchel10/fiducial", "/track/alpha_t/mitchel10",
              "/track/phase/mitchel10", "/track/roll/mitchel10"):
        assert p in paths


def test_damaged_frame_is_flagged_not_fatal(random_clip, tmp_path, capsys):
    out, _ = random_clip
    clip = tmp_path / "mitchel10"
    shutil.copytree(out / "clips" / "mitchel10", clip)
    frames = sorted(clip.glob("frame_*.png"))
    victim = frames[-10]
    victim.write_bytes(victim.read_bytes()[:5000])  # truncated scan
    black, white = frames[-20], frames[-15]  # splices
    cv2.imwrite(str(black), np.zeros((752, 1024), np.uint8))
    cv2.imwrite(str(white), np.full((752, 1024), 255, np.uint8))
    assert main([str(clip), "--camera", "mitchel10", "--model", "model3"]) == 0
    t = pd.read_csv(pd.io.common.StringIO(capsys.readouterr().out)).set_index("frame")
    for f in (victim, black, white):
        assert t.loc[int(f.stem.split("_")[1]), "status"] == "damaged"
    assert (t.status == "ok").sum() >= 40


@pytest.mark.parametrize("args,msg", [
    (["{clip}", "--camera", "milliken10"], "sidecar says 'mitchel10'"),
    (["{missing}", "--camera", "mitchel10"], "clip not found"),
    (["{clip}", "--camera", "mitchel10", "--workers", "0"], "--workers"),
    (["{clip}", "--camera", "nope"], "invalid choice"),
])
def test_bad_input_is_one_line_exit_2(random_clip, tmp_path, capsys, args, msg):
    out, _ = random_clip
    argv = [a.format(clip=out / "clips" / "mitchel10", missing=tmp_path / "gone") for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("cam,limit", [("milliken10", 0.10), ("mitchel6", 0.18)])
def test_far_range_accuracy_with_every_defect_at_its_largest(far_clip, cam, limit):
    out, d = far_clip
    _check(out, d, cam, limit)


def test_results_do_not_depend_on_the_workers(random_clip):
    """Each run of CHUNK frames starts from no prior on any number of workers, so one worker
    and two give the same table, value for value."""
    out, d = random_clip
    clip = out / "clips" / "milliken6"
    one, _ = track_clip(clip, read_sidecar(clip), d.model, workers=1, progress=False)
    two, _ = track_clip(clip, read_sidecar(clip), d.model, workers=2, progress=False)
    assert len(one.table) > CHUNK   # the clip spans more than one run
    pd.testing.assert_frame_equal(one.table, two.table, check_exact=True)
