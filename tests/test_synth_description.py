"""The drop description: defaults, the SimParams it gives, and errors that name the field."""

import math

import pytest

from annulus.errors import InputError
from annulus.physics.sixdof import initial_state
from annulus.synth.description import description_dict, description_from_dict, load_description

BASE = {"drop": {"id": "d", "model": "model3", "roll_rps": 1.32, "seed": 16},
        "coefficients": {"Cdyn": -0.10}}


def _with(**tables):
    d = {k: dict(v) for k, v in BASE.items()}
    for k, v in tables.items():
        d[k] = {**d.get(k, {}), **v}
    return d


def test_defaults_and_sim_params():
    d = description_from_dict(_with())
    assert d.nominal_roll_rps == 1.32 and d.effect == "none" and d.alpha0_deg == 4.0
    assert d.film.defects == "random" and d.film.bit_depth == 8 and d.film.motion_blur
    sp = d.sim_params()
    assert sp.p_rps == 1.32 and sp.Cdyn == -0.10 and sp.coeff("Cmalpha") == -0.13


def test_sim_effect_applies_and_render_effect_does_not():
    d = description_from_dict(_with(effect={"name": "periodic_forcing",
                                            "params": {"cm": 0.004, "freq_hz": 0.83}}))
    sp = d.sim_params()
    assert sp.forcing_cm == 0.004 and sp.forcing_hz == 0.83
    d = description_from_dict(_with(effect={"name": "light_offset", "params": {"offset_in": 0.2}}))
    assert d.sim_params() == description_from_dict(_with()).sim_params()
    assert d.params == {"offset_in": 0.2, "az_deg": 0.0}


def test_demo_drop16():
    d = load_description("pipelines/drop16.toml")
    assert (d.id, d.model.id, d.roll_rps, d.Cdyn) == ("drop16", "model3", 1.32, -0.10)
    assert d.effect == "periodic_forcing"
    assert description_dict(d)["effect"]["params"]["freq_hz"] == d.params["freq_hz"]


@pytest.mark.parametrize("rate", [0.0, 0.01, 0.04])
def test_release_transverse_rate(rate):
    # WORLD.md's release wobble: the body's transverse rate at t = 0 is the one described
    d = description_from_dict(_with(release={"transverse_rate_rad_s": rate,
                                             "transverse_az_deg": 70.0}))
    y = initial_state(d.sim_params())
    w = y[10:13]  # body rates (p, q, r), rad/s
    assert math.hypot(w[1], w[2]) == pytest.approx(rate, rel=1e-9, abs=1e-12)
    assert w[0] == pytest.approx(2 * math.pi * 1.32, rel=1e-9)
    back = description_from_dict(description_dict(d))
    assert back.sim_params() == d.sim_params()


@pytest.mark.parametrize("tables,field", [
    ({"drop": {"model": "model9"}}, "drop.model"),
    ({"drop": {"seed": -1}}, "drop.seed"),
    ({"drop": {"colour": 1}}, "drop.colour"),
    ({"coefficients": {"Cdyn": "x"}}, "coefficients.Cdyn"),
    ({"coefficients": {"CD": -1.0}}, "coefficients.CD"),
    ({"effect": {"name": "gremlins"}}, "effect.name"),
    ({"effect": {"name": "nutation", "params": {"spin": 1}}}, "effect.params"),
    ({"film": {"bit_depth": 12}}, "film.bit_depth"),
    ({"film": {"defects": "some"}}, "film.defects"),
    ({"release": {"alpha0_deg": 95}}, "release.alpha0_deg"),
    ({"release": {"transverse_rate_rad_s": 0.05}}, "release.transverse_rate_rad_s"),
])
def test_errors_name_the_field(tables, field):
    with pytest.raises(InputError) as e:
        description_from_dict(_with(**tables), "x.toml")
    assert e.value.field == field and e.value.file == "x.toml"


def test_missing_cdyn(tmp_path):
    p = tmp_path / "d.toml"
    p.write_text('[drop]\nid = "d"\nmodel = "model3"\nroll_rps = 1.3\nseed = 1\n')
    with pytest.raises(InputError, match="Cdyn"):
        load_description(p)
