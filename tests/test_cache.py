"""The stage cache's parts: the JSON codec is lossless for the stages' objects and refuses to
build anything but annulus data classes; keys follow content, not place; a clip's digest
changes with any frame's content and its memo is used only while the files are unchanged."""

import json
import os
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from annulus.cache import codec
from annulus.cache.store import StageCache, clip_digest, code_digest, key_of
from annulus.match.fit import Estimate
from annulus.physics.sixdof import SimParams
from annulus.track.clock import Clock
from annulus.world.registry import camera_profile, model


def test_codec_round_trip_is_exact():
    table = pd.DataFrame({"frame": np.arange(5, dtype=np.int64),
                          "t_s": [0.1, np.nan, 1 / 3, -0.0, np.inf],
                          "status": ["ok", "partial", None, "ok", "damaged"],
                          "flag": [True, False, True, True, False],
                          "f32": np.linspace(0, 1, 5, dtype=np.float32)})
    obj = {"table": table, "spec": camera_profile("mitchel10"), "model": model("model3"),
           "clock": Clock(1.0, 100.0, 1e-5, 1e-4, float("nan"), 7),
           "est": Estimate(-0.1, 0.01), "arr": np.arange(6.0).reshape(2, 3) / 7,
           "xi": np.array([1 + 2j, np.nan + 0j]), "t": (1, "a", None), "keys": {3: "x"},
           "scalar": np.float64(0.1), "i": np.int32(3), "sim": SimParams(model("model1"), 1.3,
                                                                         -0.1)}
    back = codec.loads(codec.dumps(obj))
    pd.testing.assert_frame_equal(back["table"], table, check_exact=True)
    assert back["spec"] == obj["spec"] and back["model"] == obj["model"]
    assert back["clock"].n_pulses == 7 and np.isnan(back["clock"].release_lamp_t_s)
    assert isinstance(back["est"], Estimate) and back["est"] == obj["est"]
    assert back["arr"].dtype == float and np.array_equal(back["arr"], obj["arr"])
    assert np.array_equal(back["xi"], obj["xi"], equal_nan=True)
    assert back["t"] == (1, "a", None) and back["keys"] == {3: "x"}
    assert type(back["scalar"]) is np.float64 and type(back["i"]) is np.int32
    assert back["sim"] == obj["sim"]


@pytest.mark.parametrize("cls", ["os:PathLike", "builtins:eval", "subprocess:Popen",
                                 "annulus.cache.store:StageCache", "annulus.cache.codec:encode"])
def test_codec_builds_only_annulus_data_classes(cls):
    with pytest.raises(ValueError):
        codec.decode({codec.TAG: "dc", "cls": cls, "f": {}})


def test_codec_refuses_unknown_objects():
    with pytest.raises(TypeError):
        codec.encode({"f": lambda: 0})


def test_keys_follow_content():
    a = {"clip": "abc", "spec": camera_profile("mitchel10"), "workers": 2}
    assert key_of(a) == key_of(dict(reversed(list(a.items()))))
    assert key_of(a) != key_of(dict(a, workers=1))
    assert key_of(a) != key_of(dict(a, spec=camera_profile("milliken6")))
    assert len(code_digest(("track",))) == 64 and code_digest(("track",)) != code_digest(
        ("match",))


def test_clip_digest_and_its_memo(tmp_path):
    clip = tmp_path / "clip"
    clip.mkdir()
    for k in range(3):
        (clip / f"frame_{k:06d}.png").write_bytes(bytes([k]) * 1000)
    (clip / "camera.toml").write_text('profile = "mitchel10"\n')
    (clip / ".hidden.tmp").write_text("ignored")
    memo = tmp_path / "memo"
    d0 = clip_digest(clip, memo)
    assert d0 == clip_digest(clip) == clip_digest(clip, memo)
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in clip.iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    assert clip_digest(copy, memo) == d0  # content, not place
    # Same size and time stamp, other content: caught, because the memo is not trusted for
    # files modified within 2 s of its hashing (the documented limit: an edit that keeps an
    # older file's size and time stamp goes unseen).
    f = clip / "frame_000001.png"
    st = f.stat()
    f.write_bytes(bytes([9]) * 1000)
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert clip_digest(clip, memo) != d0
    (clip / "camera.toml").write_text('profile = "mitchel10"\n# edited\n')
    assert clip_digest(clip, memo) != clip_digest(copy)


def test_stage_cache_put_get_and_bad_entries(tmp_path):
    msgs = []
    c = StageCache(tmp_path, log=msgs.append)
    assert c.get("fit", "k1") is None
    value = {"t": pd.DataFrame({"a": [1.0, 2.0]}), "e": Estimate(1.0, 0.5)}
    c.put("fit", "k1", value)
    got = c.get("fit", "k1")
    pd.testing.assert_frame_equal(got["t"], value["t"])
    assert got["e"] == value["e"]
    path = tmp_path / "fit" / "k1.json"
    doc = json.loads(path.read_text())
    doc["value"] = {codec.TAG: "dc", "cls": "builtins:eval", "f": {}}
    path.write_text(json.dumps(doc))
    assert c.get("fit", "k1") is None and "not usable" in msgs[-1]
    path.write_text("{truncated")
    assert c.get("fit", "k1") is None
    c.put("fit", "k2", {"f": print})  # not cacheable: skipped with a note, no file
    assert not (tmp_path / "fit" / "k2.json").exists() and "not cached" in msgs[-1]
    assert StageCache(None).get("fit", "k1") is None


def test_stage_entry_from_other_fields_is_a_miss(tmp_path):
    c = StageCache(tmp_path, log=lambda m: None)
    clock = Clock(1.0, 100.0, 1e-5, 1e-4, 0.0, 7)
    c.put("track", "k", clock)
    path = tmp_path / "track" / "k.json"
    doc = json.loads(path.read_text())
    doc["value"]["f"]["extra_field"] = 1.0
    path.write_text(json.dumps(doc))
    assert c.get("track", "k") is None
    c.put("track", "k", replace(clock, fps=99.0))
    assert c.get("track", "k").fps == 99.0


def test_stored_diagnosis_round_trips(tmp_path):
    """A Diagnosis's extensions hold functions (no JSON): stored by name, with its input left
    out, and restored whole (`annulus.cache.diagnosis`)."""
    from annulus.cache.diagnosis import restore, storable
    from annulus.diagnose.channels import ChannelFit
    from annulus.diagnose.extensions import EXTENSIONS
    from annulus.diagnose.select import Candidate, Diagnosis
    from annulus.diagnose.xifit import XiFit

    base = XiFit(EXTENSIONS["none"], {"Cdyn": -0.1, "Cmalpha": -0.16}, ("Cdyn", "Cmalpha"),
                 812.5, 0.071, 398, {"Cdyn": 0.011}, 1.1, 3.2, True,
                 np.array([0.1 + 0.2j, -1 / 3 + 0j]), (-0.1, 0.01))
    ext = replace(base, ext=EXTENSIONS["nonlinear_static"], chi2=400.25,
                  theta={"Cdyn": -0.12, "Cmalpha": -0.15, "cma2": 0.02}, rms_deg=0.05)
    side = ChannelFit("p", 2.0, 1.0, 100, 1.5, 1, {"Clp": -0.01}, 0.8)
    cands = (Candidate("nonlinear_static", 40.2, 40.2, ext, None, {"cma2": 0.02}),
             Candidate("roll_decay", 3.1, 0.0, None, side, {"Clp": -0.01}))
    inp = object()
    d = Diagnosis("nonlinear_static", base, cands[0], cands, 0.07, {"check": "x", "ratio": 0.5},
                  {"peaks": [], "white": np.float64(0.3)}, "evidence", inp)
    with pytest.raises(TypeError):
        codec.encode(replace(d, input=None))
    c = StageCache(tmp_path, log=lambda m: None)
    c.put("diagnose", "k", storable(d))
    back = restore(c.get("diagnose", "k"), inp)
    assert back.input is inp and back.to_json() == d.to_json()
    assert back.baseline.ext is EXTENSIONS["none"]
    assert back.extended.fit.ext is EXTENSIONS["nonlinear_static"]
    assert back.candidates[1].fit is None and back.candidates[1].side == side
    assert np.array_equal(back.baseline.resid_deg, base.resid_deg)
    assert back.extended.fit.theta == ext.theta and back.held_out == d.held_out
