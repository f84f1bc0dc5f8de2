"""What a user meets, cheaply: file modes under umask 022, the drop JSON documents'
metadata, the Python API's return types, `python -m annulus` and every command's --version
and --help."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import annulus
from annulus.footage.atomic import write_bytes, write_text

ROOT = Path(__file__).resolve().parents[1]
META = ["drop", "model", "annulus_version", "schema_version", "inputs_digest"]


@pytest.fixture
def umask022():
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


def test_outputs_honour_the_umask(tmp_path, umask022):
    from annulus.report.figures import alpha_beta

    write_text(tmp_path / "a.json", "{}\n")
    write_bytes(tmp_path / "sub" / "b.bin", b"x")
    write_text(tmp_path / "a.json", "{}\n")  # replacing keeps the mode
    t = np.linspace(0, 1, 50)
    fused = pd.DataFrame({"alpha_t_deg": 2 + t, "phase_deg": 360 * t})
    alpha_beta(fused, tmp_path / "ab.png")
    for f in ("a.json", "sub/b.bin", "ab.png", "ab.pdf"):
        assert (tmp_path / f).stat().st_mode & 0o777 == 0o644, f
    os.umask(0o077)
    write_text(tmp_path / "private.txt", "x")
    assert (tmp_path / "private.txt").stat().st_mode & 0o777 == 0o600


class _Stub:
    def __init__(self, doc):
        self.doc = doc

    def to_json(self):
        return dict(self.doc)


def test_drop_documents_carry_their_metadata():
    from annulus.report.drop import diagnosis_document, fit_document, json_text, metadata
    from annulus.report.verdict import verdict

    fit = {"model": "model3", "params": {"Cdyn": {"value": -0.1, "sigma": 0.01}},
           "rms_deg": 0.02, "converged": True, "warnings": []}
    diag = {"named_cause": "none", "noise_floor_deg": 0.02, "extended": None,
            "baseline": {"rms_deg": 0.02, "C_dyn": -0.1, "C_dyn_sigma": 0.01}}
    meta = metadata("drop16", "model3", "ab" * 32)
    fdoc = json.loads(json_text(fit_document(_Stub(fit), meta)))
    ddoc = json.loads(json_text(diagnosis_document(_Stub(diag), meta,
                                                   verdict(fit, diag, "drop16"))))
    for doc in (fdoc, ddoc):
        assert list(doc)[:5] == META
        assert doc["annulus_version"] == annulus.__version__ and doc["schema_version"] == 1
        assert doc["drop"] == "drop16" and doc["model"] == "model3"
    assert "baseline" in fdoc["fit"] and fdoc["params"]["C_dyn"]["value"] == -0.1
    assert verdict(fdoc, ddoc).cdyn == -0.1   # the files read back give the same verdict
    assert ddoc["verdict"]["model"] == "baseline" and ddoc["verdict"]["C_dyn"] == -0.1


def test_inputs_digest_follows_the_content(tmp_path):
    from annulus.footage.manifest import read_manifest
    from annulus.report.drop import inputs_digest

    for name in ("a", "b"):
        clip = tmp_path / name / "clips" / "mitchel10"
        clip.mkdir(parents=True)
        (clip / "frame_000000.png").write_bytes(b"frame")
        (tmp_path / name / "manifest.toml").write_text(
            '[drop]\nid = "drop16"\nmodel = "model3"\nnominal_roll_rps = 1.3\n'
            'release_height_ft = 466.0\n'
            '[clips]\ntop = ["clips/mitchel10"]\nside = []\n')
    a, b = (read_manifest(tmp_path / n / "manifest.toml", check_clips=False)
            for n in ("a", "b"))
    assert inputs_digest(a) == inputs_digest(b)  # moved, same content
    (tmp_path / "b" / "clips" / "mitchel10" / "frame_000000.png").write_bytes(b"other")
    assert inputs_digest(a) != inputs_digest(b)


def test_simulate_returns_a_dataframe():
    df = annulus.simulate("model3", roll_rps=1.32, cdyn=-0.10)
    assert isinstance(df, pd.DataFrame)
    assert {"t_s", "z_ft", "speed_fps", "alpha_t_deg", "phase_deg", "p_rps"} <= set(df.columns)
    assert df.t_s.iloc[0] == 0.0 and df.alpha_t_deg.iloc[0] == pytest.approx(4.0)


def test_import_annulus_stays_light():
    code = ("import sys, annulus; heavy = [m for m in ('pandas', 'scipy', 'numba', 'cv2', "
            "'matplotlib', 'rerun') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=_env(), check=True).stdout
    assert out.strip() == "[]"


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT / "src"))


def test_python_m_annulus_version():
    r = subprocess.run([sys.executable, "-m", "annulus", "--version"], capture_output=True,
                       text=True, env=_env(), check=False)
    assert r.returncode == 0 and r.stdout.strip() == f"annulus {annulus.__version__}"


@pytest.mark.parametrize("cmd", ["drop", "demo", "track", "sim", "synth"])
def test_every_command_has_version_help_defaults_and_an_example(cmd, capsys):
    import importlib

    main = importlib.import_module(f"annulus.cli.{cmd}").main
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"annulus-{cmd} (annulus) {annulus.__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert f"example:\n  annulus-{cmd} " in out
    if cmd in ("drop", "demo", "track"):
        assert "(default: " in out


def test_python_m_annulus_dispatches(capsys):
    from annulus.__main__ import main

    assert main(["sim", "--model", "model3", "--roll-rps", "1.32", "--cdyn", "-0.1"]) == 0
    assert capsys.readouterr().out.startswith("t_s,z_ft,speed_fps,alpha_t_deg")
    assert main(["nosuch"]) == 2


def test_annulus_track_is_the_api_even_once_the_package_is_imported():
    import annulus.track.run  # makes the subpackage annulus's attribute

    assert callable(annulus.track)
    with pytest.raises(annulus.errors.InputError, match="clip not found"):
        annulus.track("/nonexistent/clip", camera="mitchel10")


def test_a_truncated_png_is_a_note_not_libpng_chatter(tmp_path, capfd):
    import cv2

    from annulus.footage.frames import FrameSource

    # cut in the middle of its image data: cv2.imread alone prints "libpng error: Read Error"
    img = np.random.default_rng(0).integers(0, 255, (400, 500)).astype(np.uint8)
    for k in range(3):
        assert cv2.imwrite(str(tmp_path / f"frame_{k:06d}.png"), img)
    f = tmp_path / "frame_000001.png"
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    frames = list(FrameSource(tmp_path))
    assert [fr.image is None for fr in frames] == [False, True, False]
    assert frames[1].problem == "unreadable or truncated image"
    assert "libpng" not in capfd.readouterr().err


def test_recording_is_named_with_the_verdict_and_both_models(tmp_path):
    """A small recording: named by the drop id, the verdict as properties, the baseline's
    and the extended model's series side by side, roll as a rate."""
    from rerun.chunk import RrdReader

    from annulus.report.verdict import verdict
    from annulus.viz import recording as rec_mod

    v = verdict({"params": {"Cdyn": {"value": -0.7, "sigma": 0.05}}, "warnings": []},
                {"named_cause": "periodic_forcing", "noise_floor_deg": 0.017,
                 "baseline": {"rms_deg": 0.95},
                 "extended": {"C_dyn": -0.093, "C_dyn_sigma": 0.005, "rms_deg": 0.014}},
                "drop16")
    t = np.arange(0.0, 2.0, 0.01)
    obs = pd.DataFrame({"t_s": t, "alpha_t_deg": 3 + t, "phase_deg": 100 * t % 360,
                        "roll_deg": 475 * t % 360, "p_rps": np.full(len(t), 1.32)})
    path = tmp_path / "drop.rrd"
    rec = rec_mod.new_recording("annulus-drop")
    rec_mod.save(rec, path, rec_mod.drop_blueprint(["mitchel10"]))
    rec_mod.log_verdict(rec, "drop16", v)
    rec_mod.log_track_series(rec, obs.drop(columns=["p_rps"]), "mitchel10")
    rec_mod.log_sim(rec, obs, "baseline", "baseline 6-DOF fit (rejected)")
    rec_mod.log_sim(rec, obs, "extended", "extended model: baseline + periodic_forcing")
    rec.flush()
    rec.disconnect()
    schema = RrdReader(path).store().schema()
    paths = {str(p) for p in schema.entity_paths()}
    for p in ("/sim/alpha_t/baseline", "/sim/alpha_t/extended", "/sim/roll_rate/extended",
              "/track/roll_rate/mitchel10"):
        assert p in paths, p
    cols = set(schema.column_names())
    assert {"property:RecordingInfo:name", "property:verdict:headline",
            "property:verdict:C_dyn", "property:verdict:named_causes"} <= cols, cols
    rate = rec_mod.roll_rate_rps(t, obs.roll_deg.to_numpy())
    assert np.nanmax(np.abs(rate - 475 / 360)) < 1e-6   # the sawtooth's slope, not its teeth


def test_a_singular_covariance_gives_no_runtime_warning(monkeypatch):
    """The diagnosis's fits meet singular covariances (safe_inverse's inf): C_dyn's slope
    along C_Lalpha is then 0, not inf/inf's RuntimeWarning (the one every run printed)."""
    from annulus.diagnose import xifit
    from annulus.diagnose.extensions import EXTENSIONS
    from annulus.diagnose.synthetic import synthetic_input
    from annulus.physics.sixdof import SimParams
    from annulus.world.registry import model

    inp = synthetic_input(SimParams(model("model3"), 1.32, -0.1), seed=0, t0_s=3.0)
    monkeypatch.setattr(xifit, "safe_inverse", lambda F: np.full(np.shape(F), np.inf))
    f = xifit.fit_xi(inp, {"Cdyn": -0.1, "Cmalpha": -0.13, "CLalpha": -0.6,
                           "alpha0_x_deg": 4.0, "alpha0_y_deg": 0.0},
                     EXTENSIONS["none"], max_nfev=3)   # filterwarnings=error: no warning
    assert f.cdyn_given_clalpha[0] == f.theta["Cdyn"]


def test_progress_off_a_terminal_is_a_plain_line_now_and_then():
    import io

    from annulus.progress import Progress

    s = io.StringIO()
    with Progress(None, "annulus-drop: d: tracking", stream=s, every_s=3600) as bar:
        bar.add_total(100)
        bar.update(40)
        bar.update(60)
    assert s.getvalue().splitlines() == [s.getvalue().splitlines()[0]]  # only the last count
    assert s.getvalue().startswith("annulus-drop: d: tracking: 100/100 frames, ")
    s = io.StringIO()
    with pytest.raises(ValueError), Progress(10, "x", stream=s, every_s=3600) as bar:
        bar.update(3)
        raise ValueError
    assert s.getvalue() == ""   # an error's line stays the last word


def test_a_figure_drawn_elsewhere_is_the_figure_drawn_here(tmp_path):
    """`figures.drawn` (a pool worker's side) writes nothing and keeps the bytes that drawing
    the figure here writes; `figures.written` puts them where the figure goes."""
    from annulus.report import figures

    t = np.linspace(0.0, 2.0, 200)
    r = 0.05 * np.sin(2 * np.pi * 3.0 * t)
    here = figures.residuals(t, r, {"p": 1.3}, tmp_path / "here.png")
    d = figures.drawn(figures.residuals, t, r, {"p": 1.3}, tmp_path / "there.png")
    assert not (tmp_path / "there.png").exists() and not (tmp_path / "there.pdf").exists()
    assert d.png == (tmp_path / "here.png").read_bytes()
    assert d.pdf == (tmp_path / "here.pdf").read_bytes()
    assert figures.written(d) == (tmp_path / "there.png", here[1])
    assert (tmp_path / "there.pdf").read_bytes() == d.pdf
