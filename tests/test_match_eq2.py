"""Eq. (2)'s closed-form check of C_dyn: the slow mode's growth in ln alpha_t against the
distance flown, inverted with C_Lalpha. On a body off the table the table's C_Lalpha reads the
same growth as a C_dyn far off; with the true (fitted) C_Lalpha it lands on the truth."""

import numpy as np
import pytest

from annulus.match.eq2 import cdyn_from_growth, growth_per_ft
from annulus.match.fit import fit_drop
from annulus.match.forward import DropData
from annulus.match.synthetic import fall_cd, synthetic_track
from annulus.physics.observables import observables
from annulus.physics.sixdof import SimParams, simulate
from annulus.world.registry import model

CASES = [("model3", 1.32, -0.10, 1.0), ("model3", 1.32, -0.10, 0.73),
         ("model1", 1.30, -0.15, 1.27), ("model3", 2.61, -0.10, 1.0),
         ("cone70", 1.32, -0.12, 0.78), ("model1", 0.65, -0.11, 1.0)]


@pytest.mark.parametrize("mid,p,cdyn,f_cla", CASES)
def test_growth_inverts_to_the_simulated_cdyn(mid, p, cdyn, f_cla):
    m = model(mid)
    sp = SimParams(m, p, cdyn, CLalpha=m.CLalpha * f_cla, alpha0_deg=4.0)
    o = observables(simulate(sp))
    lam, _, V = growth_per_ft(o.t_s.to_numpy(), o.alpha_t_deg.to_numpy(),
                                o.speed_fps.to_numpy())
    got = cdyn_from_growth(m, p, V, lam, sp.coeff("CLalpha"), sp.coeff("Cmalpha"))
    assert abs(got - cdyn) < 0.006, got
    table = cdyn_from_growth(m, p, V, lam, m.CLalpha, sp.coeff("Cmalpha"))
    if f_cla != 1.0:  # the table's C_Lalpha misreads an off-table body's growth
        assert abs(table - cdyn) > 0.04, table


def test_fit_json_carries_eq2_with_the_fitted_clalpha():
    m = model("model3")
    sp = SimParams(m, 1.32, -0.10, CLalpha=m.CLalpha * 0.75, alpha0_deg=4.0,
                   cone_deg=0.05, cone_az_deg=40.0)
    rng = np.random.default_rng(3)
    track = synthetic_track(sp, seed=3, noise_deg=0.05, path_noise_ft=0.0005,
                            path_corr_s=0.3)
    fit = fit_drop(DropData.from_track(track, m, cd_fall=fall_cd(sp, rng), path_corr_s=0.3))
    e = fit.to_json()["eq2"]
    assert e["C_Lalpha_used"] == pytest.approx(fit.value("CLalpha"))
    assert abs(e["C_dyn"] - sp.Cdyn) < 0.006 + 2.5 * e["sigma_C_dyn"]
    assert abs(e["C_dyn_table_C_Lalpha"] - sp.Cdyn) > 0.04
    # the fitted model's slow-mode growth is the measured one
    assert abs(e["growth_fitted_model_per_ft"] - e["growth_per_ft"]) \
        < 1e-4 + 2.5 * e["sigma_growth_per_ft"]
