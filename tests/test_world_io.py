"""World registry, clip sidecars and drop manifests: exact WORLD.md formats, round trips, and
errors that name the file and the field."""

import math
from dataclasses import replace
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from annulus.errors import InputError
from annulus.footage.manifest import read_manifest, write_manifest
from annulus.footage.sidecar import camera_for_clip, parse_sidecar, read_sidecar, write_sidecar
from annulus.world import WORLD, camera_profile, camera_profiles, model, models
from annulus.world.registry import Pose

WORLD_SIDECAR = """\
profile = "mitchel10"            # built-in intrinsics to start from
[intrinsics]                     # optional; any field overrides the profile
focal_length_mm = 254.0
pixel_pitch_mm = 0.0100
principal_point_px = [524.0, 376.0]
radial_k1 = 0.0                  # x_d = x_u (1 + k1 r²), r = undistorted radius / focal length
nominal_fps = 100.0
picture_columns = [24, 1024]     # [first, end) columns of the picture
[pose]
position_ft = [0.0, 1.5, 472.0]
look_at_ft = [0.0, 0.0, 7.0]
image_up = [1.0, 0.0, 0.0]       # building-frame direction that points toward row 0
[marks]
release_lamp_ft = [0.0, 4.0, 0.0]
timing_lamp_box_px = [2, 40, 22, 60]   # x0, y0, x1, y1 in the margin
timing_period_s = 0.1
timing_pulse_s = 0.010
"""

WORLD_MANIFEST = """\
[drop]
id = "drop16"
model = "model3"                 # an id from the models table, or an inline [model] table
release_height_ft = 466.0
net_height_ft = 7.0
nominal_roll_rps = 1.30          # from the spin-up log; the footage says what it really was
[atmosphere]
density_slug_ft3 = 0.00227
[clips]                          # paths relative to this file
top = ["clips/mitchel6", "clips/mitchel10", "clips/milliken6", "clips/milliken10"]
side = ["clips/side356", "clips/side154"]
"""


def test_models_table():
    ms = models()
    assert set(ms) == {"model1", "model2", "model3", "cone45", "cone515", "cone70"}
    m1, m2 = model("model1"), model("model2")
    assert m1.I_slug_ft2 / m2.I_slug_ft2 == pytest.approx(1.45, abs=0.01)
    assert model("model3").edge_radius_in == 0.5
    assert model("cone45").cg_over_d_from_nose == 0.28
    assert m1.area_ft2 == pytest.approx(math.pi * (14 / 12) ** 2 / 4)
    with pytest.raises(InputError, match="unknown model 'model9'"):
        model("model9")


def test_camera_profiles_and_world():
    cams = camera_profiles()
    assert set(cams) == {"mitchel6", "mitchel10", "milliken6", "milliken10", "side356", "side154"}
    assert cams["side154"].kind == "side" and cams["side154"].intrinsics.nominal_fps == 400
    assert cams["milliken10"].pose.image_up == (0.0, -1.0, 0.0)
    assert WORLD.release_point_ft == (0.0, 0.0, 466.0) and WORLD.net_height_ft == 7.0


def test_world_md_sidecar_reads(tmp_path):
    (tmp_path / "camera.toml").write_text(WORLD_SIDECAR)
    spec = read_sidecar(tmp_path, "mitchel10")
    assert spec == camera_profile("mitchel10")


def test_sidecar_round_trip(tmp_path):
    spec = camera_profile("side356")
    spec = replace(spec, pose=Pose((30.2, -0.1, 355.8), (0.0, 0.3, 356.1), (0.0, 0.01, 1.0)))
    write_sidecar(tmp_path, spec)
    assert read_sidecar(tmp_path) == spec


def test_sidecar_overrides_field_by_field(tmp_path):
    (tmp_path / "camera.toml").write_text('profile = "mitchel6"\n[intrinsics]\nradial_k1 = 0.01\n')
    spec = read_sidecar(tmp_path)
    assert spec.intrinsics.radial_k1 == 0.01
    assert spec.intrinsics.focal_length_mm == 152.4 and spec.pose == camera_profile(
        "mitchel6").pose


def test_clip_without_sidecar_uses_profile(tmp_path):
    assert camera_for_clip(tmp_path, "milliken6") == camera_profile("milliken6")
    with pytest.raises(InputError, match="no camera.toml"):
        camera_for_clip(tmp_path, None)


BAD_SIDECARS = [
    ("", "profile: missing field"),
    ('profile = "mitchel12"', "profile: unknown camera profile"),
    ('profile = 3', "profile: expected a string"),
    ('profile = "mitchel6"\n[intrinsics]\nfocal_length_mm = "long"', "intrinsics.focal_length_mm"),
    ('profile = "mitchel6"\n[intrinsics]\nfocal_length_mm = -1.0', "must be > 0"),
    ('profile = "mitchel6"\n[intrinsics]\nnominal_fps = nan', "must be finite"),
    ('profile = "mitchel6"\n[intrinsics]\nnominal_fps = inf', "must be finite"),
    ('profile = "mitchel6"\n[intrinsics]\nprincipal_point_px = [1.0]', "array of 2"),
    ('profile = "mitchel6"\n[intrinsics]\npicture_columns = [30, 20]', "picture_columns"),
    ('profile = "mitchel6"\n[intrinsics]\nzoom = 2', "intrinsics.zoom: unknown field"),
    ('profile = "mitchel6"\n[pose]\nlook_at_ft = [1.5, 0.0, 472.0]', "equals position_ft"),
    ('profile = "mitchel6"\n[pose]\nimage_up = [0.0, 0.0, 1.0]', "parallel"),
    ('profile = "mitchel6"\n[marks]\ntiming_pulse_s = 0.5', "shorter than"),
    ('profile = "mitchel6"\n[marks]\ntiming_lamp_box_px = [2, 40, 2, 60]', "timing_lamp_box_px"),
    ('profile = "mitchel6"\npose = 3', "pose: expected a table"),
    ('profile = "mitchel6"\n[intrinsics\n', "not valid TOML"),
]


@pytest.mark.parametrize("text,msg", BAD_SIDECARS)
def test_bad_sidecar_names_file_and_field(tmp_path, text, msg):
    p = tmp_path / "camera.toml"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        read_sidecar(p)
    assert str(p) in str(e.value) and msg in str(e.value)
    assert "\n" not in str(e.value)


def test_sidecar_profile_mismatch(tmp_path):
    (tmp_path / "camera.toml").write_text('profile = "mitchel6"\n')
    with pytest.raises(InputError, match="sidecar says 'mitchel6' but the camera was given as"):
        read_sidecar(tmp_path, "milliken10")


def _clips(tmp_path, names):
    for n in names:
        (tmp_path / n).mkdir(parents=True)


def test_world_md_manifest_reads_and_round_trips(tmp_path):
    _clips(tmp_path, [f"clips/{c}" for c in camera_profiles()])
    (tmp_path / "manifest.toml").write_text(WORLD_MANIFEST)
    m = read_manifest(tmp_path / "manifest.toml")
    assert m.id == "drop16" and m.model == model("model3") and m.nominal_roll_rps == 1.30
    assert m.top[1] == "clips/mitchel10" and len(m.side) == 2
    assert m.clip_dirs()["clips/side154"] == tmp_path / "clips/side154"
    write_manifest(tmp_path / "again.toml", m)
    assert replace(read_manifest(tmp_path / "again.toml"), path=None) == replace(m, path=None)


def test_manifest_inline_model(tmp_path):
    _clips(tmp_path, ["c/a"])
    fields = {k: getattr(model("cone70"), k) for k in (
        "shape", "half_angle_deg", "weight_lb", "I_slug_ft2", "Ix_slug_ft2",
        "cg_over_d_from_nose", "nose_to_base_in", "light_depth_in", "CD", "CLalpha", "Cmalpha")}
    doc = {"drop": {"id": "x", "model": fields, "nominal_roll_rps": 1.0}, "clips": {"top": ["c/a"]}}
    (tmp_path / "m.toml").write_text(tomli_w.dumps(doc))
    m = read_manifest(tmp_path / "m.toml")
    assert m.inline_model and m.model.Ix_slug_ft2 == 0.025
    write_manifest(tmp_path / "m2.toml", m)
    assert read_manifest(tmp_path / "m2.toml").model == m.model


BAD_MANIFESTS = [
    ('[drop]\nid = "a"\nmodel = "model7"\nnominal_roll_rps = 1.3\n[clips]\ntop = ["c"]',
     "drop.model: unknown model"),
    ('[drop]\nid = "a"\nnominal_roll_rps = 1.3\n[clips]\ntop = ["c"]', "drop.model: missing"),
    ('[drop]\nid = "a"\nmodel = "model3"\nnominal_roll_rps = 1.3\n[clips]\ntop = ["../c"]',
     "escapes the manifest's folder"),
    ('[drop]\nid = "a"\nmodel = "model3"\nnominal_roll_rps = 1.3\n[clips]\ntop = ["/etc"]',
     "escapes the manifest's folder"),
    ('[drop]\nid = "a"\nmodel = "model3"\nnominal_roll_rps = 1.3\n[clips]\ntop = ["gone"]',
     "clip folder 'gone' not found"),
    ('[drop]\nid = "a"\nmodel = "model3"\nnominal_roll_rps = nan\n[clips]\ntop = ["c"]',
     "drop.nominal_roll_rps: must be finite"),
    (('[drop]\nid = "a"\nmodel = "model3"\nnominal_roll_rps = 1.3\n[atmosphere]\n'
     'density_slug_ft3 = -1.0\n[clips]\ntop = ["c"]'), "atmosphere.density_slug_ft3"),
    ('[drop]\nid = "a"\nmodel = "model3"\nnominal_roll_rps = 1.3\n[clips]\ntop = []',
     "names no clips"),
    (('[drop]\nid = "a"\nmodel = "model3"\nnominal_roll_rps = 1.3\nnet_height_ft = 500.0\n'
     '[clips]\ntop = ["c"]'), "below release_height_ft"),
]


@pytest.mark.parametrize("text,msg", BAD_MANIFESTS)
def test_bad_manifest_names_file_and_field(tmp_path, text, msg):
    _clips(tmp_path, ["c"])
    p = tmp_path / "manifest.toml"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        read_manifest(p)
    assert str(p) in str(e.value) and msg in str(e.value)


def test_missing_manifest(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        read_manifest(tmp_path / "none.toml")


_scalar = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                    st.text(max_size=8), st.booleans(),
                    st.lists(st.floats(allow_nan=True), max_size=5))
_table = st.dictionaries(st.sampled_from(
    ["focal_length_mm", "pixel_pitch_mm", "principal_point_px", "radial_k1", "nominal_fps",
     "picture_columns", "position_ft", "look_at_ft", "image_up", "release_lamp_ft",
     "timing_lamp_box_px", "timing_period_s", "timing_pulse_s", "x"]), _scalar, max_size=6)


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(profile=st.one_of(st.sampled_from(list(camera_profiles())), _scalar),
       tables=st.dictionaries(st.sampled_from(["intrinsics", "pose", "marks", "extra"]),
                              st.one_of(_table, _scalar), max_size=3))
def test_sidecar_parsing_never_crashes(profile, tables):
    data = {"profile": profile, **tables}
    try:
        spec = parse_sidecar(data, Path("camera.toml"))
    except InputError as e:
        assert str(e).startswith("camera.toml")
    else:
        assert spec.intrinsics.focal_length_mm > 0


@settings(max_examples=200, deadline=None)
@given(drop=st.dictionaries(st.sampled_from(["id", "model", "release_height_ft",
                                              "net_height_ft", "nominal_roll_rps"]),
                            _scalar, max_size=5),
       clips=st.one_of(_scalar, st.dictionaries(st.sampled_from(["top", "side"]),
                                                st.lists(st.text(max_size=6), max_size=3))))
def test_manifest_parsing_never_crashes(tmp_path_factory, drop, clips):
    d = tmp_path_factory.mktemp("m")
    p = d / "manifest.toml"
    try:
        p.write_text(tomli_w.dumps({"drop": drop, "clips": clips}))
    except (TypeError, ValueError):
        return  # not expressible as TOML
    try:
        read_manifest(p)
    except InputError as e:
        assert str(e).startswith(str(p))
