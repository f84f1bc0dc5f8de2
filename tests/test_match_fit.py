"""Single-drop output-error fit on synthetic fused tracks (simulator + measured-size noise).

The truth is known and every assertion is against it; the fit sees only the track."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from annulus.match.bracket import PAPER_BRACKET, bracket_curves
from annulus.match.fit import fit_drop
from annulus.match.forward import DropData
from annulus.match.synthetic import synthetic_track
from annulus.match.uncertainty import integrated_time
from annulus.physics.sixdof import SimParams
from annulus.world.registry import model

# The paper's drops (WORLD.md): model, p rps, the paper's C_dyn; release conditions of our own.
CLEAN = [
    ("model1", 0.65, -0.11, 5.0, 40.0, 0.6, 200.0),
    ("model1", 1.30, -0.15, 4.0, 130.0, 0.4, 20.0),
    ("model3", 1.32, -0.10, 3.5, 250.0, 0.8, 300.0),
    ("model3", 2.61, -0.10, 3.0, 320.0, 0.3, 90.0),
    ("cone70", 1.32, -0.05, 4.5, 75.0, 0.5, 160.0),
]
NOISE_DEG = 0.07


def _truth(mid, p, cdyn, a0, f0, cone, caz, **kw):
    return SimParams(model(mid), p, cdyn, alpha0_deg=a0, phase0_deg=f0, cone_deg=cone,
                     cone_az_deg=caz, **kw)


SEEDS = (100, 200, 300, 400, 500)


@pytest.fixture(scope="module")
def clean_fits():
    """Each clean case with five noise seeds; [0] is the one the other tests reuse."""
    out = {}
    for i, case in enumerate(CLEAN):
        sp = _truth(*case)
        runs = []
        for s in SEEDS:
            track = synthetic_track(sp, seed=s + i, noise_deg=NOISE_DEG)
            runs.append((sp, track, fit_drop(track, case[0])))
        out[case[:2]] = runs
    return out


def _inside(err: float, sigma: float, k: float = 2.0) -> bool:
    return abs(err) < k * sigma


@pytest.mark.parametrize("case", CLEAN, ids=[f"{c[0]}-{c[1]}" for c in CLEAN])
def test_clean_drop_recovers_truth(clean_fits, case):
    runs = clean_fits[case[:2]]
    cond_in, marg_in = [], []
    for sp, _, fit in runs:
        assert fit.converged
        # With C_Lα at the table's value (the prior mean, here the truth): within 0.005.
        cond = fit.cdyn_given_clalpha
        assert abs(cond["value"] - sp.Cdyn) < 0.005
        cond_in.append(_inside(cond["value"] - sp.Cdyn, cond["sigma"]))
        # The marginal estimate, C_Lα free under its prior.
        marg_in.append(_inside(fit.value("Cdyn") - sp.Cdyn, fit.sigma("Cdyn")))
        assert _inside(fit.value("Cdyn") - sp.Cdyn, fit.sigma("Cdyn"), 3.0)
        assert _inside(fit.value("CLalpha") - sp.model.CLalpha, fit.sigma("CLalpha"), 3.0)
        assert abs(fit.value("Cmalpha") / sp.model.Cmalpha - 1) < 0.03
        assert _inside(fit.value("Cmalpha") - sp.model.Cmalpha, fit.sigma("Cmalpha"), 3.0)
        assert _inside(fit.value("alpha0_deg") - sp.alpha0_deg, fit.sigma("alpha0_deg"), 3.0)
        # The residual is the noise: rms per component equals its sigma (four-camera frames
        # dominate; the two-camera ones are √2 noisier), white.
        assert NOISE_DEG * 0.95 < fit.rms_deg < NOISE_DEG * 1.15
        assert 0.85 < fit.s2 < 1.15 and fit.tau < 1.3
        assert not fit.warnings
    # Truth inside the 2-sigma interval: a 95% interval misses one seed in twenty, so one
    # seed cannot decide; ask it of most seeds (3 of 5 fails a calibrated interval 1 time in
    # 1000). Calibration itself is test_match_coverage's job.
    assert sum(cond_in) >= 3 and sum(marg_in) >= 3


def test_clalpha_cdyn_correlation_and_prior_propagation(clean_fits):
    sp, track, fit = clean_fits[("model3", 1.32)][0]
    i, j = fit.names.index("Cdyn"), fit.names.index("CLalpha")
    # A single near-terminal drop constrains one combination of C_Lα and C_dyn.
    assert fit.correlation[i, j] > 0.99
    # Holding C_Lα at the prior mean propagates the prior along the degeneracy: the sigma is
    # (conditional² + (slope · prior sigma)²)^½, far above the conditional one.
    held = fit_drop(track, "model3", fit_clalpha=False)
    s = held.cdyn_given_clalpha
    expect = math.hypot(s["sigma"], s["slope"] * held.clalpha_prior[1])
    assert held.sigma("Cdyn") == pytest.approx(expect, rel=1e-6)
    assert held.sigma("Cdyn") > 10 * s["sigma"]
    assert "CLalpha" in held.not_identifiable and held.fixed["CLalpha"] == sp.model.CLalpha
    # The degeneracy line predicts the fit at another held C_Lα.
    shifted = fit_drop(track, "model3", fit_clalpha=False,
                       clalpha_prior=(sp.model.CLalpha + 0.05, 0.1))
    assert shifted.value("Cdyn") == pytest.approx(s["value"] + 0.05 * s["slope"], abs=3e-4)


def test_prior_dominated_clalpha_is_flagged():
    # Only the near-terminal part: the data no longer separate C_Lα from C_dyn.
    sp = _truth("model1", 0.65, -0.11, 4.0, 30.0, 0.0, 0.0)
    track = synthetic_track(sp, seed=7, noise_deg=NOISE_DEG)
    fit = fit_drop(track[track.t_s > 4.0], "model1")
    assert "CLalpha" in fit.not_identifiable
    assert fit.sigma("CLalpha") > 0.7 * 0.1
    assert abs(fit.value("Cdyn") - sp.Cdyn) < 2 * fit.sigma("Cdyn")


def test_unmodelled_effect_is_flagged_and_inflates_sigma(clean_fits):
    # A 2-deg aerodynamic trim (WORLD.md effects) is outside the baseline model.
    _, _, clean = clean_fits[("model3", 1.32)][0]
    sp = _truth("model3", 1.32, -0.10, 3.5, 250.0, 0.8, 300.0, trim_deg=2.0, trim_az_deg=60.0)
    fit = fit_drop(synthetic_track(sp, seed=5, noise_deg=NOISE_DEG), "model3")
    assert fit.s2 > 10 and fit.tau > 5
    assert any("baseline model" in w for w in fit.warnings)
    assert fit.to_json()["warnings"] == list(fit.warnings)
    assert fit.sigma("Cdyn") > 3 * clean.sigma("Cdyn")


def test_phase_wrap_does_not_matter(clean_fits):
    _, track, fit = clean_fits[("model1", 1.30)][0]
    wrapped = track.copy()
    wrapped.loc[::3, "phase_deg"] += 360.0
    wrapped.loc[1::3, "phase_deg"] -= 720.0
    again = fit_drop(wrapped, "model1")
    assert again.value("Cdyn") == pytest.approx(fit.value("Cdyn"), abs=1e-6)


def test_profile_matches_covariance_and_covers_truth(clean_fits):
    sp, track, fit = clean_fits[("cone70", 1.32)][0]
    prof = fit_drop(track, "cone70", profile=True).profile
    assert prof.lo < fit.value("Cdyn") < prof.hi
    assert prof.sigma == pytest.approx(fit.sigma("Cdyn"), rel=0.25)
    assert prof.lo - prof.sigma < sp.Cdyn < prof.hi + prof.sigma  # 2-sigma profile interval
    d = prof.delta_chi2
    assert d.min() < 0.05 and d[0] > 4 and d[-1] > 4  # a closed, roughly parabolic well


def test_fit_json(clean_fits):
    _, _, fit = clean_fits[("model3", 2.61)][0]
    js = fit.to_json()
    text = json.dumps(js, allow_nan=False)
    assert json.loads(text)["model"] == "model3"
    for k in ("model", "params", "correlation", "rms_deg", "n", "converged", "fixed"):
        assert k in js
    assert set(js["params"]) >= {"Cdyn", "Cmalpha", "CLalpha", "alpha0_deg", "phase0_deg",
                                 "cone_deg", "cone_az_deg"}
    assert js["correlation"]["names"] == list(js["params"])
    C = np.array(js["correlation"]["matrix"])
    assert np.allclose(C, C.T) and np.allclose(np.diag(C), 1.0)
    assert js["fixed"]["p_rps"] == pytest.approx(2.61, abs=0.002)


def test_bracket_orders_the_paper_curves(clean_fits):
    _, track, fit = clean_fits[("model3", 1.32)][0]
    data = DropData.from_track(track, "model3")
    b = bracket_curves(fit, data)
    assert set(b.curve) == {f"C_dyn={c:+.3f}" for c in PAPER_BRACKET} | {"fit", "data"}
    # More damping, smaller final α_t (Fig. 6); the paper's -0.10 is the closest of the three.
    final = {c: g.alpha_t_deg.iloc[-1] for c, g in b[b.curve != "data"].groupby("cdyn")}
    assert final[-0.15] < final[-0.10] < final[-0.05]
    obs = np.abs(data.xi_deg)
    rms = {}
    for c, g in b[b.curve.str.startswith("C_dyn")].groupby("cdyn"):
        rms[c] = np.sqrt(np.mean((np.interp(data.t_s, g.t_s, g.alpha_t_deg) - obs) ** 2))
    assert min(rms, key=rms.get) == -0.10
    assert b.t_to_impact_s.min() >= 0 and b.t_to_impact_s.max() == pytest.approx(8.5, abs=0.1)


def test_synthetic_noise_has_the_asked_size_and_correlation():
    sp = _truth("model3", 1.32, -0.10, 4.0, 0.0, 0.0, 0.0)
    clean = synthetic_track(sp, seed=1, noise_deg=0.0, p_noise_rps=0.0)
    noisy = synthetic_track(sp, seed=1, noise_deg=0.08, corr_time_s=0.03)
    xi = lambda t: t.alpha_t_deg * np.exp(1j * np.radians(t.phase_deg))
    e = (xi(noisy) - xi(clean)).to_numpy() / noisy.sigma_alpha_deg.to_numpy()
    four = noisy.n_cameras.to_numpy() == 4
    assert noisy.sigma_alpha_deg[four].iloc[0] == pytest.approx(0.08)
    assert np.std(e.real) == pytest.approx(1.0, rel=0.15)
    phi = math.exp(-1 / 3.0)
    assert integrated_time(np.stack([e.real, e.imag])) == pytest.approx((1 + phi) / (1 - phi),
                                                                        rel=0.3)
    assert integrated_time(np.random.default_rng(0).standard_normal((2, 700))) < 1.25


def test_release_conditions_of_a_diverging_model_fail_quietly(capfd):
    """A trial whose run diverges (C_dyn +50: the body tumbles) has no release conditions:
    LinAlgError, as LAPACK would give, but nothing printed (LAPACK writes its complaint to
    the terminal)."""
    from annulus.match.forward import solve_ics

    sp = SimParams(model("model3"), 1.32, -0.10, alpha0_deg=4.0, phase0_deg=30.0)
    data = DropData.from_track(synthetic_track(sp, seed=1, noise_deg=0.07), "model3")
    coeffs = {"Cdyn": 50.0, "Cmalpha": model("model3").Cmalpha,
              "CLalpha": model("model3").CLalpha}
    capfd.readouterr()
    with pytest.raises(np.linalg.LinAlgError):
        solve_ics(data, coeffs, nutation=True)
    said = capfd.readouterr()
    assert said.out == "" and said.err == "", said
