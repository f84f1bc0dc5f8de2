"""Each effect of WORLD.md changes the motion as its physics says, and only as it says."""

import math
from dataclasses import replace

import numpy as np
import pytest

from annulus.physics.closed_form import linear_modes
from annulus.physics.effects import EFFECTS, apply_effect, neutral_cdyn, resolve_params
from annulus.physics.observables import observables
from annulus.physics.sixdof import SimParams, simulate
from annulus.world import model
from simkit import complex_yaw, terminal_run

BASE = SimParams(model("model3"), 1.32, -0.10, alpha0_deg=4.0, phase0_deg=20.0)


def _drop(name, **params):
    return observables(simulate(apply_effect(BASE, name, params)))


@pytest.fixture(scope="module")
def base():
    return observables(simulate(BASE))


def _line_power(z, dt, f0, bw=0.15):
    """Power of a complex series within bw of the signed frequency f0 (Hz)."""
    z = (z - z.mean()) * np.hanning(len(z))
    f = np.fft.fftfreq(len(z), dt)
    return np.sum(np.abs(np.fft.fft(z))[np.abs(f - f0) < bw] ** 2)


def _peak_hz(z, dt, lo=0.05):
    """Signed frequency (Hz) of the strongest line of a complex series (+: counter-clockwise
    seen from above, the B-azimuth sense)."""
    z = (z - z.mean()) * np.hanning(len(z))
    f = np.fft.fftfreq(len(z), dt)
    S = np.abs(np.fft.fft(z))
    S[np.abs(f) < lo] = 0
    return f[np.argmax(S)]


def test_every_effect_has_range_and_default():
    for e in EFFECTS.values():
        for k, p in e.params.items():
            assert p.lo <= p.default <= p.hi, (e.name, k)
        assert e.name == "none" or e.size_param is not None


@pytest.mark.parametrize("name", ["light_offset", "camera_pose_error", "none"])
def test_optical_effects_leave_the_body_alone(name, base):
    ob = _drop(name)
    assert np.array_equal(ob.alpha_t_deg, base.alpha_t_deg)
    assert np.array_equal(ob.z_ft, base.z_ft)


@pytest.mark.parametrize("fraction", [0.15, 0.4])
def test_roll_decay_lowers_p_by_its_fraction(fraction, base):
    ob = _drop("roll_decay", fraction=fraction)
    assert ob.p_rps.iloc[-1] / ob.p_rps.iloc[0] == pytest.approx(1 - fraction, abs=0.01)
    assert np.all(np.diff(ob.p_rps) <= 1e-12)
    assert base.p_rps.iloc[-1] == pytest.approx(1.32, abs=1e-6)


def test_air_current_drifts_downwind():
    still = replace(BASE, Cdyn=-0.6, alpha0_deg=0.0)  # no coning: the drift stands alone
    tr0 = simulate(still)
    tr = simulate(apply_effect(still, "air_current", {"speed_fps": 2.0, "az_deg": 90.0}))
    dy = tr.r[-1, 1] - tr0.r[-1, 1]
    dx = tr.r[-1, 0] - tr0.r[-1, 0]
    assert dy > 5.0 and abs(dx) < 0.2 * dy
    # drag relaxes the sideways speed to the air's in about V/g = 2 s
    assert tr.v[-1, 1] == pytest.approx(2.0, abs=0.15)


def _roll_line_gain(sp):
    """How much stronger the line at the roll rate is with sp's effect than without it.
    Roll is right-handed about the downward nose: clockwise from above, negative in B."""
    ob, _ = terminal_run(sp, alpha_deg=0.5, t_max=12)
    ob0, _ = terminal_run(replace(sp, trim_deg=0.0, mass_tilt_deg=0.0), alpha_deg=0.5, t_max=12)
    s = ob.t_s.to_numpy() > 4
    return (_line_power(complex_yaw(ob)[s], 1e-3, -sp.p_rps)
            / _line_power(complex_yaw(ob0)[s], 1e-3, -sp.p_rps))


def test_aero_trim_adds_a_line_at_the_roll_rate():
    sp = apply_effect(BASE, "aero_trim", {"trim_deg": 2.0, "az_deg": 0.0})
    assert _roll_line_gain(sp) > 100
    # nothing at the opposite (prograde-in-B) rate
    ob, _ = terminal_run(sp, alpha_deg=0.5, t_max=12)
    z = complex_yaw(ob)[ob.t_s.to_numpy() > 4]
    assert _line_power(z, 1e-3, +1.32) < 0.01 * _line_power(z, 1e-3, -1.32)


def test_mass_asymmetry_adds_products_of_inertia_and_a_roll_line():
    sp = apply_effect(BASE, "mass_asymmetry", {"tilt_deg": 1.0})
    I = sp.inertia_body()
    assert abs(I[0, 1]) + abs(I[0, 2]) > 1e-5
    assert _roll_line_gain(sp) > 100


def test_nutation_leaves_the_fast_mode(base):
    ob = _drop("nutation", cone_deg=8.0, az_deg=0.0)
    s = (ob.t_s > 2.0) & (ob.t_s < 4.0)
    r = complex_yaw(ob)[s] - complex_yaw(base)[s]
    V = ob.speed_fps[s].mean()
    phi1 = linear_modes(BASE.model, 2 * math.pi * 1.32, -0.10, V_fps=V)[1].imag
    # the fast mode turns with the spin: negative in B azimuth, at phi1' V
    assert _peak_hz(r, 1e-3, lo=0.5) == pytest.approx(-phi1 * V / (2 * math.pi), rel=0.15)
    assert 2.0 < np.degrees(np.abs(r)).max() < 8.0


def test_nonlinear_damping_settles_on_its_limit_cycle():
    unstable = replace(BASE, Cdyn=-0.05)
    lc = 10.0
    sp = apply_effect(unstable, "nonlinear_damping", {"limit_cycle_deg": lc})
    assert sp.cdyn2 < 0 and sp.Cdyn > neutral_cdyn(sp)
    ob, _ = terminal_run(sp, alpha_deg=3.0, t_max=40)
    late = ob.alpha_t_deg[ob.t_s > 30]
    assert late.mean() == pytest.approx(lc, rel=0.15)
    assert late.std() < 1.0


def test_nonlinear_static_changes_precession_with_alpha():
    sp = apply_effect(BASE, "nonlinear_static", {"frac_at_15deg": 0.3})
    assert sp.cma2 * math.radians(15) ** 2 == pytest.approx(0.3 * BASE.model.Cmalpha)
    fast_growth = replace(sp, Cdyn=0.0)
    ob, x = terminal_run(fast_growth, alpha_deg=1.0, t_max=14)
    ph = np.unwrap(np.radians(ob.phase_deg))
    rate = np.gradient(ph, x)
    small = rate[(ob.alpha_t_deg > 1.5) & (ob.alpha_t_deg < 3)].mean()
    large = rate[(ob.alpha_t_deg > 12) & (ob.alpha_t_deg < 15)].mean()
    lin = -linear_modes(BASE.model, 2 * math.pi * 1.32, 0.0)[0].imag
    assert small == pytest.approx(lin, rel=0.03)
    assert large > small * 1.05  # stiffer static moment: faster precession


def test_periodic_forcing_adds_a_line_at_its_frequency(base):
    ob = _drop("periodic_forcing", cm=0.004, freq_hz=0.83, phase_deg=0.0, az_deg=0.0)
    s = ob.t_s > 3.0
    r = complex_yaw(ob)[s] - complex_yaw(base)[s]
    assert abs(_peak_hz(r, 1e-3)) == pytest.approx(0.83, abs=0.08)


def test_magnus_shifts_the_slow_mode_growth():
    m = BASE.model
    for cmpa in (0.008, 0.02):
        sp = apply_effect(BASE, "magnus", {"cmpa": cmpa})
        assert sp.Cmpalpha == cmpa
        lam = linear_modes(m, 2 * math.pi * 1.32, -0.10, Cmpalpha=cmpa)[0].real
        assert lam < linear_modes(m, 2 * math.pi * 1.32, -0.10)[0].real


def test_unknown_effect_parameter_is_an_error():
    from annulus.errors import InputError

    with pytest.raises(InputError, match="no parameter"):
        resolve_params("roll_decay", {"speed": 1.0})
    with pytest.raises(InputError, match="unknown effect"):
        resolve_params("gremlins", {})


def test_neutral_cdyn_of_a_body_the_spin_cannot_hold_is_nan():
    # C_malpha so far positive that P^2 < 4M: no gyroscopically stable pair of modes (a fit
    # in a wrong minimum reaches it) and no neutral damping to speak of
    sp = SimParams(model("model3"), p_rps=1.3, Cdyn=-0.1, Cmalpha=0.5)
    assert math.isnan(neutral_cdyn(sp))
    assert math.isfinite(neutral_cdyn(replace(sp, Cmalpha=-0.1)))
