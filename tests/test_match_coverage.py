"""Coverage of the fit's uncertainty at the measurement level.

Drops of the paper's five clean cases with the truth drawn at random around them: C_dyn within
±0.02 of the paper's value, C_mα within ±10% of the table's, C_Lα from the fit's own prior
(table value, sigma 0.1), roll rate ±3%, release tilt, phase and coning at random; noise of the
measured size (0.05-0.1 deg per component), white or AR(1)-correlated over 20 or 50 ms (as a
fusion that smooths neighbouring frames would leave it). The 1-sigma interval of C_dyn must
cover the truth 60-76% of the time.

With N drops the covered fraction of a calibrated interval scatters by ((0.68·0.32)/N)^½;
N = 100 puts the 60-76% window at about ±1.7 of that scatter (a calibrated fit passes ~92% of
seeds), and the mean of z² (1 ± 0.14 for N = 100) is checked beside it.
"""

from __future__ import annotations

import numpy as np
import pytest

from annulus.match.fit import fit_drop
from annulus.match.synthetic import synthetic_track
from annulus.physics.sixdof import SimParams
from annulus.world.registry import model

CASES = [("model1", 0.65, -0.11), ("model1", 1.30, -0.15), ("model3", 1.32, -0.10),
         ("model3", 2.61, -0.10), ("cone70", 1.32, -0.05)]
N_DROPS = 100


def _drop(rng: np.random.Generator, k: int):
    mid, p, cdyn = CASES[k % len(CASES)]
    m = model(mid)
    sp = SimParams(m, p * rng.uniform(0.97, 1.03), cdyn + rng.uniform(-0.02, 0.02),
                   Cmalpha=m.Cmalpha * rng.uniform(0.9, 1.1),
                   CLalpha=m.CLalpha + 0.1 * rng.standard_normal(),
                   alpha0_deg=rng.uniform(2.0, 7.0), phase0_deg=rng.uniform(0, 360),
                   cone_deg=rng.uniform(0.0, 2.0), cone_az_deg=rng.uniform(0, 360))
    track = synthetic_track(sp, seed=int(rng.integers(1 << 30)),
                            noise_deg=rng.uniform(0.05, 0.10),
                            corr_time_s=float(rng.choice([0.0, 0.02, 0.05])))
    return sp, track


@pytest.fixture(scope="module")
def z_scores():
    rng = np.random.default_rng(20260614)
    z = {"Cdyn": [], "Cmalpha": [], "CLalpha": []}
    conv = []
    for k in range(N_DROPS):
        sp, track = _drop(rng, k)
        fit = fit_drop(track, sp.model.id)
        conv.append(fit.converged)
        for name, zs in z.items():
            zs.append((fit.value(name) - sp.coeff(name)) / fit.sigma(name))
    return {k: np.array(v) for k, v in z.items()}, np.array(conv)


@pytest.mark.slow  # z_scores: 50-100 s of fits on a loaded machine
def test_cdyn_one_sigma_coverage(z_scores):
    z, conv = z_scores
    assert conv.all()
    cover = np.mean(np.abs(z["Cdyn"]) < 1)
    assert 0.60 <= cover <= 0.76, f"C_dyn 1-sigma coverage {cover:.0%}"
    assert 0.70 < np.mean(z["Cdyn"] ** 2) < 1.40
    assert np.abs(z["Cdyn"]).max() < 4.5  # no fit lost in a wrong valley


@pytest.mark.slow  # z_scores
def test_other_coefficients_are_calibrated_too(z_scores):
    z, _ = z_scores
    for name in ("Cmalpha", "CLalpha"):
        cover = np.mean(np.abs(z[name]) < 1)
        assert 0.55 <= cover <= 0.80, f"{name} 1-sigma coverage {cover:.0%}"
        assert 0.60 < np.mean(z[name] ** 2) < 1.60
