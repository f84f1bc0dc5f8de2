"""annulus-track on the project's own rendered clips with film defects: accuracy against the
renderer's truth, statuses and marks. The CLI (CSV, the rerun recording, damaged frames, bad
input) and the workers' independence are tested on the fixtures (test_fixtures.py)."""

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from annulus.footage.sidecar import read_sidecar
from annulus.pipeline.drop import track_clip
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.truth import track_errors
from annulus.track.run import COLUMNS, STATUSES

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


@pytest.mark.parametrize("cam,limit", [("milliken10", 0.10), ("mitchel6", 0.18)])
def test_far_range_accuracy_with_every_defect_at_its_largest(far_clip, cam, limit):
    out, d = far_clip
    _check(out, d, cam, limit)


@pytest.mark.parametrize("spare", [True, False])
def test_reader_thread_work_leaves_the_table_as_it_is(random_clip, monkeypatch, spare):
    """The reader thread takes a frame's weave searches and mark levels only when it has
    time to spare, which depends on the machine's load: with it always taking them, and
    never, the raw table is the same to the bit."""
    from annulus.footage import frames
    from annulus.track import run

    out, _ = random_clip
    clip = out / "clips" / "mitchel10"
    spec = read_sidecar(clip)
    threaded = frames.prefetched
    calls = []

    def forced(it, depth=3, work=None):
        def w(fr, _spare):
            calls.append(fr.number)
            return work(fr, spare)
        return threaded(it, depth, w if work else None)

    monkeypatch.setattr(run, "prefetched", forced)
    raw, _ = run.read_clip(clip, spec, workers=1, progress=False)
    monkeypatch.setattr(run, "prefetched", threaded)
    plain, _ = run.read_clip(clip, spec, workers=1, progress=False)
    assert len(calls) == len(raw) - 1   # every frame but the first (read before the loop)
    pd.testing.assert_frame_equal(raw, plain)
    assert np.isfinite(raw.weave_dx_px).sum() >= 40
