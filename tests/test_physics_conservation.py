"""With aerodynamics off the simulator must conserve energy and angular momentum, and fall
exactly as a body under gravity alone."""

import math

import numpy as np
import pytest

from annulus.physics.sixdof import SimParams, simulate
from annulus.world import model
from annulus.world.registry import G_FT_S2


def _free(**kw):
    sp = SimParams(model("model1"), 1.3, -0.10, aero=False, alpha0_deg=10.0, cone_deg=8.0,
                   cone_az_deg=40.0, **kw)
    return sp, simulate(sp)


@pytest.mark.parametrize("tilt", [0.0, 0.8])
def test_energy_and_angular_momentum_conserved(tilt):
    sp, tr = _free(mass_tilt_deg=tilt, mass_az_deg=30.0)
    I = sp.inertia_body()
    m = sp.model.mass_slug
    w = tr.omega_b
    rot = 0.5 * np.einsum("ni,ij,nj->n", w, I, w)
    energy = 0.5 * m * np.sum(tr.v**2, axis=1) + m * G_FT_S2 * tr.r[:, 2] + rot
    scale = 0.5 * m * np.sum(tr.v[-1] ** 2) + rot[0]
    assert np.max(np.abs(energy - energy[0])) / scale < 1e-8
    H = np.einsum("nij,nj->ni", tr.R, w @ I.T)
    assert np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0]) < 1e-8
    assert rot.std() / rot.mean() < 1e-8


def test_free_fall_is_exact():
    sp, tr = _free()
    z = sp.release_height_ft - 0.5 * G_FT_S2 * tr.t**2
    assert np.max(np.abs(tr.r[:, 2] - z)) < 1e-9
    assert np.max(np.abs(tr.v[:, 2] + G_FT_S2 * tr.t)) < 1e-9
    assert np.max(np.abs(tr.r[:, :2])) < 1e-12
    # the net is reached when z = 7: t = sqrt(2 (466 - 7) / g)
    assert tr.t_net_s == pytest.approx(math.sqrt(2 * 459.0 / G_FT_S2), abs=1e-6)


def test_torque_free_symmetric_top_keeps_its_spin():
    sp, tr = _free()
    assert np.allclose(tr.omega_b[:, 0], tr.omega_b[0, 0], rtol=0, atol=1e-10)
    # transverse body rate turns at (I_x - I)/I p in the body (Euler's equations)
    m = sp.model
    wt = tr.omega_b[:, 1] + 1j * tr.omega_b[:, 2]
    rate = np.polyfit(tr.t, np.unwrap(np.angle(wt)), 1)[0]
    expect = (m.Ix_slug_ft2 - m.I_slug_ft2) / m.I_slug_ft2 * tr.omega_b[0, 0]
    assert rate == pytest.approx(expect, rel=1e-6)
