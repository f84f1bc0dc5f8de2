"""annulus-drop end to end on a short rendered drop: every output file and its schema, and
the recording's entities read back with rerun's own reader."""

import json
from pathlib import Path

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


def test_drop_outputs(short_drop, tmp_path, capsys):
    from rerun.chunk import RrdReader

    res = tmp_path / "res"
    assert main([str(short_drop / "manifest.toml"), "--out", str(res), "--rerun"]) == 0
    for f in ("tracks/mitchel10.csv", "tracks/milliken6.csv", "fused.csv", "bias.json",
              "fit.json", "report.md", "alpha_vs_impact.png", "alpha_beta.png",
              "residuals.png", "drop.rrd"):
        assert (res / f).is_file(), f
    fused = pd.read_csv(res / "fused.csv")
    assert list(fused.columns) == ["t_s", "x_ft", "speed_fps", "alpha_t_deg", "sigma_alpha_deg",
                                   "phase_deg", "roll_deg", "p_rps", "n_cameras"]
    fit = json.loads((res / "fit.json").read_text())
    for k in ("model", "params", "correlation", "rms_deg", "n", "converged", "fixed"):
        assert k in fit
    assert set(fit["params"]["Cdyn"]) >= {"value", "sigma"}
    report = (res / "report.md").read_text()
    assert "C_dyn" in report and "![alpha_vs_impact](alpha_vs_impact.png)" in report
    paths = {str(p) for p in RrdReader(res / "drop.rrd").store().schema().entity_paths()}
    for p in ("/track/alpha_t/fused", "/track/alpha_t/mitchel10", "/sim/alpha_t"):
        assert p in paths


def test_missing_manifest_is_exit_2(tmp_path, capsys):
    assert main([str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "manifest not found" in capsys.readouterr().err
