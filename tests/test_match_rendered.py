"""C_dyn and C_malpha from rendered footage against the truth (issue 5's bars), end to end:
render a clean drop, track, fuse, fit.

One drop of pipelines/clean/ (no effect, the table's coefficients, random film defects), its
whole data segment (about 1 s after release to the net), rendered with only the two 6-in
overhead cameras: the only ones that see the model from 2 s on (the 10-in ones join at about
2-3 s), and with them fusion's two-camera path and a fall fitted to the cameras' heights
alone, no side stations. All five drops on all six cameras: benchmarks/match_rendered.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from annulus.match import DropData, fit_drop
from annulus.pipeline.drop import fuse_drop
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.truth import CDYN_TOL, CMALPHA_TOL, fit_score

ROOT = Path(__file__).resolve().parents[1]
DROP = "model3_p132"
CAMERAS = ["mitchel6", "milliken6"]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    desc = load_description(ROOT / "pipelines" / "clean" / f"{DROP}.toml")
    out = tmp_path_factory.mktemp("clean")
    render_drop(plan_drop(desc, CAMERAS), out, workers=2, progress=False)
    fd = fuse_drop(out / "manifest.toml", workers=2)
    data = DropData.from_track(fd.table, desc.model)
    return desc, fd, data, fit_drop(data)


def test_clean_rendered_drop_meets_the_bars(rendered):
    desc, fd, data, fit = rendered
    assert fd.used["attitude"] == CAMERAS and not fd.used["excluded"]
    # the whole data segment, from 2 s (the first frames at about 1.8 s) to the net
    assert data.t_s[0] <= 2.0 and data.t_s[-1] >= 8.3
    assert np.all(np.diff(data.t_s) < 0.015)
    assert fit.converged and not fit.warnings
    s = fit_score(fit, desc.Cdyn, desc.model.Cmalpha)
    # C_dyn with C_Lalpha at the table's value (the prior mean): within 0.005 of the truth
    assert abs(s["cdyn_cond_err"]) <= CDYN_TOL
    # the truth inside the fit's 2-sigma interval (C_Lalpha free under its prior)
    assert abs(s["cdyn_err"]) <= 2 * s["cdyn_sigma"]
    # C_malpha within 3 %
    assert abs(s["cmalpha_err_pct"]) <= 100 * CMALPHA_TOL
    assert s["pass"]
