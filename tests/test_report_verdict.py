"""The verdict (annulus.report.verdict) from small hand-made fit.json / diagnosis.json
contents: the named cause(s), the C_dyn of the model that describes the drop with its sigma,
the residual against the noise floor and the baseline's failure."""

import math

from annulus.report.verdict import verdict

FIT = {"params": {"Cdyn": {"value": -0.7009, "sigma": 0.0507}}, "rms_deg": 1.7,
       "converged": False, "warnings": [
           "the optimiser stopped before converging",
           ("residuals are 102.9 times the stated noise (s2 = 1.06e+04, tau = 3.1 frames): the "
           "noise is underestimated or the baseline model does not describe this drop")]}
DIAG = {"named_cause": "periodic_forcing", "noise_floor_deg": 0.017,
        "baseline": {"rms_deg": 0.952, "C_dyn": -1.27, "C_dyn_sigma": 0.2},
        "extended": {"effect": "periodic_forcing", "rms_deg": 0.014, "C_dyn": -0.0931,
                     "C_dyn_sigma": 0.0052}}


def test_named_cause_gives_the_extended_models_cdyn():
    v = verdict(FIT, DIAG, "drop16")
    assert v.headline() == ("Cause: periodic_forcing. C_dyn = -0.093 +- 0.005 (extended "
                            "model; the baseline leaves 56x the noise floor).")
    assert v.model == "extended" and v.causes == ("periodic_forcing",)
    assert v.baseline_failed
    text = v.text()
    assert text.splitlines()[0] == "== drop16: verdict =="
    assert "0.014 deg RMS against a noise floor of 0.017 deg (0.8x)" in text
    assert "Rejected: the baseline 6-DOF (no effect), C_dyn = -0.7009 +- 0.0507" in text
    assert text.splitlines()[-1].endswith(": the optimiser stopped before converging; "
                                          "residuals are 102.9 times the stated noise.")
    j = v.to_json()
    assert j["C_dyn"] == -0.0931 and j["model"] == "extended" and j["baseline_rejected"]


def test_a_small_sigma_is_shown_to_its_first_significant_digit():
    ext = dict(DIAG["extended"], C_dyn=-0.10002036, C_dyn_sigma=5.9e-05)
    v = verdict(FIT, dict(DIAG, extended=ext), "drop16")
    assert "C_dyn = -0.10002 +- 0.00006 (extended" in v.headline()


def test_named_causes_list_wins_over_named_cause():
    d = dict(DIAG, named_causes=["periodic_forcing", "light_offset"])
    v = verdict(FIT, d)
    assert v.causes == ("periodic_forcing", "light_offset")
    assert v.headline().startswith("Cause: periodic_forcing, light_offset. C_dyn = -0.093")


def test_no_cause_gives_the_baselines_cdyn():
    fit = {"params": {"Cdyn": {"value": -0.0946, "sigma": 0.0074}}, "rms_deg": 0.02,
           "converged": True, "warnings": []}
    diag = {"named_cause": "none", "noise_floor_deg": 0.02, "extended": None,
            "baseline": {"rms_deg": 0.021, "C_dyn": -0.095, "C_dyn_sigma": 0.007}}
    v = verdict(fit, diag, "drop23")
    assert v.model == "baseline" and not v.baseline_failed and v.causes == ()
    assert v.headline() == ("Cause: none named. C_dyn = -0.095 +- 0.007 (baseline model; "
                            "its residual is 1.1x the noise floor).")
    assert "Rejected" not in v.text()
    assert math.isclose(v.ratio, 1.05)


def test_a_failed_baseline_without_a_cause_says_so():
    diag = {"named_cause": "none", "noise_floor_deg": 0.02, "extended": None,
            "baseline": {"rms_deg": 0.5, "C_dyn": -0.3, "C_dyn_sigma": 0.05}}
    v = verdict(FIT, diag)
    assert v.model == "baseline" and v.baseline_failed
    assert "it leaves 25x the noise floor" in v.text()
    assert v.cdyn == -0.7009
