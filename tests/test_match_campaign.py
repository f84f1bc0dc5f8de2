"""Campaign fit: shared coefficients of one model from several synthetic drops."""

from __future__ import annotations

import json

import numpy as np
import pytest

from annulus.match.campaign import fit_campaign
from annulus.match.synthetic import synthetic_track
from annulus.physics.sixdof import SimParams
from annulus.world.registry import model

# A model3 whose C_Lα and C_mα are not the table's (-0.60, -0.13): the campaign must find them.
TRUTH = {"Cdyn": -0.10, "Cmalpha": -0.135, "CLalpha": -0.55}
RELEASES = [(4.0, 30.0, 0.8, 100.0), (2.5, 200.0, 0.3, 300.0), (3.0, 310.0, 1.2, 45.0)]


def _tracks(rolls, seed0):
    m = model("model3")
    sps, tracks = [], []
    for k, (p, (a0, f0, c, caz)) in enumerate(zip(rolls, RELEASES)):
        sp = SimParams(m, p, TRUTH["Cdyn"], Cmalpha=TRUTH["Cmalpha"], CLalpha=TRUTH["CLalpha"],
                       alpha0_deg=a0, phase0_deg=f0, cone_deg=c, cone_az_deg=caz)
        sps.append(sp)
        tracks.append(synthetic_track(sp, seed=seed0 + k, noise_deg=0.07, corr_time_s=0.02))
    return sps, tracks


@pytest.fixture(scope="module")
def mixed():
    sps, tracks = _tracks([1.32, 2.61, 1.30], 40)  # drops 16, 26 and 3 of the paper
    return sps, fit_campaign(tracks, "model3")


def test_campaign_recovers_shared_coefficients(mixed):
    sps, res = mixed
    assert res.converged
    for name, truth in TRUTH.items():
        assert abs(res.value(name) - truth) < 2.5 * res.sigma(name), name
    assert abs(res.value("Cdyn") - TRUTH["Cdyn"]) < 0.003
    assert abs(res.value("CLalpha") - TRUTH["CLalpha"]) < 0.01
    assert abs(res.value("Cmalpha") / TRUTH["Cmalpha"] - 1) < 0.01
    assert not res.not_identifiable
    # Three drops pin C_dyn better than any one of them.
    assert res.sigma("Cdyn") < 0.5 * min(s.sigma("Cdyn") for s in res.singles)
    for sp, d in zip(sps, res.drops):
        assert d["p_rps"] == pytest.approx(sp.p_rps, abs=0.002)
        a = d["params"]["alpha0_deg"]
        assert abs(a.value - sp.alpha0_deg) < 3 * a.sigma
        assert 0.06 < d["rms_deg"] < 0.09


def test_two_roll_rates_break_the_clalpha_cdyn_degeneracy(mixed):
    _, res = mixed
    _, tracks = _tracks([1.32, 1.32, 1.30], 60)
    same = fit_campaign(tracks, "model3")
    i, j = same.names.index("Cdyn"), same.names.index("CLalpha")
    assert abs(res.correlation[i, j]) < abs(same.correlation[i, j])
    assert res.sigma("Cdyn") < same.sigma("Cdyn")
    assert abs(same.value("Cdyn") - TRUTH["Cdyn"]) < 2.5 * same.sigma("Cdyn")


def test_campaign_json(mixed):
    _, res = mixed
    js = json.loads(json.dumps(res.to_json(), allow_nan=False))
    assert js["model"] == "model3" and len(js["drops"]) == 3
    assert set(js["params"]) == set(TRUTH) | {"CD"}
    C = np.array(js["correlation"]["matrix"])
    assert np.allclose(C, C.T) and np.allclose(np.diag(C), 1.0)
    assert js["n"] == sum(d["n"] for d in js["drops"])
