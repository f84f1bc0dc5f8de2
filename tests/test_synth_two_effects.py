"""Drop descriptions with two hidden effects and a release transverse rate (WORLD.md: a drop
hides none, one or two effects; every release leaves a transverse rate up to 0.04 rad/s)."""

import math

import pytest

from annulus.errors import InputError
from annulus.synth.description import description_dict, description_from_dict


def _desc(**extra):
    d = {"drop": {"id": "two", "model": "model1", "roll_rps": 1.3, "seed": 1},
         "coefficients": {"Cdyn": -0.1},
         "release": {"alpha0_deg": 4.0, "transverse_rate_rad_s": 0.03, "transverse_az_deg": 50.0},
         "effect": {"name": "air_current", "params": {"speed_fps": 2.0, "az_deg": 10.0}},
         "effect2": {"name": "roll_decay", "params": {"fraction": 0.3}}}
    d.update(extra)
    return d


def test_two_effects_and_release_rate_reach_the_simulation():
    d = description_from_dict(_desc())
    sp = d.sim_params()
    # the free top's coning: tan(cone) = I w / (I_x p), model1 I = 0.01228, I_x = 0.02464
    want = math.degrees(math.atan(0.01228 * 0.03 / (0.02464 * 2 * math.pi * 1.3)))
    assert sp.cone_deg == pytest.approx(want, rel=1e-9) and sp.cone_az_deg == 50.0
    assert sp.wind_fps[0] == pytest.approx(2.0 * math.cos(math.radians(10.0)))
    assert sp.Clp < 0          # roll decay applied too
    assert d.params_of("roll_decay") == {"fraction": 0.3} and d.params_of("aero_trim") is None
    back = description_from_dict(description_dict(d))
    assert back.sim_params() == sp


def test_the_same_effect_twice_is_an_error():
    bad = _desc(effect2={"name": "air_current", "params": {"speed_fps": 1.0}})
    with pytest.raises(InputError, match="effect2"):
        description_from_dict(bad)
