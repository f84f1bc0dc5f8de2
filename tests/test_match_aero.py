"""Aerodynamics from the data (issue 14), at the measurement level: bodies off the table.

Each drop's body departs from the models table by as much as WORLD.md allows (C_D +-6 %,
C_Lα +-30 %, C_mα +-10 %, uniform); the fit sees the complex yaw, the c.g.'s lateral path
(AR(1) noise of the fused path's measured size and correlation) and C_D from the fall, and
holds the table only as weak priors. The 1-sigma intervals of C_dyn, C_Lα and C_D cover the
truth 60-76 % of the time; the swerve is what pins C_Lα: without it C_dyn's sigma is at
least three times larger, and with it C_dyn does not move with the C_Lα prior's width."""

from __future__ import annotations

import numpy as np
import pytest

from annulus.match.fit import fit_drop
from annulus.match.forward import DropData
from annulus.match.synthetic import fall_cd, synthetic_track
from annulus.physics.sixdof import SimParams
from annulus.world.registry import model

CASES = [("model1", 0.65, -0.11), ("model1", 1.30, -0.15), ("model3", 1.32, -0.10),
         ("model3", 2.61, -0.10), ("cone70", 1.32, -0.05), ("cone515", 1.3, -0.2)]
N_DROPS = 40


def _drop(rng: np.random.Generator, k: int, path: bool = True):
    mid, p, cdyn = CASES[k % len(CASES)]
    m = model(mid)
    sp = SimParams(m, p * rng.uniform(0.97, 1.03), cdyn + rng.uniform(-0.02, 0.02),
                   Cmalpha=m.Cmalpha * rng.uniform(0.9, 1.1),
                   CLalpha=m.CLalpha * rng.uniform(0.7, 1.3), CD=m.CD * rng.uniform(0.94, 1.06),
                   alpha0_deg=rng.uniform(2.0, 7.0), phase0_deg=rng.uniform(0, 360),
                   cone_deg=rng.uniform(0.0, 0.5), cone_az_deg=rng.uniform(0, 360))
    corr = rng.uniform(0.1, 0.8)
    track = synthetic_track(sp, seed=int(rng.integers(1 << 30)),
                            noise_deg=rng.uniform(0.02, 0.08),
                            corr_time_s=float(rng.choice([0.0, 0.02, 0.05])),
                            path_noise_ft=rng.uniform(0.0002, 0.0008), path_corr_s=corr)
    # the path's correlation time as fusion measures it between the cameras, within 10 %
    data = DropData.from_track(track, m, cd_fall=fall_cd(sp, rng), path=path,
                               path_corr_s=corr * rng.uniform(0.9, 1.1))
    return sp, data


@pytest.fixture(scope="module")
def z_scores():
    rng = np.random.default_rng(20261217)
    z = {"Cdyn": [], "CLalpha": [], "CD": [], "Cmalpha": []}
    err = []
    for k in range(N_DROPS):
        sp, data = _drop(rng, k)
        fit = fit_drop(data)
        assert fit.converged
        for name, zs in z.items():
            zs.append((fit.value(name) - sp.coeff(name)) / fit.sigma(name))
        err.append(fit.value("Cdyn") - sp.Cdyn)
    return {k: np.array(v) for k, v in z.items()}, np.array(err)


@pytest.mark.slow  # z_scores: 40 fits, 15-60 s on a loaded machine
@pytest.mark.parametrize("name", ["Cdyn", "CLalpha", "CD"])
def test_one_sigma_coverage_off_the_table(z_scores, name):
    z, _ = z_scores
    cover = np.mean(np.abs(z[name]) < 1)
    assert 0.60 <= cover <= 0.76, f"{name} 1-sigma coverage {cover:.0%}"
    assert 0.6 < np.mean(z[name] ** 2) < 1.6
    assert np.abs(z[name]).max() < 4.5


@pytest.mark.slow  # z_scores
def test_cdyn_stands_without_the_table(z_scores):
    # 25 % off the table in C_Lα moved C_dyn by about 0.06 when C_Lα came from the table
    _, err = z_scores
    assert np.sqrt(np.mean(err ** 2)) < 0.004


def test_the_swerve_identifies_clalpha():
    rng = np.random.default_rng(5)
    sp, data = _drop(rng, 2)
    with_path = fit_drop(data)
    without = fit_drop(DropData.from_track(_track_of(data), sp.model, cd_fall=data.cd_fall,
                                           path=False))
    assert without.sigma("Cdyn") >= 3 * with_path.sigma("Cdyn")
    m = sp.model
    for f in (0.5, 2.0):
        other = fit_drop(data, clalpha_prior=(m.CLalpha, f * 0.15 * abs(m.CLalpha)))
        shift = abs(other.value("Cdyn") - with_path.value("Cdyn"))
        assert shift < 0.3 * with_path.sigma("Cdyn"), f
    assert "CLalpha" not in with_path.not_identifiable


def _track_of(data: DropData):
    import pandas as pd

    return pd.DataFrame({"t_s": data.t_s, "alpha_t_deg": np.abs(data.xi_deg),
                         "phase_deg": np.degrees(np.angle(data.xi_deg)),
                         "sigma_alpha_deg": data.sigma_deg, "p_rps": data.p_rps})
