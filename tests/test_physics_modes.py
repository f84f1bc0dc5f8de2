"""The 6-DOF in the terminal regime against linear theory and the paper's Eq. (1).

The simulator linearises to s² + (H - iP)s - (M + iPT) = 0 plus one more state: the weight
turning the flight path back to the vertical, γ' = kC_Lα ξ - (g/V²)γ, which Eq. (1) leaves out.
"""

import math

import pytest

from annulus.physics.closed_form import closed_form, linear_modes
from annulus.physics.sixdof import SimParams
from annulus.world import model
from simkit import slow_mode_fit, terminal_run

CASES = [("model3", 1.32, -0.10), ("cone70", 1.32, -0.05), ("model2", 2.66, -0.15),
         ("cone45", 2.6, -0.15), ("model1", 1.30, -0.15)]


@pytest.mark.parametrize("mid,p,cdyn", CASES)
def test_sixdof_matches_linear_theory(mid, p, cdyn):
    m = model(mid)
    ob, x = terminal_run(SimParams(m, p, cdyn))
    rate, lam = slow_mode_fit(ob, x)
    slow = linear_modes(m, 2 * math.pi * p, cdyn)[0]
    # B-azimuth phase turns opposite to arg ξ, so its rate is -φ2'.
    assert rate == pytest.approx(-slow.imag, rel=0.01)
    assert lam == pytest.approx(slow.real, rel=0.05, abs=2e-5)


@pytest.mark.parametrize("mid,p,cdyn", CASES)
def test_eq1_is_linear_theory_without_gravity(mid, p, cdyn):
    m = model(mid)
    cf = closed_form(m, 2 * math.pi * p, cdyn)
    slow, fast, _ = linear_modes(m, 2 * math.pi * p, cdyn, gravity=False)
    assert slow.imag == pytest.approx(cf.phi2, rel=0.005)
    assert fast.imag == pytest.approx(cf.phi1, rel=0.005)
    assert slow.real == pytest.approx(cf.lambda2, rel=0.01, abs=2e-6)
    assert fast.real == pytest.approx(cf.lambda1, rel=0.01, abs=2e-6)


@pytest.mark.parametrize("mid,p,cdyn", CASES)
def test_sixdof_against_eq1(mid, p, cdyn):
    """Eq. (1) itself: the gravity term it omits costs it 1-2% in rate and 5-8% in growth."""
    m = model(mid)
    ob, x = terminal_run(SimParams(m, p, cdyn))
    rate, lam = slow_mode_fit(ob, x)
    cf = closed_form(m, 2 * math.pi * p, cdyn)
    assert rate == pytest.approx(-cf.phi2, rel=0.025)
    assert lam == pytest.approx(cf.lambda2, rel=0.10)


def test_magnus_enters_as_linear_theory_says():
    m = model("model3")
    for cmpa in (-0.01, 0.01):
        ob, x = terminal_run(SimParams(m, 2.61, -0.10, Cmpalpha=cmpa), alpha_deg=0.02, t_max=16)
        rate, lam = slow_mode_fit(ob, x)
        slow = linear_modes(m, 2 * math.pi * 2.61, -0.10, Cmpalpha=cmpa)[0]
        assert lam == pytest.approx(slow.real, rel=0.05)
        assert rate == pytest.approx(-slow.imag, rel=0.01)
