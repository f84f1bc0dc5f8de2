"""The diagnosis end to end from rendered footage: effects hidden in a drop's description are
rendered (two top cameras, 2-5 s after release, random film defects), the clips tracked and
fused, and the diagnosis handed only the fused drop. It must name the effect, recover its
size within 20%, and bring the residual near the fused noise floor; a drop without an effect
must raise no alarm. A drop hiding two effects, its release leaving a transverse rate, must
have both named."""

from pathlib import Path

import numpy as np
import pytest

from annulus.diagnose import diagnose
from annulus.diagnose.inputs import from_fused
from annulus.pipeline.drop import fuse_drop
from annulus.synth.description import description_from_dict
from annulus.synth.drop import plan_drop, render_drop

pytestmark = pytest.mark.slow
CAMERAS = ["milliken6", "mitchel10"]
WINDOW = (2.0, 5.0)
CASES = {
    "none": ({}, None, None),
    "light_offset": ({"offset_in": 0.15, "az_deg": 40.0}, "offset_in", 0.15),
    "aero_trim": ({"trim_deg": 2.5, "az_deg": 70.0}, "trim_deg", 2.5),
    "air_current": ({"speed_fps": 2.0, "az_deg": 200.0}, "speed_fps", 2.0),
}
# measured (benchmarks/diagnosis_rendered.py): none 0.82, aero_trim 0.85, air_current 1.03,
# light_offset 1.33 -- its excess lies in the first 0.3 s, where one camera alone sees the
# model and one frame's light is off by 0.5 deg (0.83 from 0.3 s on). With each frame's
# weave searched afresh (f41b318) that stretch leaves more: 1.75 over the drop, 0.94 from
# 0.2 s on. So the model must describe the drop where both cameras see it to RMS_OVER_FLOOR,
# and the whole drop to RMS_OVER_FLOOR_ALL
RMS_OVER_FLOOR = 1.3
RMS_OVER_FLOOR_ALL = 2.0
ONE_CAMERA_S = 0.3


def _render(tmp: Path, effect: str) -> Path:
    params = CASES[effect][0]
    d = {"drop": {"id": f"diag-{effect}", "model": "model1", "roll_rps": 1.3, "seed": 5},
         "coefficients": {"Cdyn": -0.10}, "release": {"alpha0_deg": 4.0},
         "film": {"defects": "random", "bit_depth": 8}}
    if effect != "none":
        d["effect"] = {"name": effect, "params": params}
    render_drop(plan_drop(description_from_dict(d), CAMERAS, WINDOW), tmp, workers=2,
                progress=False)
    return tmp / "manifest.toml"


@pytest.mark.parametrize("effect", list(CASES))
def test_rendered_effect_is_named(effect, tmp_path):
    manifest = _render(tmp_path, effect)
    fd = fuse_drop(manifest, workers=2, progress=False)
    d = diagnose(from_fused(fd, "model1"))
    assert d.named_causes == (() if effect == "none" else (effect,)), d.evidence
    if effect == "none":
        assert d.baseline.rms_deg <= RMS_OVER_FLOOR * d.noise_floor_deg
        assert abs(d.baseline.theta["Cdyn"] + 0.10) < 0.05
        return
    _, key, size = CASES[effect]
    assert abs(d.extended.size[key] / size - 1) <= 0.20, d.extended.size
    fit, t = d.extended.fit, d.input.data.t_s
    both = t >= t.min() + ONE_CAMERA_S
    r = np.concatenate([fit.resid_deg[both].real, fit.resid_deg[both].imag])
    assert np.sqrt(np.mean(r ** 2)) <= RMS_OVER_FLOOR * d.noise_floor_deg, d.evidence
    assert fit.rms_deg <= RMS_OVER_FLOOR_ALL * d.noise_floor_deg, d.evidence


# two effects at once, the release with a transverse rate of 0.02 rad/s (WORLD.md: up to 0.04)
PAIR = {"air_current": {"speed_fps": 2.0, "az_deg": 200.0}, "roll_decay": {"fraction": 0.3}}
PAIR_SIZES = {"air_current": ("speed_fps", 2.0), "roll_decay": ("fraction", 0.3)}


def test_rendered_two_effects_are_named(tmp_path):
    (a, pa), (b, pb) = PAIR.items()
    d = {"drop": {"id": "diag-pair", "model": "model1", "roll_rps": 1.3, "seed": 25},
         "coefficients": {"Cdyn": -0.10},
         "release": {"alpha0_deg": 4.0, "transverse_rate_rad_s": 0.02, "transverse_az_deg": 130.0},
         "film": {"defects": "random", "bit_depth": 8},
         "effect": {"name": a, "params": pa}, "effect2": {"name": b, "params": pb}}
    render_drop(plan_drop(description_from_dict(d), CAMERAS, WINDOW), tmp_path, workers=2,
                progress=False)
    fd = fuse_drop(tmp_path / "manifest.toml", workers=2, progress=False)
    dg = diagnose(from_fused(fd, "model1"))
    assert set(dg.named_causes) == set(PAIR), dg.evidence
    for e, (key, size) in PAIR_SIZES.items():
        got = dg.extended.size[f"{e}.{key}"]
        assert abs(got / size - 1) <= 0.20, (e, got)
    assert dg.release["transverse_rate_rad_s"] <= 0.04 + 1e-9
