"""annulus-drop end to end on a short rendered drop: every output file and its schema, the
recording's entities read back with rerun's own reader, the stage cache (a re-run reuses
every finished stage and writes the same files; a changed frame re-tracks only its clip), and
a campaign of two drops."""

import json
import shutil
from pathlib import Path

import cv2
import pandas as pd
import pytest

from annulus.cli.drop import main
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def short_drop(tmp_path_factory):
    out = tmp_path_factory.mktemp("drop")
    d = load_description(ROOT / "pipelines" / "drop16.toml")
    render_drop(plan_drop(d, ["mitchel10", "milliken6"], (3.5, 5.5)), out, workers=2,
                progress=False)
    return out


OUTPUTS = ("tracks/mitchel10.csv", "tracks/milliken6.csv", "fused.csv", "bias.json", "fit.json",
           "report.md", "verdict.png", "alpha_vs_impact.png", "alpha_beta.png", "residuals.png",
           "diagnosis.json", "diagnosis.png", "verdict.pdf", "alpha_vs_impact.pdf",
           "alpha_beta.pdf", "residuals.pdf", "diagnosis.pdf")
META = ("drop", "model", "annulus_version", "schema_version", "inputs_digest")


@pytest.fixture(scope="module")
def first_run(short_drop, tmp_path_factory):
    res = tmp_path_factory.mktemp("first") / "res"
    assert main([str(short_drop / "manifest.toml"), "--out", str(res), "--rerun"]) == 0
    return res


def test_drop_outputs(first_run, short_drop):
    import os

    from rerun.chunk import RrdReader

    import annulus
    from annulus.footage.manifest import read_manifest
    from annulus.report.drop import inputs_digest

    res = first_run
    mask = os.umask(0o022)
    os.umask(mask)
    for f in (*OUTPUTS, "drop.rrd"):
        assert (res / f).is_file(), f
        assert (res / f).stat().st_mode & 0o777 == 0o666 & ~mask, f  # as open() makes them
    fused = pd.read_csv(res / "fused.csv")
    assert list(fused.columns) == ["t_s", "x_ft", "speed_fps", "alpha_t_deg", "sigma_alpha_deg",
                                   "phase_deg", "roll_deg", "p_rps", "n_cameras",
                                   "sigma_phase_deg", "cg_x_ft", "cg_y_ft", "cg_z_ft",
                                   "sigma_cg_lateral_ft"]
    fit = json.loads((res / "fit.json").read_text())
    diag = json.loads((res / "diagnosis.json").read_text())
    for doc in (fit, diag):
        assert list(doc)[:5] == list(META)
        assert doc["drop"] == "drop16" and doc["model"] == "model3"
        assert doc["annulus_version"] == annulus.__version__ and doc["schema_version"] == 1
        assert len(doc["inputs_digest"]) == 64
    assert diag["inputs_digest"] == fit["inputs_digest"]
    # (hashed on a worker beside the fusion: the same as hashed afterwards, here)
    assert fit["inputs_digest"] == inputs_digest(read_manifest(short_drop / "manifest.toml"))
    assert diag["verdict"]["model"] in ("baseline", "extended")
    for k in ("model", "params", "correlation", "rms_deg", "n", "converged", "fixed"):
        assert k in fit
    assert set(fit["params"]["C_dyn"]) >= {"value", "sigma"}
    assert {"C_malpha", "C_Lalpha", "C_D"} <= set(fit["params"]) and "C_D" not in fit["fixed"]
    assert "Cdyn" not in json.dumps(fit) and "C_dyn_given_C_Lalpha" in fit
    assert {"named_cause", "baseline", "extended", "gain", "candidates", "evidence"} <= set(diag)
    assert {"rms_deg", "C_dyn"} <= set(diag["baseline"]) and isinstance(diag["evidence"], str)
    assert all({"effect", "delta_bic"} <= set(c) for c in diag["candidates"])
    if diag["extended"] is not None:
        assert {"effect", "params", "rms_deg", "C_dyn"} <= set(diag["extended"])
        assert {"rms_ratio", "delta_bic"} <= set(diag["gain"])
    report = (res / "report.md").read_text()
    assert report.splitlines()[2] == "## Verdict"
    assert report.index("![verdict](verdict.png)") < report.index("![alpha_vs_impact]")
    assert diag["verdict"]["headline"] in report
    assert "C_dyn" in report and "![alpha_vs_impact](alpha_vs_impact.png)" in report
    assert "## Discrepancy diagnosis" in report and "![diagnosis](diagnosis.png)" in report
    reader = RrdReader(res / "drop.rrd")
    assert reader.blueprints(), "no default blueprint"
    paths = {str(p) for p in reader.store().schema().entity_paths()}
    for p in ("/track/alpha_t/fused", "/track/alpha_t/mitchel10", "/track/phase/fused",
              "/track/roll/milliken6", "/track/roll_rate/milliken6", "/track/roll_rate/fused",
              "/sim/alpha_t/baseline", "/sim/phase/baseline", "/sim/roll_rate/baseline",
              "/camera/mitchel10/image", "/camera/mitchel10/annulus", "/camera/mitchel10/light",
              "/camera/milliken6/image", "/camera/milliken6/fiducial", "/world/body",
              "/world/body/shape/mesh", "/world/sim_body", "/world/path/measured",
              "/world/path/sim", "/world/cameras", "/world/building/net"):
        assert p in paths, p
    if diag["extended"] is not None:
        assert {"/sim/alpha_t/extended", "/sim/roll_rate/extended"} <= paths
    assert "property:verdict:headline" in reader.store().schema().column_names()


@pytest.fixture
def counted(monkeypatch):
    """Calls of the tracker (profiles), of the single-drop fit and of the diagnosis, all in
    this process (no worker pool for the fits)."""
    import annulus.diagnose.select
    import annulus.match
    import annulus.pipeline.executor
    import annulus.track.run

    calls = {"track": [], "fit": 0, "diagnose": 0}
    # every clip's tracking starts with its plan (in this process, on either path)
    track, fit = annulus.track.run.plan_clip, annulus.match.fit_drop
    diagnose = annulus.diagnose.select.diagnose

    def count_track(path, spec, *a, **kw):
        calls["track"].append(spec.profile)
        return track(path, spec, *a, **kw)

    def count_fit(*a, **kw):
        calls["fit"] += 1
        return fit(*a, **kw)

    def count_diagnose(*a, **kw):
        calls["diagnose"] += 1
        return diagnose(*a, **kw)

    monkeypatch.setattr(annulus.track.run, "plan_clip", count_track)
    monkeypatch.setattr(annulus.match, "fit_drop", count_fit)
    monkeypatch.setattr(annulus.diagnose.select, "diagnose", count_diagnose)
    monkeypatch.setattr(annulus.pipeline.executor, "warm", lambda executor: None)
    return calls


def test_rerun_reuses_finished_stages(first_run, short_drop, tmp_path, counted):
    res = tmp_path / "res"
    shutil.copytree(first_run, res)
    before = {f: (res / f).read_bytes() for f in OUTPUTS}
    for f in OUTPUTS:
        (res / f).unlink()
    assert main([str(short_drop / "manifest.toml"), "--out", str(res)]) == 0
    assert counted == {"track": [], "fit": 0, "diagnose": 0}
    for f in OUTPUTS:
        assert (res / f).read_bytes() == before[f], f


def test_changed_frame_retracks_only_its_clip(first_run, short_drop, tmp_path, counted):
    footage, res = tmp_path / "drop", tmp_path / "res"
    shutil.copytree(short_drop, footage)  # elsewhere: the cache is keyed by content
    shutil.copytree(first_run, res)
    frame = sorted((footage / "clips" / "milliken6").glob("frame_*.png"))[-20]
    img = cv2.imread(str(frame), cv2.IMREAD_UNCHANGED)
    img[700:704, 900:904] = 255 - img[700:704, 900:904]
    assert cv2.imwrite(str(frame), img)
    assert main([str(footage / "manifest.toml"), "--out", str(res)]) == 0
    assert len(list((res / ".cache" / "track").glob("*.json"))) == 3
    assert len(list((res / ".cache" / "fuse").glob("*.json"))) == 2
    # the fit and the diagnosis are keyed by the fused data: rerun only if it changed, and
    # then stored beside the first run's
    n = len(list((res / ".cache" / "fit").glob("*.json"))) - 1
    assert counted == {"track": ["milliken6"], "fit": n, "diagnose": n} and n in (0, 1)
    assert len(list((res / ".cache" / "diagnose").glob("*.json"))) == 1 + n
    if n == 0:  # the same results, from changed footage
        for f in ("fit.json", "diagnosis.json"):
            new, old = (json.loads((r / f).read_text()) for r in (res, first_run))
            assert new.pop("inputs_digest") != old.pop("inputs_digest")
            assert new == old, f


def test_fits_on_the_pool_are_those_of_one_process(first_run, short_drop, tmp_path):
    """From first_run's tracks, the pipeline's fit and diagnosis with their work on the
    local worker pool (as with --workers 2) and in this process (as with one): the same
    files as first_run's, byte for byte."""
    from annulus.cache.store import StageCache
    from annulus.match.forward import drop_data
    from annulus.pipeline import drop
    from annulus.pipeline.executor import local_pool
    from annulus.pipeline.stages import Stages
    from annulus.report.drop import diagnosis_document, fit_document, json_text
    from annulus.report.verdict import of_results

    submitted = []

    class Spy:
        def __init__(self, pool):
            self.pool = pool

        def submit(self, fn, *a, **kw):
            submitted.append(fn.__name__)
            return self.pool.submit(fn, *a, **kw)

    m = drop.read(short_drop / "manifest.toml")
    for pool in (True, False):
        cache = tmp_path / f"cache-{pool}"
        for part in ("track", "digests"):  # tracks only: fuse, fit and diagnose run again
            shutil.copytree(first_run / ".cache" / part, cache / part)
        st = Stages(StageCache(cache), Spy(local_pool(2)) if pool else None, 2, False)
        fd = st.fuse(m, drop.start_tracks(m, st)())()
        data = drop_data(fd, m.model, m.density_slug_ft3)   # as annulus-drop makes it
        fitted = st.fit(data, profile=True)
        diag = drop.diagnosis(st, fd, m.model, drop.speed_fps(fd.table, m.model),
                              m.density_slug_ft3)
        fit = fitted()
        assert [h[0] for h in st.cache.hits] == ["track", "track"]
        assert {mi[0] for mi in st.cache.misses} == {"fuse", "fit", "diagnose"}
        meta = {k: json.loads((first_run / "fit.json").read_text())[k] for k in META}
        assert json_text(fit_document(fit, meta)) == (first_run / "fit.json").read_text(), pool
        doc = diagnosis_document(diag, meta, of_results(fit, diag, m.id))
        assert json_text(doc) == (first_run / "diagnosis.json").read_text(), pool
        if pool:
            assert submitted.count("fit_drop") == 1, submitted
            assert submitted.count("_fit_on") >= 8, submitted
            submitted.clear()
    assert submitted == []


def test_campaign_of_two_drops(first_run, short_drop, tmp_path, counted):
    """Drop 16 (1.32 rps, its stages reused) and drop 26 of the paper's campaign (model 3 at
    2.61 rps): each drop's folder, campaign.json with model 3's campaign fit and C_dyn
    against roll rate, the figure and campaign.md."""
    second = tmp_path / "drop26"
    d = load_description(ROOT / "pipelines" / "paper" / "drop26.toml")
    render_drop(plan_drop(d, ["mitchel10", "milliken6"], (3.5, 5.0)), second, workers=2,
                progress=False)
    out = tmp_path / "camp"
    shutil.copytree(first_run / ".cache", out / ".cache")
    assert main([str(short_drop / "manifest.toml"), str(second / "manifest.toml"),
                 "--out", str(out)]) == 0
    assert sorted(counted["track"]) == ["milliken6", "mitchel10"]  # drop 26's clips only
    for f in ("drop16/report.md", "drop26/report.md", "drop26/fit.json", "campaign.json",
              "campaign.md", "cdyn_vs_roll.png"):
        assert (out / f).is_file(), f
    doc = json.loads((out / "campaign.json").read_text())
    rows = {r["drop"]: r for r in doc["cdyn_vs_roll"]}
    assert set(rows) == {"drop16", "drop26"}
    assert rows["drop16"]["p_rps"] == pytest.approx(1.32, abs=0.03)
    assert rows["drop26"]["p_rps"] == pytest.approx(2.61, abs=0.05)
    camp = doc["campaigns"]["model3"]
    assert camp["drops"] == ["drop16", "drop26"] and camp["campaign_fit"] is not None
    assert set(camp["campaign_fit"]["params"]) == {"C_dyn", "C_malpha", "C_Lalpha", "C_D"}
    assert doc["named_cause"] in ("magnus", "none")
    assert doc["named_cause"] == camp["diagnosis"]["named_cause"]
    assert {"cdyn_vs_roll", "gain", "evidence"} <= set(camp["diagnosis"])
    md = (out / "campaign.md").read_text()
    assert "![cdyn_vs_roll](cdyn_vs_roll.png)" in md and "drop26/report.md" in md


def test_missing_manifest_is_exit_2(tmp_path, capsys):
    assert main([str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "manifest not found" in capsys.readouterr().err


def test_dask_cluster_run_is_the_local_run(first_run, short_drop, tmp_path, capsys):
    """--scheduler on a two-process LocalCluster: the same files byte for byte as the local
    run (same --workers), and the stages computed on the workers cached by the client."""
    distributed = pytest.importorskip("distributed")
    res = tmp_path / "res"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        assert main([str(short_drop / "manifest.toml"), "--out", str(res),
                     "--scheduler", cluster.scheduler_address]) == 0
    for f in ("fused.csv", "fit.json", "diagnosis.json", "tracks/mitchel10.csv",
              "tracks/milliken6.csv"):
        assert (res / f).read_bytes() == (first_run / f).read_bytes(), f
    assert len(list((res / ".cache" / "track").glob("*.json"))) == 2
    assert len(list((res / ".cache" / "fit").glob("*.json"))) == 1
    assert len(list((res / ".cache" / "diagnose").glob("*.json"))) == 1
    capsys.readouterr()
    assert main([str(short_drop / "manifest.toml"), "--out", str(res),
                 "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("annulus-drop: error: --scheduler: cannot connect"), err


def test_one_worker_gives_the_files_of_two(first_run, short_drop, tmp_path):
    """--workers 1 (every clip read in this process, run after run of frames, and the
    figures drawn here) and the default two (every clip's runs queued on the pool at once,
    the figures drawn on its workers): the same files, byte for byte."""
    res = tmp_path / "res"
    assert main([str(short_drop / "manifest.toml"), "--out", str(res), "--workers", "1",
                 "--no-cache"]) == 0
    for f in (*OUTPUTS, "swerve.png", "swerve.pdf"):
        assert (res / f).read_bytes() == (first_run / f).read_bytes(), f


def test_python_api_returns_tables_and_results(first_run, short_drop, tmp_path):
    """annulus.analyse (its stages from first_run's cache) and annulus.track: DataFrames and
    the fit, the diagnosis, the verdict and report.md."""
    import annulus
    from annulus.diagnose.select import Diagnosis
    from annulus.match import FitResult

    res = tmp_path / "res"
    shutil.copytree(first_run / ".cache", res / ".cache")
    r = annulus.analyse(short_drop / "manifest.toml", out=res)
    assert isinstance(r.fused, pd.DataFrame) and "alpha_t_deg" in r.fused
    assert set(r.tracks) == {"mitchel10", "milliken6"}
    assert all(isinstance(t, pd.DataFrame) for t in r.tracks.values())
    assert isinstance(r.fit, FitResult) and isinstance(r.diagnosis, Diagnosis)
    assert r.report_path == res / "report.md" and r.report_path.is_file()
    assert r.verdict.text().startswith("== drop16: verdict ==\nCause: ")
    t = annulus.track(short_drop / "clips" / "milliken6", camera="milliken6")
    assert isinstance(t, pd.DataFrame)
    assert list(t.columns) == list(r.tracks["milliken6"].columns)
    assert (t.status == "ok").sum() >= 100
