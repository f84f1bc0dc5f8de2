"""The paper's numbers: Fig. 1 (model1 drop), drop 16's closed form and Eq. (2) inversion."""

import math

import numpy as np
import pytest

from annulus.physics.closed_form import closed_form, cmalpha_from_precession
from annulus.physics.observables import observables
from annulus.physics.sixdof import SimParams, simulate
from annulus.world import model


@pytest.fixture(scope="module")
def fig1():
    sp = SimParams(model("model1"), 1.27, -0.10)
    return sp, simulate(sp)


def test_fig1_terminal_speed(fig1):
    sp, _ = fig1
    assert sp.model.terminal_speed_fps() == pytest.approx(65.0, abs=1.0)


def test_fig1_three_seconds(fig1):
    sp, tr = fig1
    ob = observables(tr, np.array([3.0]))
    dropped = sp.release_height_ft - ob.z_ft[0]
    assert dropped == pytest.approx(110.0, abs=3.0)
    frac = ob.speed_fps[0] / sp.model.terminal_speed_fps()
    assert 0.88 <= frac <= 0.91
    # quadratic drag with constant C_D has the closed form V = V_t tanh(g t / V_t)
    vt = sp.model.terminal_speed_fps()
    assert frac == pytest.approx(math.tanh(32.174 * 3.0 / vt), abs=2e-3)


def test_fig1_net_time(fig1):
    _, tr = fig1
    assert tr.t_net_s == pytest.approx(8.5, abs=0.15)


def test_drop16_closed_form_rates():
    cf = closed_form(model("model3"), 8.3, -0.10)
    assert cf.phi1 == pytest.approx(0.307, abs=0.003)
    assert cf.phi2 == pytest.approx(-0.0488, abs=0.0008)
    assert abs(cf.ratio) == pytest.approx(6.4, abs=0.2)


def test_drop16_eq2_inversion():
    m = model("model3")
    # The paper: 0.534 rps measured, converted with the side cameras' mean speed to -0.0520 rad/ft.
    V = 2 * math.pi * 0.534 / 0.0520
    assert cmalpha_from_precession(m, 8.3, -0.0520, V) == pytest.approx(-0.14, abs=0.005)


def test_eq2_inverts_closed_form():
    m = model("cone70")
    cf = closed_form(m, 2 * math.pi * 1.32, -0.05, Cmalpha=-0.117)
    assert cmalpha_from_precession(m, 2 * math.pi * 1.32, cf.phi2, cf.V_fps) == pytest.approx(
        -0.117, rel=1e-9)


def test_closed_form_K_reproduces_initial_state():
    cf = closed_form(model("model3"), 8.3, -0.10)
    xi0, dxi0 = 0.05 + 0.02j, 0.003 - 0.001j
    K1, K2 = cf.K(xi0, dxi0)
    assert K1 + K2 == pytest.approx(xi0)
    assert 1j * (cf.phi1 * K1 + cf.phi2 * K2) == pytest.approx(dxi0)
