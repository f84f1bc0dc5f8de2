"""The campaign figure (C_dyn against roll rate, as the paper's Fig. 8) and the campaign's
files, on fabricated numbers."""

import json
from pathlib import Path
from types import SimpleNamespace

import matplotlib.image as mpimg
import numpy as np
import pandas as pd

from annulus.match.fit import Estimate
from annulus.report import figures
from annulus.report.campaign import write_campaign


def _drops() -> pd.DataFrame:
    return pd.DataFrame({
        "drop": ["15", "23", "16", "26", "14"],
        "model": ["model1", "model1", "model3", "model3", "cone70"],
        "p_rps": [1.30, 0.65, 1.32, 2.61, 1.32], "sigma_p_rps": [0.01] * 5,
        "Cdyn": [-0.15, -0.11, -0.10, -0.10, -0.05],
        "sigma_Cdyn": [0.007, 0.007, 0.006, 0.016, 0.01],
        "Cdyn_cond": [-0.152, -0.118, -0.10, -0.101, -0.05],
        "sigma_Cdyn_cond": [0.003] * 5})


def test_cdyn_vs_roll_figure(tmp_path, monkeypatch):
    seen = {}
    save = figures._save

    def keep(fig, path):
        seen["axes"] = [(a.get_xlabel(), a.get_ylabel(), a.get_title()) for a in fig.axes]
        seen["ylim"] = fig.axes[0].get_ylim()
        seen["legend"] = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
        return save(fig, path)

    monkeypatch.setattr(figures, "_save", keep)
    path, text = figures.cdyn_vs_roll(_drops(), {"model1": (-0.13, 0.01), "model3": None,
                                                 "cone70": None}, tmp_path / "c.png")
    assert path.is_file() and mpimg.imread(path).shape[1] > 800
    (x0, y0, _), (x1, _, _) = seen["axes"]
    assert x0 == x1 == "roll rate p (rev/s)" and "C_dyn" in y0 and "per rad" in y0
    assert any(lbl.startswith("model1 (drops") for lbl in seen["legend"])
    assert any("campaign fit" in lbl for lbl in seen["legend"])
    assert "roll rate" in text and text.endswith(".")
    # Without the conditional column: one panel; a failed fit far off scale stays legible.
    wild = _drops().drop(columns=["Cdyn_cond", "sigma_Cdyn_cond"])
    wild.loc[2, ["Cdyn", "sigma_Cdyn"]] = [-2.45, 4.3]
    path2, _ = figures.cdyn_vs_roll(wild, None, tmp_path / "d.png")
    assert path2.is_file() and len(seen["axes"]) == 1
    assert seen["ylim"][0] >= figures.CDYN_RANGE[0] - 0.05


def _result(did, mid, p, cdyn):
    fit = SimpleNamespace(p_rps=p, params={"Cdyn": Estimate(cdyn, 0.01),
                                           "Cmalpha": Estimate(-0.13, 0.002),
                                           "CLalpha": Estimate(-0.6, 0.1)},
                          cdyn_given_clalpha={"clalpha": -0.6, "value": cdyn - 0.01,
                                              "sigma": 0.004, "slope": 0.2},
                          rms_deg=0.08, n=500, converged=True, warnings=())
    return SimpleNamespace(id=did, model=SimpleNamespace(id=mid), fit=fit,
                           data=SimpleNamespace(p_sigma_rps=0.004), nominal_roll_rps=round(p, 1),
                           diagnosis=None, verdict=None)


def test_write_campaign_groups_by_model(tmp_path):
    results = [_result("drop15", "model1", 1.3, -0.15), _result("drop23", "model1", 0.65, -0.11),
               _result("drop14", "cone70", 1.32, -0.05)]
    for r in results:
        r.folder = tmp_path / r.id
    calls = []

    def fake_campaign(datas):
        calls.append(len(datas))
        return SimpleNamespace(to_json=lambda: {"params": {"Cdyn": {"value": -0.13}}},
                               value=lambda k: -0.13, sigma=lambda k: 0.01, converged=True,
                               params={"Cdyn": Estimate(-0.13, 0.01)}, not_identifiable={})

    doc = write_campaign(tmp_path, results, fake_campaign,
                         lambda o: json.dumps(o, indent=2, default=float))
    assert calls == [2]  # model1 only: cone70 has one drop
    on_disk = json.loads((tmp_path / "campaign.json").read_text())
    assert on_disk == json.loads(json.dumps(doc, default=float))
    assert [r["drop"] for r in on_disk["cdyn_vs_roll"]] == ["drop15", "drop23", "drop14"]
    assert on_disk["campaigns"]["model1"]["campaign_fit"]["params"]["C_dyn"]["value"] == -0.13
    assert "Cdyn" not in json.dumps(on_disk)
    assert on_disk["campaigns"]["cone70"]["campaign_fit"] is None
    assert on_disk["cdyn_vs_roll"][0]["report"] == str(Path("drop15") / "report.md")
    md = (tmp_path / "campaign.md").read_text()
    assert "![cdyn_vs_roll](cdyn_vs_roll.png)" in md and "one drop: no campaign fit" in md
    assert (tmp_path / "cdyn_vs_roll.png").is_file()
    assert np.isclose(on_disk["cdyn_vs_roll"][1]["p_rps"], 0.65)
