"""With aerodynamics off the simulator must conserve energy and angular momentum, and fall
exactly as a body under gravity alone."""

import math
from dataclasses import replace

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


def test_states_between_steps_are_the_finer_runs():
    """`states_at` on the run's own grid gives its states exactly; between the grid points
    it gives a run at a quarter of the step: position and velocity to rounding (free of
    aerodynamics the fall is a parabola, which the Hermite cubic holds exactly), attitude to
    the two runs' own difference at the grid points (1e-8; a lerp of the quaternion would
    be off by 1e-4 at 8 rad/s), the body rates to their lerp's (omega dt)^2 / 8 omega."""
    from annulus.physics.rigid import quat_to_matrix

    sp, tr = _free(dt_s=0.004, t_max_s=1.0)
    k = np.arange(0, len(tr.t), 7)
    r, v, R, w = tr.states_at(tr.t[k])
    assert np.array_equal(r, tr.r[k]) and np.array_equal(v, tr.v[k])
    assert np.allclose(R, quat_to_matrix(tr.y[k, 6:10]), rtol=0, atol=1e-15)
    assert np.array_equal(w, tr.omega_b[k])
    fine = simulate(replace(sp, dt_s=0.001))
    t = tr.t[:-1][k[:-1]] + 0.002                      # midway between two steps
    got, want = tr.states_at(t), fine.states_at(t)     # fine's grid holds these times
    for a, b, tol in zip(got, want, (1e-11, 1e-11, 3e-8, 1e-3)):
        assert np.max(np.abs(a - b)) < tol
