"""Discrepancy diagnosis at the measurement level: every WORLD.md effect hidden in a drop (the
simulator plus the cameras' noise) is named from the data alone, its extended model reaches
the noise floor and recovers the effect's size; `none` raises no false alarm; the campaign
test names `magnus`. The drop generator draws the size, the other parameters and the noise
seed; the diagnosis is handed only the DiagnosisInput."""

import json
import math

import numpy as np
import pytest

from annulus.diagnose import diagnose
from annulus.diagnose.channels import delta_bic
from annulus.diagnose.extensions import EXTENSIONS
from annulus.diagnose.residuals import body_lines_hz, signed_spectrum, trend, whiteness
from annulus.diagnose.synthetic import hidden_effect_drop, synthetic_input
from annulus.physics.effects import EFFECTS
from annulus.physics.sixdof import SimParams
from annulus.world.registry import model

SINGLE = [e for e in EXTENSIONS if e != "none"]
CASES = [(e, 1) for e in SINGLE] + [("none", 1), ("none", 2)]


@pytest.mark.slow
@pytest.mark.parametrize(("effect", "k"), CASES)
def test_hidden_effect_is_named(effect, k):
    rng = np.random.default_rng(7919 * k + sorted(EFFECTS).index(effect))
    size = float(rng.uniform(0, 1))
    inp, truth = hidden_effect_drop(effect, size, int(rng.integers(1 << 30)))
    d = diagnose(inp)
    assert d.named_cause == effect, d.evidence
    j = json.loads(json.dumps(d.to_json()))
    assert j["named_cause"] == effect and isinstance(j["evidence"], str)
    if effect == "none":
        assert j["extended"] is None
        assert d.baseline.rms_deg <= 1.2 * truth["noise_deg"]
        return
    sp = EFFECTS[effect].size_param
    got, want = d.extended.size[sp], truth["params"][sp]
    assert abs(got / want - 1) <= 0.20, (got, want)
    rms = d.extended.fit.rms_deg if d.extended.fit is not None else d.baseline.rms_deg
    assert rms <= 1.2 * truth["noise_deg"]
    assert j["gain"]["delta_bic"] >= 10 and j["extended"]["effect"] == effect
    assert {"effect", "delta_bic"} <= set(j["candidates"][0])
    if effect == "camera_pose_error":
        from annulus.diagnose.synthetic import TOPS

        assert d.extended.size["camera"] == TOPS[int(truth["params"]["camera_index"])]


def test_signed_spectrum_tells_prograde_from_retrograde():
    t = np.arange(0, 6, 0.01)
    z = 0.8 * np.exp(2j * np.pi * 1.3 * t) + 0.3 * np.exp(-2j * np.pi * 0.4 * t)
    f, a = signed_spectrum(t, z)
    assert abs(f[np.argmax(a)] - 1.3) < 0.01 and abs(a.max() - 0.8) < 0.02
    neg = f < 0
    assert abs(f[neg][np.argmax(a[neg])] + 0.4) < 0.01 and abs(a[neg].max() - 0.3) < 0.02


def test_body_lines_signs_and_rates():
    lines = body_lines_hz(model("model1"), 1.3, 64.6)
    assert lines["p"] == -1.3 and lines["2p"] == -2.6
    assert lines["phi2 (precession)"] > 0 > lines["phi1 (nutation)"]


def test_whiteness_and_trend():
    rng = np.random.default_rng(3)
    white = rng.standard_normal(800) + 1j * rng.standard_normal(800)
    assert whiteness(white, 1.0)["white"]
    t = np.arange(800) * 0.01
    assert not whiteness(white * 0.1 + np.exp(2j * np.pi * 0.5 * t), 1.0)["white"]
    tr = trend(t, 0.05 * t + 0.1 * rng.standard_normal(800), 1.0)
    assert abs(tr["slope"] - 0.05) < 0.005 and tr["t_stat"] > 10


def test_extensions_pickle_by_reference():
    # the candidates' fits run on a spawned process pool: their setters must pickle by name
    import pickle

    for name, ext in EXTENSIONS.items():
        back = pickle.loads(pickle.dumps(ext))
        assert back == ext and back.sim is ext.sim, name


def test_delta_bic_closed_form():
    # n/tau independent residuals, sums 2:1, one parameter: (n/τ) ln 2 - ln(n/τ)
    assert math.isclose(delta_bic(2.0, 1.0, 1000, 2.0, 1), 500 * math.log(2) - math.log(500))


@pytest.mark.slow
@pytest.mark.parametrize("cmpa", [0.0, 0.008])
def test_campaign_magnus(cmpa):
    from annulus.diagnose.campaign import diagnose_campaign

    inps, fits = [], []
    for k, p in enumerate((1.3, 1.3, 2.61, 2.61)):
        sp = SimParams(model("model1"), p, -0.1, alpha0_deg=4.0 + k, phase0_deg=40.0 * k,
                       Cmpalpha=cmpa)
        inp = synthetic_input(sp, seed=100 + k)
        inps.append(inp)
        fits.append(diagnose(inp).baseline)
    c = diagnose_campaign(inps, fits)
    assert c["named_cause"] == ("magnus" if cmpa else "none"), c["evidence"]
    if cmpa:
        assert abs(c["extended"]["C_mpalpha"] / cmpa - 1) <= 0.2
        assert abs(c["extended"]["C_dyn"] + 0.10) <= 0.005
        # the baseline's apparent C_dyn shifts by >= 0.03 between 1.3 and 2.6 rps
        assert abs(c["cdyn_vs_roll"]["slope_per_rps"]) * 1.31 >= 0.03


# --- two causes, the release as baseline, the limit cycle (issue 15) ---

PAIRS = [("aero_trim", "light_offset"), ("air_current", "camera_pose_error"),
         ("mass_asymmetry", "roll_decay"), ("nutation", "nonlinear_static")]


def _drop(effects, k, off_table=False):
    from annulus.diagnose.synthetic import hidden_effects_drop

    rng = np.random.default_rng(104729 * k + 31 * len(effects))
    fracs = tuple(float(x) for x in rng.uniform(0, 1, len(effects)))
    return hidden_effects_drop(effects, fracs, int(rng.integers(1 << 30)), off_table=off_table)


@pytest.mark.slow
@pytest.mark.parametrize("pair", PAIRS)
def test_two_hidden_effects_are_named(pair, tmp_path):
    from annulus.cache.diagnosis import restore, storable
    from annulus.cache.store import StageCache

    inp, truth = _drop(pair, 1)
    d = diagnose(inp)
    assert set(d.named_causes) == set(pair), d.evidence
    j = json.loads(json.dumps(d.to_json()))
    # the stage cache stores a two-cause diagnosis (its combined extension by name) whole
    c = StageCache(tmp_path, log=lambda m: None)
    c.put("diagnose", "k", storable(d))
    back = restore(c.get("diagnose", "k"), inp)
    assert json.loads(json.dumps(back.to_json())) == j
    assert j["named_cause"] == j["named_causes"][0] == d.named_causes[0]
    assert len(j["steps"]) == 2 and all(s["delta_bic"] >= 10 and s["held_out_ratio"] < 0.97
                                        for s in j["steps"])
    assert set(j["extended"]["effects"]) == set(pair)
    assert all(math.isfinite(s["C_dyn"]) for s in j["steps"])
    for e in pair:
        sp = EFFECTS[e].size_param
        got = j["extended"]["params"][e][sp]
        want = truth["all_params"][e][sp]
        assert abs(got / want - 1) <= 0.25, (e, got, want)


def _benchmark_pair(pair, seed):
    """The drop of `pair` at `seed` as `benchmarks/diagnosis_confusion.py --pairs
    --off-table` makes it, diagnosed: both causes named, the final C_dyn within 0.01 and
    2.5 sigma of the truth."""
    from annulus.diagnose.synthetic import hidden_effects_drop

    fracs = tuple(float(x) for x in np.random.default_rng(seed).uniform(0, 1, 2))
    inp, truth = hidden_effects_drop(pair, fracs, seed, off_table=True)
    d = diagnose(inp)
    assert set(d.named_causes) == set(pair), d.evidence
    cdyn, sig = d.extended.fit.cdyn
    assert abs(cdyn - truth["Cdyn"]) < min(0.01, 2.5 * sig), (cdyn, sig, truth["Cdyn"])
    return d, truth


@pytest.mark.slow
def test_a_forcing_that_drags_c_malpha_is_found_with_a_trim():
    """cone70 at 1.3 rps, a 2.2-deg trim and a forcing at 0.51 Hz near its precession: the
    unforced fit drags C_malpha 60% from the truth and puts its precession at 0.34 Hz; a
    forcing scanned about that fit alone started at 0.33 Hz and left the trim unseen."""
    d, truth = _benchmark_pair(("aero_trim", "periodic_forcing"), 52200)
    j = d.to_json()
    f = j["extended"]["params"]["periodic_forcing"]
    assert abs(f["freq_hz"] - truth["all_params"]["periodic_forcing"]["freq_hz"]) < 0.01
    trim = truth["all_params"]["aero_trim"]["trim_deg"]
    assert abs(j["extended"]["params"]["aero_trim"]["trim_deg"] / trim - 1) < 0.05


@pytest.mark.slow
def test_a_nonlinear_damping_beside_a_nonlinear_static_moment():
    """model1 at 2.61 rps, damping that settles at 13.6 deg beside a static moment 22 % off
    linear at 15 deg: alone the damping gains delta BIC 7 and a forcing 27, and the greedy
    order named forcing + static (C_dyn -0.50 +- 0.06 for -0.14); the pair static + damping
    reaches the noise floor."""
    d, truth = _benchmark_pair(("nonlinear_damping", "nonlinear_static"), 53001)
    lc = truth["all_params"]["nonlinear_damping"]["limit_cycle_deg"]
    assert abs(d.to_json()["extended"]["params"]["nonlinear_damping"]["limit_cycle_deg"]
               / lc - 1) < 0.05


@pytest.mark.slow
def test_a_wind_beside_a_roll_decay_the_baseline_cannot_fit():
    """model1, the spin decaying 16 % and a 1.3 ft/s wind: the baseline (neither) lands in a
    wrong minimum (C_malpha -1.4 for -0.12, C_dyn -28 +- 480), and so does the roll decay
    alone; the wind on top of it fitted from a fresh start reaches the noise floor, but its
    held-out check divided by the one-cause model's diverged prediction (NaN) and failed."""
    d, truth = _benchmark_pair(("roll_decay", "air_current"), 53900)
    w = d.to_json()["extended"]["params"]["air_current"]["speed_fps"]
    assert abs(w / truth["all_params"]["air_current"]["speed_fps"] - 1) < 0.1


@pytest.mark.slow
def test_a_strong_slow_forcing_is_found_from_the_line_the_scan_ranks_second():
    """cone at the top of WORLD.md's forcing range (0.01 at 0.25 Hz): the unforced fit is
    dragged to C_dyn +0.18, the scan linearised about it ranks a line at 0.35 Hz first, and
    its fit stops at 0.33 Hz, 0.9 deg RMS (delta BIC 9: none); the start from the line at
    0.25 Hz reaches the noise floor."""
    from annulus.diagnose.synthetic import hidden_effect_drop

    inp, truth = hidden_effect_drop("periodic_forcing", 1.0, 8020, off_table=True)
    d = diagnose(inp)
    assert d.named_causes == ("periodic_forcing",), d.evidence
    hz = d.to_json()["extended"]["params"]["freq_hz"]   # (one cause: its parameters)
    assert abs(hz - truth["params"]["freq_hz"]) < 0.005
    cdyn, sig = d.extended.fit.cdyn
    assert abs(cdyn - truth["Cdyn"]) < min(0.01, 2.5 * sig), (cdyn, sig, truth["Cdyn"])


@pytest.mark.slow
def test_the_release_roll_rate_is_the_one_whose_run_has_the_measured_rate():
    """The forcing of seed 8020 resonates to 48 deg and turns p from 2.61 rps at release to
    2.86 at the net (a side moment fixed in the body, at large tilt): the drop's median rate,
    2.69, is not the release's. Released there, the forced fit took the difference up in
    C_malpha (-0.1403 for -0.1362) and C_dyn (-0.0747 for -0.0712, 6 sigma off)."""
    inp, truth = hidden_effect_drop("periodic_forcing", 1.0, 8020, off_table=True)
    assert inp.data.p_rps - truth["sim"].p_rps > 0.05   # the median is far off
    f = diagnose(inp).extended.fit
    assert abs(f.theta["p_rps"] - truth["sim"].p_rps) < 0.01
    assert abs(f.theta["Cmalpha"] / truth["aero"]["Cmalpha"] - 1) < 0.01


@pytest.mark.slow
@pytest.mark.parametrize(("pair", "seed"), [
    (("nutation", "periodic_forcing"), 50702), (("aero_trim", "periodic_forcing"), 52202),
    (("air_current", "periodic_forcing"), 54202)])
def test_a_forcing_beside_another_cause_with_its_release_roll_rate(pair, seed):
    """Released at the median roll rate, the forcing alone took up the coning (50702) or
    the trim (52202), and beside a wind C_dyn was 6.7 sigma off (54202)."""
    _benchmark_pair(pair, seed)


@pytest.mark.slow
def test_a_large_light_line_and_a_camera_tilt():
    """model1 at 2.61 rps, a 3.5-deg light line and a camera tilted 0.64 deg: the drop's path
    weight, balanced against a yaw that still held the line, had swamped the first fit of the
    drop without it (C_dyn +0.78, 52 deg RMS) and crashed the diagnosis."""
    _benchmark_pair(("light_offset", "camera_pose_error"), 51602)


@pytest.mark.slow
@pytest.mark.parametrize(("k", "off_table"), [(1, False), (2, False), (3, False), (4, True),
                                              (5, True), (6, True)])
def test_clean_drop_with_release_rate_is_none(k, off_table):
    # every release leaves a transverse rate up to 0.04 rad/s: the baseline's, no cause; a
    # body off the table (C_D, C_Lalpha, C_malpha) is measured, not a cause either
    inp, truth = _drop(("none",), k, off_table)
    assert 0 < truth["release_rate_rad_s"] <= 0.04
    d = diagnose(inp)
    j = json.loads(json.dumps(d.to_json()))
    assert d.named_causes == () and j["named_causes"] == ["none"], d.evidence
    assert j["named_cause"] == "none" and j["extended"] is None and j["limit_cycle"] is None
    rel = j["baseline"]["release"]
    # the release coning is bounded by WORLD.md's transverse rate
    assert rel["K1_deg_at_2s"] < 0.1 and rel["transverse_rate_rad_s"] <= 0.04 + 1e-9
    aero = j["baseline"]["aero"]
    for name in ("CD", "CLalpha"):
        want = truth["aero"][name]
        assert abs(aero[name]["mean"] / want - 1) < 0.01, (name, aero[name], want)
    assert abs(d.baseline.theta["Cdyn"] - truth["Cdyn"]) < 0.005


@pytest.mark.slow
def test_air_current_model_measures_its_own_aero():
    # an air current bends the c.g.'s path: a baseline would take a wrong C_Lalpha from it,
    # the extended model (the wind in the simulation) measures the body's from the swerve
    inp, truth = _drop(("air_current",), 1, off_table=True)
    d = diagnose(inp)
    assert d.named_causes == ("air_current",), d.evidence
    j = json.loads(json.dumps(d.to_json()))
    e = j["extended"]
    assert abs(j["baseline"]["aero"]["CD"]["mean"] / truth["aero"]["CD"] - 1) < 0.01
    assert abs(e["C_Lalpha"] / truth["aero"]["CLalpha"] - 1) < 0.05, e
    assert abs(e["C_Lalpha"] - truth["aero"]["CLalpha"]) < 3 * e["C_Lalpha_sigma"], e
    assert abs(e["C_dyn"] - truth["Cdyn"]) < max(0.01, 2.5 * e["C_dyn_sigma"]), e


@pytest.mark.slow
def test_limit_cycle_against_the_truth_run_on():
    from annulus.diagnose.limit import settled_amplitude_deg

    inp, truth = _drop(("nonlinear_damping",), 4)
    d = diagnose(inp)
    assert d.named_causes[0] == "nonlinear_damping", d.evidence
    lc = json.loads(json.dumps(d.to_json()))["limit_cycle"]
    want = settled_amplitude_deg(truth["sim"])      # the truth model run on at terminal speed
    assert 8 * 0.9 <= want <= 15 * 1.05
    assert abs(lc["amplitude_deg"] / want - 1) <= 0.15, (lc, want)
    assert abs(lc["amplitude_deg_6dof"] / want - 1) <= 0.15, (lc, want)
    assert 0 < lc["sigma_deg"] < 0.15 * want and isinstance(lc["reached"], bool)


def test_short_drop_without_forcing_line_is_none():
    # 0.6 s of data: no line in the forcing band to start periodic_forcing from
    sp = SimParams(model("model3"), 1.3, -0.1, alpha0_deg=4.0, phase0_deg=30.0)
    d = diagnose(synthetic_input(sp, seed=4, t0_s=7.9, t_four_s=7.9))
    assert d.named_cause == "none" and any("periodic_forcing" in n for n in d.notes)
    assert json.loads(json.dumps(d.to_json()))["named_causes"] == ["none"]


def test_camera_held_out_is_a_real_check():
    from annulus.diagnose.channels import camera_check

    sp = SimParams(model("model1"), 1.3, -0.1, alpha0_deg=4.0, phase0_deg=30.0)
    bad = camera_check(synthetic_input(sp, seed=5, pose_error_deg=0.8, pose_az_deg=70.0,
                                       pose_camera=2))
    clean = camera_check(synthetic_input(sp, seed=5))
    assert bad.held_out_ratio < 0.5 and clean.held_out_ratio > 0.9


@pytest.mark.slow
def test_a_second_cause_the_held_out_check_cannot_confirm_widens_c_dyn():
    """nonlinear_damping + air_current seed 53201: the wind alone reaches the noise floor
    and the damping on top gains delta BIC 23 but fails the held-out check (1.29), so only
    the wind is named; its C_dyn, -0.150 +- 0.0006 against the truth's -0.130, was 33
    sigma off. The damping's model (C_dyn -0.134) is as possible, and the sigma now covers
    both."""
    from annulus.diagnose.synthetic import hidden_effects_drop

    seed = 53201
    fracs = tuple(float(x) for x in np.random.default_rng(seed).uniform(0, 1, 2))
    inp, truth = hidden_effects_drop(("nonlinear_damping", "air_current"), fracs, seed,
                                     off_table=True)
    d = diagnose(inp)
    assert d.named_causes[0] == "air_current", d.evidence
    cdyn, sig = d.extended.fit.cdyn
    assert abs(cdyn - truth["Cdyn"]) < 2.5 * sig < 0.05, (cdyn, sig, truth["Cdyn"])
    assert any("widened" in n for n in d.notes)
