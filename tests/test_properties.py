"""Property-based tests of the input readers (issue 9): whatever a sidecar, manifest or drop
description holds, reading it gives a value or an `InputError` naming the file, never any
other exception (and, with warnings as errors, never a numpy overflow warning); whatever bytes
sit in a clip folder, the frame source gives frames of the camera's size or frames flagged
with `image=None` and a reason, or an `InputError`, never a crash."""

import copy
import datetime as dt
import math
import string
import tempfile
import tomllib
from pathlib import Path

import cv2
import numpy as np
import tomli_w
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from annulus.errors import InputError
from annulus.footage.frames import FrameSource
from annulus.footage.manifest import read_manifest
from annulus.footage.sidecar import parse_sidecar, read_sidecar, sidecar_dict
from annulus.synth.description import description_from_dict
from annulus.world.fields import load_toml
from annulus.world.registry import camera_profile

# 80 examples in CI; the profile's count under a deep run (tests/conftest.py)
_DEEP = settings.default.max_examples >= 1000
SETTINGS = settings(max_examples=settings.default.max_examples if _DEEP else 80,
                    deadline=None, derandomize=not _DEEP,
                    suppress_health_check=[HealthCheck.too_slow])

# ------------------------------------------------------------------ TOML values

_keys = st.text(string.ascii_lowercase + "_", min_size=1, max_size=12)
_floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, -0.0, 1e308, -1e308, 1e-308, 5e-324, 1e6, -1.0]))
_ints = st.one_of(st.integers(-(2**63), 2**63 - 1), st.sampled_from([0, 1, -1, 1024, 752]))
_scalars = st.one_of(
    _floats, _ints, st.booleans(), st.text(max_size=20),
    st.dates(), st.times(), st.datetimes(timezones=st.just(dt.UTC)),
    st.sampled_from(["mitchel10", "side356", "model3", "clips/x", "../x", "/abs", "", "\x00"]))
_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=5),
                            st.dictionaries(_keys, inner, max_size=5)),
    max_leaves=12)


def _only_input_errors(fn, *args, **kw):
    try:
        fn(*args, **kw)
    except InputError as e:
        assert str(e) and "\n" not in str(e)


@st.composite
def _mutated(draw, doc: dict, extra_keys: tuple[str, ...]):
    """A copy of `doc` with a few random edits: a value replaced by any TOML value, a key
    removed, a key added (possibly a known one in the wrong table), a table replaced."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 4))):
        tables = [doc] + [v for v in doc.values() if isinstance(v, dict)]
        t = draw(st.sampled_from(tables))
        op = draw(st.sampled_from(["set", "del", "add", "elem", "num"]))
        keys = sorted(t)
        if op == "set" and keys:
            t[draw(st.sampled_from(keys))] = draw(_values)
        elif op == "del" and keys:
            del t[draw(st.sampled_from(keys))]
        elif op == "add":
            t[draw(st.one_of(_keys, st.sampled_from(extra_keys)))] = draw(_values)
        elif op == "elem":
            arrays = [k for k in keys if isinstance(t[k], list) and t[k]]
            if arrays:
                a = t[draw(st.sampled_from(arrays))]
                a[draw(st.integers(0, len(a) - 1))] = draw(_scalars)
        elif op == "num":  # numbers anywhere in range: the readers' arithmetic stays finite
            nums = [k for k in keys if isinstance(t[k], (int, float, list))
                    and not isinstance(t[k], bool)]
            if nums:
                k = draw(st.sampled_from(nums))
                if isinstance(t[k], list):
                    t[k] = [draw(_floats | _ints) for _ in t[k]]
                else:
                    t[k] = draw(_floats | _ints)
    return doc


def _number_slots(v, where=()):
    """(container, key) of every number in a document, array elements included."""
    items = v.items() if isinstance(v, dict) else enumerate(v) if isinstance(v, list) else ()
    out = []
    for k, x in items:
        if isinstance(x, (int, float)) and not isinstance(x, bool):
            out.append((where, k))
        out += _number_slots(x, (*where, k))
    return out


@st.composite
def _renumbered(draw, doc):
    """`doc` with one to three of its numbers (scalars or array elements; several in one
    array as often as not) replaced by any number: huge, tiny, negative, zero, inf, NaN."""
    doc = copy.deepcopy(doc)
    slots = _number_slots(doc)
    first = draw(st.integers(0, len(slots) - 1))
    near = [i for i, s in enumerate(slots) if s[0] == slots[first][0]]
    picks = draw(st.lists(st.sampled_from(near), max_size=2)) + [first]
    for i in picks:
        where, k = slots[i]
        box = doc
        for w in where:
            box = box[w]
        box[k] = draw(_floats | _ints)
    return doc


def _toml_text(doc: dict) -> str | None:
    try:
        return tomli_w.dumps(doc)
    except (TypeError, ValueError):  # not representable (e.g. a mixed array of tables)
        return None


# ------------------------------------------------------------------ sidecars

_SIDECAR = sidecar_dict(camera_profile("mitchel10"))
_SIDE_KEYS = tuple({k for v in _SIDECAR.values() if isinstance(v, dict) for k in v}
                   | set(_SIDECAR))


@SETTINGS
@given(st.dictionaries(_keys | st.sampled_from(_SIDE_KEYS), _values, max_size=6))
def test_random_documents_as_sidecars(doc):
    _only_input_errors(parse_sidecar, doc, "camera.toml")


@SETTINGS
@given(st.one_of(_mutated(_SIDECAR, _SIDE_KEYS), _renumbered(_SIDECAR)))
# found by this test: a huge position overflowed (a numpy warning, not an InputError)
@example({**_SIDECAR, "pose": {**_SIDECAR["pose"], "position_ft": [1e308, 1.5, 472.0]}})
@example({**_SIDECAR, "pose": {**_SIDECAR["pose"], "image_up": [1e-320, 0.0, 0.0]}})
def test_mutated_sidecars(doc):
    _only_input_errors(parse_sidecar, doc, "camera.toml")
    text = _toml_text(doc)
    if text is not None:
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "camera.toml"
            p.write_text(text)
            _only_input_errors(read_sidecar, p, "mitchel10")


@SETTINGS
@given(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode),
                 _mutated(_SIDECAR, _SIDE_KEYS).map(lambda d: (_toml_text(d) or "").encode())
                 .flatmap(lambda b: st.tuples(st.just(b), st.integers(0, max(len(b), 1))))
                 .map(lambda bi: bi[0][:bi[1]] + b"\x00=[{'\"" + bi[0][bi[1]:])))
def test_random_text_as_toml(data):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "camera.toml"
        p.write_bytes(data)
        _only_input_errors(load_toml, p)
        _only_input_errors(read_sidecar, p)


# ------------------------------------------------------------------ manifests

_MANIFEST = {"drop": {"id": "d", "model": "model3", "release_height_ft": 466.0,
                      "net_height_ft": 7.0, "nominal_roll_rps": 1.3},
             "atmosphere": {"density_slug_ft3": 0.00227},
             "clips": {"top": ["clips/mitchel10"], "side": ["clips/side356"]}}
_MAN_KEYS = ("drop", "atmosphere", "clips", "model", "id", "top", "side", "shape",
             "half_angle_deg", "weight_lb", "light_depth_in", "nose_to_base_in")
_INLINE = {"shape": "60 deg", "half_angle_deg": 60.0, "weight_lb": 4.4, "I_slug_ft2": 0.0123,
           "Ix_slug_ft2": 0.0246, "cg_over_d_from_nose": 0.19, "nose_to_base_in": 3.77,
           "light_depth_in": 3.0, "edge_radius_in": 0.0, "CD": 0.87, "CLalpha": -0.6,
           "Cmalpha": -0.13}
_MANIFEST_INLINE = {**copy.deepcopy(_MANIFEST), "model": _INLINE}
del _MANIFEST_INLINE["drop"]["model"]


def _check_manifest(doc):
    text = _toml_text(doc)
    if text is None:
        return
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "clips" / "mitchel10").mkdir(parents=True)
        p = Path(d) / "manifest.toml"
        p.write_text(text)
        for check in (True, False):
            _only_input_errors(read_manifest, p, check_clips=check)


@SETTINGS
@given(st.one_of(_mutated(_MANIFEST, _MAN_KEYS), _mutated(_MANIFEST_INLINE, _MAN_KEYS),
                 _renumbered(_MANIFEST_INLINE)))
def test_mutated_manifests(doc):
    _check_manifest(doc)


_paths = st.one_of(
    st.text(max_size=30),
    st.lists(st.sampled_from(["..", ".", "clips", "mitchel10", "", "/", "~", "\x00", "a" * 300,
                              "é", " "]), max_size=6).map("/".join))


@SETTINGS
@given(st.lists(_paths, max_size=3), st.lists(_paths, max_size=3))
def test_manifest_clip_paths(top, side):
    doc = copy.deepcopy(_MANIFEST)
    doc["clips"] = {"top": top, "side": side}
    _check_manifest(doc)


# ------------------------------------------------------------------ descriptions

_DESC = {"drop": {"id": "t", "model": "model3", "roll_rps": 1.32, "seed": 3},
         "coefficients": {"Cdyn": -0.1}, "release": {"alpha0_deg": 4.0},
         "effect": {"name": "periodic_forcing", "params": {"cm": 0.004, "freq_hz": 0.8}},
         "film": {"defects": "none", "bit_depth": 8, "motion_blur": True}}


@SETTINGS
@given(st.one_of(_mutated(_DESC, ("Cdyn", "Cmalpha", "alpha0_deg", "name", "params",
                                  "bit_depth")), _renumbered(_DESC)))
def test_mutated_descriptions(doc):
    _only_input_errors(description_from_dict, doc, "drop.toml")


# ------------------------------------------------------------------ frame files

_SHAPE = (24, 32)  # rows, columns: small frames keep this fast
_rng = np.random.default_rng(9)
_GOOD = {
    ".png": cv2.imencode(".png", _rng.integers(0, 255, _SHAPE, dtype=np.uint8))[1].tobytes(),
    ".tif": cv2.imencode(".tif", _rng.integers(0, 65535, _SHAPE, dtype=np.uint16))[1].tobytes(),
}


@st.composite
def _frame_bytes(draw):
    """Random bytes, or a valid PNG/TIFF cut short, with bytes flipped or with its header
    followed by noise: the decoder gets far into damaged files, not only past the magic."""
    ext = draw(st.sampled_from([".png", ".tif", ".tiff"]))
    good = _GOOD[".png" if ext == ".png" else ".tif"]
    kind = draw(st.sampled_from(["random", "cut", "flip", "header"]))
    if kind == "random":
        data = draw(st.binary(max_size=400))
    elif kind == "cut":
        data = good[:draw(st.integers(0, len(good)))]
    elif kind == "flip":
        b = bytearray(good)
        for _ in range(draw(st.integers(1, 8))):
            b[draw(st.integers(0, len(b) - 1))] = draw(st.integers(0, 255))
        data = bytes(b)
    else:
        data = good[:draw(st.integers(8, 64))] + draw(st.binary(max_size=300))
    return ext, data


def _check_frames(src: FrameSource) -> list:
    frames = list(src)
    assert [f.number for f in frames] == sorted(f.number for f in frames)
    for f in frames:
        if f.image is None:
            assert f.problem
        else:
            assert f.image.shape == _SHAPE and f.image.dtype == np.float32
            assert np.isfinite(f.image).all()
    return frames


@SETTINGS
@given(st.lists(_frame_bytes(), min_size=1, max_size=4), st.booleans())
def test_random_bytes_as_frames(files, with_good):
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for i, (ext, data) in enumerate(files):
            (d / f"frame_{i + 1:06d}{ext}").write_bytes(data)
        if with_good:
            (d / "frame_000100.png").write_bytes(_GOOD[".png"])
        try:
            src = FrameSource(d, _SHAPE)
        except InputError:
            return
        frames = _check_frames(src)
        assert len(frames) == len(files) + with_good
        if with_good:
            assert frames[-1].image is not None


@SETTINGS
@given(st.sampled_from([".avi", ".mkv", ".mov", ".mp4", ".nut"]),
       st.one_of(st.binary(max_size=2000),
                 st.binary(min_size=4, max_size=4).map(lambda b: b"RIFF" + b + b"AVI LIST"),
                 st.just(b"\x1aE\xdf\xa3" + bytes(200))))
def test_random_bytes_as_video(ext, data):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"clip{ext}"
        p.write_bytes(data)
        try:
            src = FrameSource(p, _SHAPE)
        except InputError:
            return
        _check_frames(src)


def test_strategies_reach_the_readers():
    """The valid documents the mutations start from do parse (so the mutations test the
    readers, not a document that fails at once)."""
    assert parse_sidecar(copy.deepcopy(_SIDECAR), "camera.toml").profile == "mitchel10"
    assert description_from_dict(copy.deepcopy(_DESC), "d.toml").seed == 3
    for doc in (_MANIFEST, _MANIFEST_INLINE):
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "manifest.toml"
            p.write_text(tomli_w.dumps(doc))
            assert read_manifest(p, check_clips=False).id == "d"
    assert tomllib.loads(tomli_w.dumps({"x": math.inf}))["x"] == math.inf


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=60),
       st.sampled_from([np.float64, np.float32]), st.booleans())
def test_the_readers_median_is_numpys(values, dtype, square):
    """`annulus.track.order.median` (one selection) is np.median's value on finite data of
    any length, odd or even, ties included, and on a 2-D array taken whole."""
    from annulus.track.order import median

    x = np.asarray(values + values[: len(values) // 3], dtype)   # ties
    if square and x.size >= 4:
        x = x[: x.size // 2 * 2].reshape(2, -1)
    assert median(x) == float(np.median(x.astype(np.float64)))   # the midpoint in double
    assert math.isnan(median(np.empty(0)))
