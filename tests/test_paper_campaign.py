"""pipelines/paper/: the 13 drops of Jaffe (1971) as descriptions, and the campaign they make.

The descriptions follow WORLD.md's table of the paper's drops (model and roll rate); the
effects are chosen so that, read the paper's way (C_Lα at the table value), the drops'
C_dyn follows the paper: model 1 and the 51.5-deg cone more stable at the higher roll rate
(Magnus), models 2 and 3 the same at both. Checked here on simulated fused tracks (the
simulator plus measured-size noise), without rendering.
"""

import importlib.util
import tomllib
from pathlib import Path

import pytest

from annulus.match import fit_drop, synthetic_track
from annulus.synth.description import load_description

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "pipelines" / "paper"
# drop: (model, p rps), WORLD.md's "The drops in the paper".
TABLE = {"drop15": ("model1", 1.30), "drop23": ("model1", 0.65), "drop10": ("model2", 1.30),
         "drop17": ("model2", 2.66), "drop16": ("model3", 1.32), "drop26": ("model3", 2.61),
         "drop3": ("model3", 1.30), "drop9": ("cone45", 1.31), "drop21": ("cone45", 2.6),
         "drop24": ("cone515", 1.3), "drop18": ("cone515", 2.6), "drop14": ("cone70", 1.32),
         "drop25": ("cone70", 0.61)}


def _descriptions():
    with open(PAPER / "campaign.toml", "rb") as f:
        listed = tomllib.load(f)["drop"]
    return {d.id: d for d in (load_description(PAPER / e["description"]) for e in listed)}


def test_the_thirteen_drops():
    descs = _descriptions()
    assert set(descs) == set(TABLE)
    assert {p.stem for p in PAPER.glob("drop*.toml")} == set(TABLE)
    for did, (mid, p) in TABLE.items():
        assert descs[did].model.id == mid
        assert descs[did].roll_rps == pytest.approx(p, abs=0.03), did
    assert (PAPER / "drop16.toml").read_bytes() == (ROOT / "pipelines" / "drop16.toml"
                                                    ).read_bytes()
    assert descs["drop16"].effect == "periodic_forcing"
    assert {d.effect for d in descs.values() if d.model.id in ("model1", "cone515")} == {
        "magnus"}
    for mid in {m for m, _ in TABLE.values()}:  # one body per model: shared truth
        group = [d for d in descs.values() if d.model.id == mid]
        assert len({d.Cdyn for d in group}) == 1, mid
        if any(d.effect == "magnus" for d in group):
            assert len({d.effect_params for d in group}) == 1, mid


def _paper_reading(desc) -> float:
    """C_dyn of the drop read the paper's way: C_Lα at the table value."""
    fit = fit_drop(synthetic_track(desc.sim_params(), seed=desc.seed), desc.model.id)
    return fit.cdyn_given_clalpha["value"]


def test_campaign_reproduces_the_papers_trends():
    d = _descriptions()
    read = {k: _paper_reading(d[k]) for k in ("drop15", "drop23", "drop24", "drop18",
                                              "drop10", "drop17")}
    # Model 1: -0.15 at 1.30 rps, near -0.11 at 0.65 rps.
    assert read["drop15"] == pytest.approx(-0.15, abs=0.015)
    assert read["drop23"] == pytest.approx(-0.115, abs=0.015)
    # The 51.5-deg cone: -0.2 at 2.6 rps, less stable at 1.3.
    assert read["drop18"] == pytest.approx(-0.20, abs=0.015)
    assert read["drop18"] < read["drop24"] - 0.015
    # Model 2: -0.15 at both roll rates.
    assert read["drop10"] == pytest.approx(-0.15, abs=0.01)
    assert read["drop17"] == pytest.approx(-0.15, abs=0.01)


def test_runner_windows():
    spec = importlib.util.spec_from_file_location("paper_run", PAPER / "run.py")
    run = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run)
    assert len(run.load_campaign()) == 13
    assert run._window(None, None) is None
    assert run._window([2.0, 4.0], None) == (2.0, 4.0)
    assert run._window([2.0, 4.0], (3.0, 7.0)) == (2.0, 4.0)
    assert run._window(None, (3.0, 7.0)) == (3.0, 7.0)
