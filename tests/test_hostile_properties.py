"""Property tests of every parser and command-line entry point (issue 17): random bytes,
random TOML (nested arbitrarily deep) and random numbers (huge, tiny, zero, negative, inf,
NaN) find no traceback. A command gives exit 0 or exactly one error line and exit 2; a
parser gives a value or an InputError; nothing writes its inputs.

Examples per property: the hypothesis profile's (tests/conftest.py: 200 in CI, 10,000 with
``HYPOTHESIS_PROFILE=deep`` or ``--hypothesis-profile=deep``).
"""

import contextlib
import copy
import io
import math
import os
import string
import tempfile
from pathlib import Path

import numpy as np
import tomli_w
from hypothesis import example, given, settings
from hypothesis import strategies as st

from annulus.cli.drop import main as drop_main
from annulus.cli.sim import main as sim_main
from annulus.cli.synth import main as synth_main
from annulus.cli.track import main as track_main
from annulus.errors import InputError
from annulus.footage.safe_io import decode_image, image_header
from annulus.track.clock import fit_clock
from annulus.world.fields import load_toml
from test_properties import _DESC, _MANIFEST, _SIDECAR, _mutated, _renumbered, _values

PROGS = {track_main: "annulus-track", drop_main: "annulus-drop", sim_main: "annulus-sim",
         synth_main: "annulus-synth"}
SETTINGS = settings()  # the loaded profile (tests/conftest.py)

_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e300, -1e300, 1e-300, 5e-324, 1e6, -1e6, 1e-6, 1.0, -1.0,
                     100.0, 1000.0, 1e3 + 1e-9]),
    st.integers(-(2**70), 2**70))


def _num_text(x) -> str:
    return repr(x) if not isinstance(x, float) or math.isfinite(x) else str(x)


def _cli(fn, argv) -> tuple[int, str]:
    """Run a command; check the contract: exit 0, or exit 2 with one error line."""
    err = io.StringIO()
    out = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = fn(argv)
    e = err.getvalue()
    assert "Traceback" not in e, e
    assert rc in (0, 2), (rc, e)
    if rc == 2:
        lines = [ln for ln in e.split("\n") if ln.startswith(f"{PROGS[fn]}: error: ")]
        assert len(lines) == 1 and e.endswith(lines[0] + "\n"), e
        assert lines[0].isprintable(), lines[0]  # no control character in the line
    return rc, out.getvalue()


def _nested_toml(depth: int, kind: str) -> bytes:
    if kind == "array":
        return b"x = " + b"[" * depth + b"]" * depth + b"\n"
    if kind == "inline":
        return b"x = " + b"{a = " * depth + b"1" + b"}" * depth + b"\n"
    return b"x = " + b"[{a = " * depth + b"1" + b"}]" * depth + b"\n"


_toml_bytes = st.one_of(
    st.binary(max_size=300),
    st.text(max_size=300).map(lambda s: s.encode("utf-8", "surrogatepass")),
    st.builds(_nested_toml, st.integers(1, 100_000), st.sampled_from(["array", "inline", "mix"])),
    st.dictionaries(st.text(string.ascii_lowercase, min_size=1, max_size=8), _values,
                    max_size=5).map(lambda d: _dumps(d).encode()))


def _dumps(d) -> str:
    try:
        return tomli_w.dumps(d)
    except (TypeError, ValueError):
        return ""


# ------------------------------------------------------------------ parsers

@SETTINGS
@given(_toml_bytes)
@example(_nested_toml(100_000, "array"))
def test_load_toml_on_any_bytes(data):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.toml"
        p.write_bytes(data)
        try:
            v = load_toml(p)
        except InputError as e:
            assert str(p) in str(e) and "\n" not in str(e)
        else:
            assert isinstance(v, dict)
        assert p.read_bytes() == data


@SETTINGS
@given(st.one_of(st.binary(max_size=600),
                 st.tuples(st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)).map(
                     lambda wh: b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR"
                     + wh[0].to_bytes(4, "big") + wh[1].to_bytes(4, "big") + bytes(40)),
                 st.binary(max_size=200).map(lambda b: b"II*\x00\x08\x00\x00\x00" + b),
                 st.binary(max_size=200).map(lambda b: b"MM\x00*\x00\x00\x00\x08" + b)),
       st.sampled_from([None, (24, 32), (752, 1024)]))
def test_images_from_any_bytes(data, shape):
    """A frame file of any bytes decodes to an image or a reason, never raises, and a header
    beyond the cap or of another size is never decoded."""
    size = image_header(data)
    assert size is None or (len(size) == 2 and all(isinstance(v, int) for v in size))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "frame_000001.png"
        p.write_bytes(data)
        r = decode_image(p, shape)
        assert isinstance(r, (str, np.ndarray))
        if isinstance(r, np.ndarray) and shape is not None and size is not None:
            assert r.shape[:2] == shape


@SETTINGS
@given(st.lists(_numbers, min_size=3, max_size=60), st.lists(_numbers, min_size=3,
                                                             max_size=60), _numbers)
def test_clock_from_any_levels(box, lamp, fps):
    n = min(len(box), len(lamp))
    box = np.nan_to_num(np.asarray(box[:n], float), nan=0.0, posinf=1e300, neginf=-1e300)
    lamp = np.nan_to_num(np.asarray(lamp[:n], float), nan=0.0, posinf=1e300, neginf=-1e300)
    fps = float(fps)
    if not (math.isfinite(fps) and 20 <= fps <= 1e5):
        fps = 100.0
    with np.errstate(all="ignore"):
        c = fit_clock(np.arange(n), box, lamp, fps)
    assert c is None or (math.isfinite(c.fps) and c.fps > 0)


# ------------------------------------------------------------------ the commands

def _clip(d: Path, sidecar: bytes | None) -> Path:
    c = d / "drop" / "clips" / "mitchel10"
    c.mkdir(parents=True)
    if sidecar is not None:
        (c / "camera.toml").write_bytes(sidecar)
    return c


@SETTINGS
@given(_toml_bytes, st.sampled_from(["sidecar", "manifest", "description"]))
def test_commands_on_any_input_file(data, which):
    """Random bytes or TOML as a clip's sidecar (annulus-track), a manifest (annulus-drop)
    or a description (annulus-synth): exit 2 with one line, the file unchanged."""
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        if which == "sidecar":
            c = _clip(d, data)
            f = c / "camera.toml"
            argv, fn = [str(c), "--model", "model3"], track_main
        elif which == "manifest":
            _clip(d, None)
            f = d / "drop" / "manifest.toml"
            f.write_bytes(data)
            argv, fn = [str(f), "--out", str(d / "res")], drop_main
        else:
            f = d / "drop.toml"
            f.write_bytes(data)
            argv, fn = [str(f), "--out", str(d / "o"), "--quiet", "--window", "5:1"], synth_main
        rc, _ = _cli(fn, argv)
        assert rc == 2
        assert f.read_bytes() == data
        assert not (d / "res").exists() and not (d / "o").exists()


@SETTINGS
@given(st.one_of(_mutated(_SIDECAR, ("focal_length_mm", "timing_period_s")),
                 _renumbered(_SIDECAR)))
def test_track_on_any_sidecar_numbers(doc):
    """Any numbers in a sidecar: refused with one line, or accepted and the clip (empty
    here) then refused for having no frames."""
    text = _dumps(doc)
    with tempfile.TemporaryDirectory() as d:
        c = _clip(Path(d), text.encode())
        rc, _ = _cli(track_main, [str(c), "--model", "model3"])
        assert rc == 2


@SETTINGS
@given(st.one_of(_mutated(_MANIFEST, ("id", "release_height_ft", "top")),
                 _renumbered(_MANIFEST)),
       st.sampled_from(["d", "../escaped", "a/b", "..", "/abs", "", "ok-1.2"]))
def test_drop_on_any_manifest_numbers(doc, drop_id):
    doc = copy.deepcopy(doc)
    if isinstance(doc.get("drop"), dict):
        doc["drop"]["id"] = drop_id
    text = _dumps(doc)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        _clip(d, None)
        m = d / "drop" / "manifest.toml"
        m.write_text(text)
        rc, _ = _cli(drop_main, [str(m), "--out", str(d / "res")])
        assert rc == 2   # clips without frames or sidecars: never gets to a result
        assert not (d / "escaped").exists() and not (d.parent / "escaped").exists()


@SETTINGS
@given(st.one_of(_mutated(_DESC, ("Cdyn", "roll_rps", "params")), _renumbered(_DESC)))
def test_synth_on_any_description_numbers(doc):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "drop.toml"
        p.write_text(_dumps(doc))
        rc, _ = _cli(synth_main, [str(p), "--out", str(Path(d) / "o"), "--quiet",
                                  "--window", "5:1"])
        assert rc == 2 and not (Path(d) / "o").exists()


_effects = st.sampled_from([
    [], ["--effect", "periodic_forcing"], ["--effect", "magnus"], ["--effect", "nutation"],
    ["--effect", "roll_decay"], ["--effect", "air_current"]])


@settings(SETTINGS, max_examples=max(50, SETTINGS.max_examples // 2))
@given(_numbers, _numbers, st.one_of(st.none(), _numbers), st.one_of(st.none(), _numbers),
       _effects, st.lists(st.tuples(st.sampled_from(["cm", "cmpa", "cone_deg", "fraction",
                                                     "speed_fps", "freq_hz", "az_deg"]),
                                    _numbers), max_size=2))
@example(1e6, -0.1, None, None, [], [])
@example(1.3, 1e300, None, None, [], [])
@example(1.3, -0.1, None, None, ["--effect", "periodic_forcing"], [("cm", 1e300)])
@example(100.0, 1000.0, None, None, [], [])
@example(0.0, 0.0, None, None, ["--effect", "roll_decay"], [("fraction", 1)])  # deep run
def test_sim_on_any_numbers(roll, cdyn, cma, cla, effect, params):
    """annulus-sim with any numbers: a table of finite numbers (exit 0) or one line (2)."""
    argv = ["--model", "model3", f"--roll-rps={_num_text(roll)}", f"--cdyn={_num_text(cdyn)}"]
    if cma is not None:
        argv.append(f"--cmalpha={_num_text(cma)}")
    if cla is not None:
        argv.append(f"--clalpha={_num_text(cla)}")
    argv += effect
    if effect:
        argv += [f"--effect-param={k}={_num_text(v)}" for k, v in params]
    rc, out = _cli(sim_main, argv)
    if rc == 0:
        lines = out.splitlines()
        assert lines[0].startswith("t_s,") and len(lines) > 2
        assert "nan" not in out.lower() and "inf" not in out.lower()
    else:
        assert out == ""


_words = st.one_of(
    st.sampled_from(["--out", "--rerun", "--workers", "--camera", "--model", "--cameras",
                     "--window", "--no-cache", "--scheduler", "--roll-rps", "--cdyn",
                     "--effect", "--effect-param", "--alpha0-deg", "--quiet", "-h2", "--",
                     "mitchel10", "model3", "0", "-1", "1e6", "nan", "a:b", "/dev/zero",
                     "/dev/null/x", "/nonexistent", ".", ""]),
    st.text(max_size=12), _numbers.map(_num_text))


@SETTINGS
@given(st.sampled_from([track_main, drop_main, synth_main, sim_main]),
       st.lists(_words, max_size=6))
@example(track_main, ["\x1e"])  # the deep run: a control character in a path
@example(track_main, [os.fsdecode(b"clip\xff")])
def test_any_command_line(fn, argv):
    """Any words on any command line: exit 0 or one error line, never a traceback (never
    a real run: no clip, manifest or description here is whole)."""
    if fn is not sim_main and "--help" in argv:
        return
    with tempfile.TemporaryDirectory() as d, contextlib.chdir(d):
        try:
            _cli(fn, argv)
        except SystemExit as e:  # --help / -h: argparse's own exit 0
            assert e.code == 0
