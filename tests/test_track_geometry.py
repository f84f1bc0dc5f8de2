"""Perspective geometry of the tracker on exact image measurements projected from a simulated
drop: the attitude, range and roll it recovers must be the simulator's."""

import math

import numpy as np
import pandas as pd
import pytest

from annulus.geometry.camera import Camera
from annulus.geometry.conic import circle_conic, conic_to_ellipse
from annulus.physics.observables import observables
from annulus.physics.sixdof import SimParams, simulate
from annulus.track.top.geometry import flight_path_angles, frame_attitude
from annulus.world import camera_profile, model

IN = 1 / 12


def exact_measurements(traj, cam, m, times, sig=0.02):
    r, _, R, _ = traj.states_at(times)
    rows = []
    for k in range(len(times)):
        xb, yb = R[k][:, 0], R[k][:, 1]
        c = r[k] - m.cg_to_base_ft * xb
        eo = conic_to_ellipse(circle_conic(cam, c, xb, 7 * IN))
        ei = conic_to_ellipse(circle_conic(cam, c, xb, 4 * IN))
        lx, ly = cam.project(c + m.light_depth_in * IN * xb)
        p0, p1 = cam.project(c), cam.project(c + 5.5 * IN * yb)
        fid = math.degrees(math.atan2(p1[1] - p0[1], p1[0] - p0[0]))
        row = {"frame": k, "t_s": times[k], "light_x_px": lx, "light_y_px": ly, "sig_light_px": sig,
                   "fid_deg": fid}
        for pre, e in (("", eo), ("in_", ei)):
            for key, val, s in zip(("cx_px", "cy_px", "a_px", "b_px", "theta_deg"), e,
                                   (sig, sig, sig, sig, 0.05)):
                row[pre + key] = val
                row["sig_" + pre + key] = s
        rows.append(row)
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def drop():
    sp = SimParams(model("model3"), 1.32, -0.10, alpha0_deg=6.0, phase0_deg=40.0)
    return sp, simulate(sp)


@pytest.mark.parametrize("profile", ["mitchel10", "milliken6"])
def test_exact_measurements_give_true_attitude(drop, profile):
    sp, tr = drop
    cam = Camera.from_spec(camera_profile(profile))
    times = np.arange(2.0, 8.3, 0.01)
    meas = exact_measurements(tr, cam, sp.model, times)
    out = flight_path_angles(frame_attitude(meas, cam, sp.model), sp.model)
    truth = observables(tr, times)
    r, _, R, _ = tr.states_at(times)
    base = r - sp.model.cg_to_base_ft * R[:, :, 0]
    rng_true = np.linalg.norm(base - cam.C, axis=1)
    assert np.max(np.abs(out.range_ft / rng_true - 1)) < 1e-6
    s = slice(20, -20)  # the derivative's end effects
    err_l = (out.alpha_light_deg - truth.alpha_t_deg).to_numpy()[s]
    err_e = (out.alpha_ellipse_deg - truth.alpha_t_deg).to_numpy()[s]
    err_t = (out.alpha_t_deg - truth.alpha_t_deg).to_numpy()[s]
    assert np.sqrt(np.mean(err_l**2)) < 0.01
    assert np.sqrt(np.mean(err_e**2)) < 0.01
    assert np.sqrt(np.mean(err_t**2)) < 0.01
    dph = (out.phase_deg - truth.phase_deg + 180) % 360 - 180
    assert np.sqrt(np.mean(dph.to_numpy()[s] ** 2)) < 0.1
    droll = (out.roll_deg - truth.roll_deg + 180) % 360 - 180
    assert np.sqrt(np.mean(droll.to_numpy()[s] ** 2)) < 0.05


def test_light_parallax_is_not_ignored(drop):
    """Reading tilt as the light's offset from the ellipse centre alone (no parallax, no
    perspective) is off by tenths of a degree at near range: the pitfall the issue names."""
    sp, tr = drop
    cam = Camera.from_spec(camera_profile("mitchel6"))
    times = np.arange(1.6, 3.0, 0.01)
    meas = exact_measurements(tr, cam, sp.model, times)
    truth = observables(tr, times)
    L = sp.model.light_depth_in * IN
    naive = np.degrees(np.arcsin(np.clip(np.hypot(meas.light_x_px - meas.cx_px,
                                                  meas.light_y_px - meas.cy_px)
                                         / meas.a_px * (7 * IN) / L, 0, 1)))
    assert np.sqrt(np.mean((naive - truth.alpha_t_deg) ** 2)) > 0.3


@pytest.mark.parametrize("scale", [0.5, 3.0])
def test_calibrated_sigmas_follow_the_series_scatter(scale):
    """Axes coning at 0.4 Hz with a 3-Hz, 4-deg nutation on top and white noise `scale`
    times the stated sigma: the calibrated sigma is the true noise within 10 % (median; 90 % of the frames within 25 %), and the
    motion itself (no noise) does not pass for noise."""
    from annulus.track.top.geometry import calibrate_sigma

    rng = np.random.default_rng(7)
    t = np.arange(600) / 100.0
    tilt = (np.radians(8) * np.exp(2j * np.pi * 0.4 * t)
            + np.radians(4) * np.exp(-2j * np.pi * 3.0 * t))
    stated = np.full(len(t), np.radians(0.03)) * (1 + 0.5 * np.sin(t))   # varies along
    noisy = tilt + scale * stated * (rng.normal(size=len(t)) + 1j * rng.normal(size=len(t)))

    def axes(z):
        v = np.column_stack([z.real, z.imag, -np.ones(len(z))])
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    frames = np.arange(len(t))
    frames[300:] += 3   # a gap in the film numbering
    got = calibrate_sigma(frames, axes(noisy), stated)
    ratio = got / (scale * stated)
    assert abs(np.median(ratio) - 1) < 0.1
    assert np.mean(np.abs(ratio - 1) < 0.25) > 0.9
    clean = calibrate_sigma(frames, axes(tilt), stated)
    assert np.median(clean / stated) < 0.1


@pytest.mark.slow  # about 10 s on a loaded machine
def test_smoothed_sigmas_at_the_ends_of_a_run():
    """smooth_axes' sigmas against the scatter of its own output over many noise draws:
    within 4 % at every position, the ends (one cubic evaluated off its window's centre,
    about twice the middle's) included."""
    from annulus.track.top.geometry import smooth_axes

    rng = np.random.default_rng(11)
    n, s = 40, 1e-3
    t = np.arange(n) / 100.0
    out = []
    for _ in range(3000):
        z = s * rng.normal(size=(n, 2))
        v = np.column_stack([z, -np.ones(n)])
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        sm, sig = smooth_axes(t, v, np.full(n, s), 0.15)
        out.append(sm[:, 0])
    got = np.std(out, axis=0)
    assert np.all(np.abs(got / sig - 1) < 0.04)
    assert sig[0] > 1.9 * sig[n // 2]
