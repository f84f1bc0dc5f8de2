"""Hostile input, second round (issue 17): the kinds a careless script or a new user meets
that the first corpus (test_bad_inputs.py) did not hold.

Every case of the exit-2 corpus is checked for the whole contract: exit code 2, exactly one
line on stderr naming the file (or option) and the field, no traceback, every input file's
bytes unchanged (frames, sidecars, manifests, descriptions), and no output written (the
outputs the command was asked for are absent). Each runs under an alarm, so a case that
would hang (a FIFO read) fails instead of stopping the suite. docs/robustness.md says what
is checked and what each kind of fault gives.
"""

import os
import shlex
import shutil
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import tomli_w

from annulus.cli.common import cap_workers
from annulus.cli.drop import main as drop_main
from annulus.cli.sim import main as sim_main
from annulus.cli.synth import main as synth_main
from annulus.cli.track import main as track_main
from annulus.errors import InputError
from annulus.footage.safe_io import decode_image, image_header, read_input
from annulus.track.clock import fit_clock
from annulus.world.fields import load_toml
from test_bad_inputs import (
    CAM,
    DESCRIPTION,
    MANIFEST,
    PROGS,
    _clip,
    _edit,
    _env,
    _one_line_error,
    _sidecar,
)

H, W = 752, 1024
BAD = os.fsdecode(b"clip\xff\xfe")  # a name that is not UTF-8 (as a Linux folder may be)


def _snapshot(root: Path) -> dict[str, bytes]:
    """Every regular file under root (links not followed) with its bytes."""
    out = {}
    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            p = os.path.join(dirpath, f)
            if os.path.isfile(p) and not os.path.islink(p):
                with open(p, "rb") as fh:
                    out[p] = fh.read()
    return out


class _Alarm(Exception):
    pass


def _alarm(signum, frame):
    raise _Alarm("the command hung")


def _run(fn, argv, timeout=30):
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(timeout)
    try:
        return fn(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _nested(depth: int) -> bytes:
    return b"x = " + b"[" * depth + b"]" * depth + b"\n"


def _png_header(w: int, h: int) -> bytes:
    """A PNG whose header says w x h grey 8-bit (its data a small, valid zlib stream)."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(
            ">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(b"\x00" * 4096)) + chunk(b"IEND", b""))


def _tiff_header(w: int, h: int) -> bytes:
    tags = [(256, 4, 1, w), (257, 4, 1, h), (258, 3, 1, 8), (259, 3, 1, 1), (262, 3, 1, 1),
            (273, 4, 1, 8), (277, 3, 1, 1), (278, 4, 1, h), (279, 4, 1, 16)]
    ifd = struct.pack("<H", len(tags)) + b"".join(
        struct.pack("<HHI", t, ty, c) + (struct.pack("<HH", v, 0) if ty == 3 else
                                         struct.pack("<I", v)) for t, ty, c, v in tags)
    return b"II*\x00" + struct.pack("<I", 8 + 16) + b"\x00" * 16 + ifd + struct.pack("<I", 0)


# ------------------------------------------------------------------ the exit-2 corpus
# Each case: (main, argv, needles of the one error line, outputs that must not exist).

CASES = {}


def case(fn):
    CASES[fn.__name__] = fn
    return fn


def _drop_with(tmp, text: str | bytes):
    _clip(tmp, _sidecar())
    m = tmp / "drop" / "manifest.toml"
    m.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp / "res"
    return drop_main, [str(m), "--out", str(out)], m, out


def _track(c: Path, *extra: str):
    return track_main, [str(c), "--model", "model3", *extra]


# --- crashes in the libraries under us

@case
def video_name_not_utf8(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    v = c / (BAD + ".mkv")
    v.write_bytes(b"\x1aE\xdf\xa3" + b"\x00" * 64)
    return (*_track(v), ["not valid UTF-8", "clip\\xff\\xfe.mkv"], [])


@case
def rerun_path_not_utf8(tmp):
    c = _clip(tmp, _sidecar())
    out = tmp / (BAD + ".rrd")
    return (*_track(c, "--rerun", str(out)), ["--rerun", "not valid UTF-8"], [out])


@case
def sidecar_deeply_nested_array(tmp):
    c = _clip(tmp, _sidecar(), frames=1)
    (c / "camera.toml").write_bytes(_nested(50_000))
    return (*_track(c), [str(c / "camera.toml"), "nested too deeply"], [])


@case
def manifest_deeply_nested_array(tmp):
    fn, argv, m, out = _drop_with(tmp, MANIFEST.encode() + b"[more]\n" + _nested(50_000))
    return fn, argv, [str(m), "nested too deeply"], [out]


@case
def description_deeply_nested_array(tmp):
    p = tmp / "drop.toml"
    p.write_bytes(_nested(50_000))
    out = tmp / "o"
    return synth_main, [str(p), "--out", str(out), "--quiet"], [str(p), "nested too deeply"], \
        [out]


@case
def manifest_clip_is_a_symlink_loop(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, '"clips/mitchel10"', '"clips/loop"'))
    (tmp / "drop" / "clips" / "loop").symlink_to("loop")
    return fn, argv, [str(m), "clips.top", "symlink loop"], [out]


@case
def manifest_clip_two_link_loop(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, "side = []", 'side = ["a/x"]'))
    (tmp / "drop" / "a").symlink_to("b")
    (tmp / "drop" / "b").symlink_to("a")
    return fn, argv, [str(m), "clips.side", "symlink loop"], [out]


@case
def manifest_is_a_symlink_loop(tmp):
    m = tmp / "m.toml"
    m.symlink_to("m.toml")
    out = tmp / "res"
    return drop_main, [str(m), "--out", str(out)], [str(m), "symlink loop"], [out]


@case
def sidecar_is_a_symlink_loop(tmp):
    c = _clip(tmp, None)
    (c / "camera.toml").symlink_to("camera.toml")
    return (*_track(c), [str(c / "camera.toml"), "symlink loop"], [])


@case
def clip_is_a_symlink_loop(tmp):
    c = tmp / "clip"
    c.symlink_to("clip")
    return track_main, [str(c), "--model", "model3"], [str(c), "symlink loop"], []


@case
def looped_toml_beside_the_clip_in_the_model_look_up(tmp):
    c = _clip(tmp, _sidecar())
    (tmp / "drop" / "manifest.toml").unlink()
    (tmp / "drop" / "other.toml").symlink_to("other.toml")
    return track_main, [str(c)], [str(c), "no drop manifest names this clip"], []


# --- numbers that pass the type checks but break the maths

@case
def manifest_release_height_1e300(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, "= 466.0", "= 1e300"))
    return fn, argv, [str(m), "drop.release_height_ft", "must be <= 5000"], [out]


@case
def manifest_fall_of_one_foot(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, "= 7.0", "= 465.0"))
    return fn, argv, [str(m), "drop.net_height_ft", "leaves a fall of 1 ft"], [out]


@case
def manifest_density_1e300(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, "= 0.00227", "= 1e300"))
    return fn, argv, [str(m), "atmosphere.density_slug_ft3", "must be <="], [out]


@case
def manifest_inline_model_weight_1e300(tmp):
    inline = ('model = { shape = "x", half_angle_deg = 60.0, weight_lb = 1e300, '
              "I_slug_ft2 = 0.01, Ix_slug_ft2 = 0.02, cg_over_d_from_nose = 0.2, "
              "nose_to_base_in = 3.8, light_depth_in = 3.0, CD = 0.9, CLalpha = -0.6, "
              "Cmalpha = -0.13 }")
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, 'model = "model3"', inline))
    return fn, argv, [str(m), "model.weight_lb", "must be <="], [out]


@case
def manifest_inline_model_inertia_1e_300(tmp):
    inline = ('model = { shape = "x", half_angle_deg = 60.0, weight_lb = 4.4, '
              "I_slug_ft2 = 1e-300, Ix_slug_ft2 = 0.02, cg_over_d_from_nose = 0.2, "
              "nose_to_base_in = 3.8, light_depth_in = 3.0, CD = 0.9, CLalpha = -0.6, "
              "Cmalpha = -0.13 }")
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, 'model = "model3"', inline))
    return fn, argv, [str(m), "model.I_slug_ft2", "must be >="], [out]


@case
def sim_roll_rate_1e6(tmp):
    return sim_main, ["--model", "model3", "--roll-rps", "1e6", "--cdyn", "-0.1"], [
        "--roll-rps", "must be within [-100, 100]"], []


@case
def sim_cdyn_1e300(tmp):
    return sim_main, ["--model", "model3", "--roll-rps", "1.3", "--cdyn", "1e300"], [
        "--cdyn", "must be within"], []


@case
def sim_cmalpha_minus_1e300(tmp):
    return sim_main, ["--model", "model3", "--roll-rps", "1.3", "--cdyn", "-0.1",
                      "--cmalpha=-1e300"], ["--cmalpha", "must be within"], []


@case
def sim_effect_param_1e300(tmp):
    return sim_main, ["--model", "model3", "--roll-rps", "1.3", "--cdyn", "-0.1", "--effect",
                      "periodic_forcing", "--effect-param", "cm=1e300"], [
        "--effect-param", "'cm' must be within"], []


@case
def sim_diverging_in_range(tmp):
    """Each number within its bounds, together beyond what the model computes: a clear
    error, never a CSV of NaN."""
    return sim_main, ["--model", "model3", "--roll-rps", "100", "--cdyn", "1000"], [
        "annulus-sim: error: "], []


@case
def sidecar_timing_period_of_a_microsecond(tmp):
    c = _clip(tmp, _sidecar(**{"marks.timing_period_s": 1e-6, "marks.timing_pulse_s": 1e-7}))
    return (*_track(c), [str(c / "camera.toml"), "marks.timing_pulse_s"], [])


@case
def sidecar_timing_period_under_two_frames(tmp):
    c = _clip(tmp, _sidecar(**{"marks.timing_period_s": 0.015}))
    return (*_track(c), [str(c / "camera.toml"), "marks.timing_period_s",
                         "shorter than two frames"], [])


@case
def sidecar_frame_rate_too_low_for_the_lamp(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.nominal_fps": 5.0}))
    return (*_track(c), [str(c / "camera.toml"), "timing_period_s",
                         "shorter than two frames at nominal_fps 5"], [])


@case
def sidecar_absurd_optics(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.focal_length_mm": 0.1,
                               "intrinsics.pixel_pitch_mm": 10.0}))
    return (*_track(c), [str(c / "camera.toml"), "intrinsics.focal_length_mm",
                         "field of view"], [])


@case
def sidecar_telescope_optics(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.focal_length_mm": 1.0e5,
                               "intrinsics.pixel_pitch_mm": 1e-5}))
    return (*_track(c), [str(c / "camera.toml"), "field of view"], [])


@case
def sidecar_distortion_folding_the_picture(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.focal_length_mm": 10.0,
                               "intrinsics.radial_k1": -0.9}))
    return (*_track(c), [str(c / "camera.toml"), "intrinsics.radial_k1", "folds"], [])


@case
def sidecar_timing_box_over_the_picture(tmp):
    c = _clip(tmp, _sidecar(**{"marks.timing_lamp_box_px": [400, 300, 420, 320]}))
    return (*_track(c), [str(c / "camera.toml"), "marks.timing_lamp_box_px",
                         "overlap the picture"], [])


@case
def sidecar_pulse_of_a_nanosecond(tmp):
    c = _clip(tmp, _sidecar(**{"marks.timing_pulse_s": 1e-9}))
    return (*_track(c), [str(c / "camera.toml"), "marks.timing_pulse_s", "must be >="], [])


@case
def description_roll_rate_1e6(tmp):
    p = tmp / "drop.toml"
    p.write_text(_edit(DESCRIPTION, "roll_rps = 1.32", "roll_rps = 1e6"))
    out = tmp / "o"
    return synth_main, [str(p), "--out", str(out), "--quiet"], [str(p), "drop.roll_rps"], [out]


@case
def description_cdyn_1e300(tmp):
    p = tmp / "drop.toml"
    p.write_text(_edit(DESCRIPTION, "-0.10", "1e300"))
    out = tmp / "o"
    return synth_main, [str(p), "--out", str(out), "--quiet"], [str(p), "coefficients.Cdyn",
                                                                 "must be <="], [out]


@case
def description_effect_param_1e300(tmp):
    p = tmp / "drop.toml"
    p.write_text(DESCRIPTION + '[effect]\nname = "periodic_forcing"\nparams = { cm = 1e300 }\n')
    out = tmp / "o"
    return synth_main, [str(p), "--out", str(out), "--quiet"], [str(p), "effect.params",
                                                                 "'cm' must be within"], [out]


# --- special files

@case
def sidecar_is_a_fifo(tmp):
    c = _clip(tmp, None)
    os.mkfifo(c / "camera.toml")
    return (*_track(c), [str(c / "camera.toml"), "is a FIFO"], [])


@case
def sidecar_links_to_dev_zero(tmp):
    c = _clip(tmp, None)
    (c / "camera.toml").symlink_to("/dev/zero")
    return (*_track(c), [str(c / "camera.toml"), "is a device"], [])


@case
def manifest_is_a_fifo(tmp):
    m = tmp / "m.toml"
    os.mkfifo(m)
    out = tmp / "res"
    return drop_main, [str(m), "--out", str(out)], [str(m), "is a FIFO"], [out]


@case
def manifest_links_to_dev_zero(tmp):
    m = tmp / "m.toml"
    m.symlink_to("/dev/zero")
    out = tmp / "res"
    return drop_main, [str(m), "--out", str(out)], [str(m), "is a device"], [out]


@case
def description_is_a_fifo(tmp):
    p = tmp / "drop.toml"
    os.mkfifo(p)
    out = tmp / "o"
    return synth_main, [str(p), "--out", str(out), "--quiet"], [str(p), "is a FIFO"], [out]


@case
def sidecar_of_five_megabytes(tmp):
    c = _clip(tmp, None)
    (c / "camera.toml").write_bytes(tomli_w.dumps(_sidecar()).encode()
                                    + b"# padding\n" * 500_000)
    return (*_track(c), [str(c / "camera.toml"), "too large"], [])


@case
def every_frame_a_fifo_or_a_device(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    os.mkfifo(c / "frame_000001.png")
    (c / "frame_000002.png").symlink_to("/dev/zero")
    return (*_track(c), [str(c), "none of the 2 frames", "not a regular file"], [])


@case
def video_links_to_dev_zero(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    v = c / "clip.mkv"
    v.symlink_to("/dev/zero")
    return (*_track(v), [str(v), "expected a clip folder"], [])


# --- memory bombs: the header is read first

@case
def png_bomb_30000_squared(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    (c / "frame_000001.png").write_bytes(_png_header(30000, 30000))
    return (*_track(c), [str(c), "size 30000x30000 differs", "1024x752"], [])


@case
def tiff_bomb_50000_squared(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    (c / "frame_000001.tif").write_bytes(_tiff_header(50000, 50000))
    return (*_track(c), [str(c), "size 50000x50000 differs"], [])


# --- outputs over inputs

@case
def out_over_a_frame(tmp):
    c = _clip(tmp, _sidecar(), frames=2)
    return (*_track(c, "--out", str(c / "frame_000100.png")),
            ["--out", "frame_000100.png", "input"], [])


@case
def out_as_a_new_frame_name(tmp):
    c = _clip(tmp, _sidecar(), frames=2)
    out = c / "frame_001000.png"
    return (*_track(c, "--out", str(out)), ["--out", "read as footage"], [out])


@case
def out_over_a_frame_of_another_clip(tmp):
    c = _clip(tmp, _sidecar(), frames=2)
    other = tmp / "drop" / "clips" / "milliken10"
    other.mkdir()
    cv2.imwrite(str(other / "frame_000005.png"), np.zeros((8, 8), np.uint8))
    out = other / "frame_000006.png"
    return (*_track(c, "--out", str(out)), ["--out", "read as footage"], [out])


@case
def out_over_the_sidecar(tmp):
    c = _clip(tmp, _sidecar())
    return (*_track(c, "--out", str(c / "camera.toml")), ["--out", "camera.toml", "input"], [])


@case
def out_over_the_manifest(tmp):
    c = _clip(tmp, _sidecar())
    return (*_track(c, "--out", str(tmp / "drop" / "manifest.toml")),
            ["--out", "manifest.toml", "input"], [])


@case
def out_over_the_video(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    v = c / "clip.mkv"
    v.write_bytes(b"not really a video")
    return (*_track(v, "--out", str(v)), ["--out", "clip.mkv", "input"], [])


@case
def out_through_a_link_to_a_frame(tmp):
    c = _clip(tmp, _sidecar())
    link = tmp / "table.csv"
    link.symlink_to(c / "frame_000100.png")
    return (*_track(c, "--out", str(link)), ["--out", "input"], [])


@case
def rerun_over_a_frame(tmp):
    c = _clip(tmp, _sidecar())
    return (*_track(c, "--rerun", str(c / "frame_000100.png")), ["--rerun", "input"], [])


@case
def out_and_rerun_the_same_file(tmp):
    c = _clip(tmp, _sidecar())
    out = tmp / "x.csv"
    return (*_track(c, "--out", str(out), "--rerun", str(out)),
            ["--rerun", "also --out", "one output would be lost"], [out])


@case
def two_clips_of_one_camera_in_a_manifest(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, '["clips/mitchel10"]',
                                             '["clips/mitchel10", "clips/copy"]'))
    shutil.copytree(tmp / "drop" / "clips" / CAM, tmp / "drop" / "clips" / "copy")
    return fn, argv, [str(m), "clips", "'clips/mitchel10' and 'clips/copy'",
                      "camera 'mitchel10'"], [out / "tracks"]


@case
def drop_out_inside_a_clip_folder(tmp):
    fn, argv, _m, _ = _drop_with(tmp, MANIFEST)
    out = tmp / "drop" / "clips" / CAM / "res"
    argv[-1] = str(out)
    return fn, argv, ["--out", "inside the clip folder 'clips/mitchel10'"], [out]


@case
def drop_out_is_the_manifest(tmp):
    fn, argv, m, _ = _drop_with(tmp, MANIFEST)
    argv[-1] = str(m)
    return fn, argv, ["--out", "is the manifest"], []


@case
def drop_manifest_named_like_an_output(tmp):
    """A manifest named fused.csv in the output folder would be written over."""
    fn, _argv, _m, _ = _drop_with(tmp, MANIFEST)
    m = tmp / "drop" / "fused.csv"
    (tmp / "drop" / "manifest.toml").rename(m)
    return fn, [str(m), "--out", str(tmp / "drop")], ["--out", "fused.csv",
                                                       "an output may take"], []


@case
def synth_out_over_its_description(tmp):
    out = tmp / "o"
    out.mkdir()
    p = out / "manifest.toml"
    p.write_text(DESCRIPTION)
    return synth_main, [str(p), "--out", str(out), "--quiet"], [
        "--out", "would be overwritten"], [out / "truth", out / "clips"]


# --- paths out of the output folder

@case
def drop_id_escaping_the_output(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, 'id = "d"', 'id = "../escaped"'))
    return fn, argv, [str(m), "drop.id", "not a safe file name"], [out, tmp / "escaped"]


@case
def drop_id_absolute(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, 'id = "d"', f'id = "{tmp}/abs"'))
    return fn, argv, [str(m), "drop.id", "not a safe file name"], [out, tmp / "abs"]


@case
def drop_id_with_a_slash(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, 'id = "d"', 'id = "a/b"'))
    return fn, argv, [str(m), "drop.id", "not a safe file name"], [out]


@case
def drop_id_empty(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, 'id = "d"', 'id = ""'))
    return fn, argv, [str(m), "drop.id", "not a safe file name"], [out]


@case
def drop_id_dot_dot(tmp):
    fn, argv, m, out = _drop_with(tmp, _edit(MANIFEST, 'id = "d"', 'id = ".."'))
    return fn, argv, [str(m), "drop.id", "not a safe file name"], [out]


@case
def description_id_escaping(tmp):
    p = tmp / "drop.toml"
    p.write_text(_edit(DESCRIPTION, 'id = "t"', 'id = "../../x"'))
    out = tmp / "o"
    return synth_main, [str(p), "--out", str(out), "--quiet"], [str(p), "drop.id"], [out]


# --- silently wrong: non-ASCII digits are not frame numbers

@case
def arabic_indic_digits_are_not_frame_numbers(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    cv2.imwrite(str(tmp / "x.png"), np.full((H, W), 60, np.uint8))
    for name in ("frame_\u0660\u0660\u0661.png", "frame_\uff11\uff12.png",
                 "frame_\u0967\u0968.tif", "frame_000001.png\n", " frame_000002.png"):
        shutil.copy(tmp / "x.png", c / name)
    return (*_track(c), [str(c), "no frames"], [])


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_input_is_one_line_exit_2(name, tmp_path, capsys):
    fn, argv, needles, outputs = CASES[name](tmp_path)
    before = _snapshot(tmp_path)
    t0 = time.monotonic()
    rc = _run(fn, argv)
    cap = capsys.readouterr()
    assert rc == 2, cap.err
    _one_line_error(cap.err, PROGS[fn], *needles)
    assert time.monotonic() - t0 < 20, "too slow for an input check"
    assert _snapshot(tmp_path) == before, "an input was changed"
    for o in outputs:
        assert not os.path.lexists(o), o
    if fn is sim_main:
        assert cap.out == "", "a partial table on stdout"


def test_corpus_size():
    assert len(CASES) >= 40


# ------------------------------------------------------------------ measured, not refused

def _flat_clip(c: Path, n: int = 3) -> None:
    c.mkdir(parents=True)
    (c / "camera.toml").write_text(tomli_w.dumps(_sidecar()))
    rng = np.random.default_rng(1)
    for k in range(n):
        # bytes written by Python: OpenCV's own imwrite would crash on a non-UTF-8 name
        png = cv2.imencode(".png", rng.integers(40, 90, (H, W), dtype=np.uint8))[1]
        (c / f"frame_{k + 1:06d}.png").write_bytes(png.tobytes())


def test_clip_folder_not_utf8_is_measured(tmp_path, capsys):
    """The folder's name is not UTF-8 (OpenCV would crash on it): the frames are read from
    their bytes and the clip measured; the inputs are untouched."""
    c = tmp_path / BAD
    _flat_clip(c)
    before = _snapshot(tmp_path)
    out = tmp_path / "t.csv"
    rc = _run(track_main, [str(c), "--model", "model3", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "Traceback" not in err
    t = pd.read_csv(out)
    assert list(t.frame) == [1, 2, 3]
    assert {k: v for k, v in _snapshot(tmp_path).items() if k != str(out)} == before


def test_bomb_among_good_frames_is_a_damaged_row(tmp_path, capsys):
    c = tmp_path / "clip"
    _flat_clip(c)
    (c / "frame_000004.png").write_bytes(_png_header(30000, 30000))
    os.mkfifo(c / "frame_000005.png")
    out = tmp_path / "t.csv"
    t0 = time.monotonic()
    assert _run(track_main, [str(c), "--model", "model3", "--out", str(out)]) == 0
    assert time.monotonic() - t0 < 20
    capsys.readouterr()
    t = pd.read_csv(out).set_index("frame")
    assert t.loc[4, "status"] == "damaged" and "30000x30000" in t.loc[4, "problem"]
    assert t.loc[5, "status"] == "damaged" and t.loc[5, "problem"] == "not a regular file"


def test_non_ascii_digit_names_beside_frames_are_ignored(tmp_path, capsys):
    c = tmp_path / "clip"
    _flat_clip(c)
    shutil.copy(c / "frame_000001.png", c / "frame_\uff19\uff19.png")
    out = tmp_path / "t.csv"
    assert _run(track_main, [str(c), "--model", "model3", "--out", str(out)]) == 0
    capsys.readouterr()
    assert list(pd.read_csv(out).frame) == [1, 2, 3]


@pytest.mark.slow  # starts a pool of workers: 15-40 s on a loaded machine
def test_workers_capped_at_the_cores(tmp_path, capsys):
    assert cap_workers(1000) == (os.cpu_count() or 1)
    with pytest.raises(InputError):
        cap_workers(0)
    c = tmp_path / "clip"
    _flat_clip(c)
    out = tmp_path / "t.csv"
    # a pool's start beside another xdist worker's renders took over 30 s: hung is longer
    assert _run(track_main, [str(c), "--model", "model3", "--out", str(out),
                             "--workers", "1000"], timeout=120) == 0
    capsys.readouterr()
    assert len(pd.read_csv(out)) == 3


def test_render_workers_capped_at_the_work(monkeypatch, tmp_path):
    """annulus-synth --workers 1000 starts no more processes than chunks and cores."""
    import multiprocessing.context as mpc

    import annulus.synth.drop as sd

    started = []

    class Ctx:
        def Pool(self, n, **kw):
            started.append(n)
            raise RuntimeError("stop here")

    monkeypatch.setattr(sd.mp, "get_context", lambda *a: Ctx())
    assert mpc  # the real module stays imported
    from synthkit import description

    plan = sd.plan_drop(description(defects="none", bit_depth=8), [CAM], (4.0, 4.02))
    with pytest.raises(RuntimeError, match="stop here"):
        sd.render_drop(plan, tmp_path / "o", workers=1000, progress=False)
    assert started and started[0] <= (os.cpu_count() or 1)


def test_clock_of_pure_noise_is_no_clock():
    """A timing box of noise has lit runs at random: no timing lamp, not a clock."""
    for seed in range(5):
        rng = np.random.default_rng(seed)
        k = np.arange(400)
        assert fit_clock(k, rng.normal(50, 10, 400), rng.normal(50, 10, 400), 100.0) is None
        lit = (rng.random(400) < 0.15) * 200.0
        assert fit_clock(k, lit, rng.normal(50, 10, 400), 100.0) is None


def test_clock_of_pulses_still_fits():
    k = np.arange(400)
    box = np.where((k % 10) == 3, 200.0, 10.0) + np.random.default_rng(0).normal(0, 2, 400)
    c = fit_clock(k, box, np.full(400, 10.0), 100.0)
    assert c is not None and abs(c.fps - 100.0) < 0.5


# ------------------------------------------------------------------ the safe readers

def test_read_input_never_opens_a_fifo(tmp_path):
    f = tmp_path / "pipe.toml"
    os.mkfifo(f)
    with pytest.raises(InputError, match="is a FIFO"):
        _run(lambda _: load_toml(f), None, timeout=5)


def test_read_input_caps_size(tmp_path):
    f = tmp_path / "big"
    f.write_bytes(b"x" * 2000)
    with pytest.raises(InputError, match="too large"):
        read_input(f, 1000)
    assert read_input(f, 2000) == b"x" * 2000


def test_image_header_sizes():
    assert image_header(_png_header(30000, 20000)) == (30000, 20000)
    assert image_header(_tiff_header(50000, 40000)) == (50000, 40000)
    _, buf = cv2.imencode(".png", np.zeros((7, 9), np.uint8))
    assert image_header(buf.tobytes()) == (9, 7)
    _, buf = cv2.imencode(".tiff", np.zeros((7, 9), np.uint16))
    assert image_header(buf.tobytes()) == (9, 7)
    assert image_header(b"") is None and image_header(b"II*\x00\xff\xff\xff\xff") is None


def test_decode_image_refuses_a_bomb_without_decoding(tmp_path, monkeypatch):
    f = tmp_path / "frame_000001.png"
    f.write_bytes(_png_header(30000, 30000))
    monkeypatch.setattr(cv2, "imdecode", lambda *a: pytest.fail("decoded"))
    assert "too large" in decode_image(f, None)
    assert "differs" in decode_image(f, (H, W))


# ------------------------------------------------------------------ process hygiene

def _cmd(prog: str, *argv: str) -> list[str]:
    code = (f"import sys; from annulus.cli.{prog} import main; "
            "sys.exit(main(sys.argv[1:]))")
    return [sys.executable, "-c", code, *argv]


def test_sim_with_stdout_closed_is_an_error():
    cmd = shlex.join(_cmd("sim", "--model", "model3", "--roll-rps", "1.3", "--cdyn", "-0.1"))
    p = subprocess.run(cmd + " >&-", shell=True, env=_env(), stderr=subprocess.PIPE,
                       timeout=120, check=False)
    err = p.stderr.decode()
    assert p.returncode == 2, err
    assert "Traceback" not in err and "stdout is closed" in err


def test_track_with_stderr_closed_still_writes(tmp_path):
    c = tmp_path / "clip"
    _flat_clip(c)
    out = tmp_path / "t.csv"
    cmd = shlex.join(_cmd("track", str(c), "--model", "model3", "--out", str(out)))
    p = subprocess.run(cmd + " 2>&-", shell=True, env=_env(), timeout=120, check=False)
    assert p.returncode == 0
    assert len(pd.read_csv(out)) == 3


def _children(pid: int) -> set[int]:
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(x) for x in (task / "children").read_text().split()}
        except OSError:
            pass
    for k in list(out):
        out |= _children(k)
    return out


@pytest.mark.slow
def test_sigterm_during_tracking_leaves_no_process(tmp_path):
    """SIGTERM while the reader pool is busy: exit 143, one line, and neither the pool's
    workers nor the resource tracker outlive the command."""
    c = tmp_path / "clip"
    _flat_clip(c, n=200)
    out = tmp_path / "t.csv"
    p = subprocess.Popen(_cmd("track", str(c), "--model", "model3", "--out", str(out),
                              "--workers", "2"), env=_env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE)
    kids: set[int] = set()
    t0 = time.monotonic()
    try:
        while len(kids) < 2 and time.monotonic() - t0 < 120:  # the pool is up
            assert p.poll() is None, p.stderr.read().decode()
            kids |= _children(p.pid)
            time.sleep(0.05)
        time.sleep(1.0)
        kids |= _children(p.pid)
        p.send_signal(signal.SIGTERM)
        rc = p.wait(30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    err = p.stderr.read().decode()
    p.stderr.close()
    assert rc == 128 + signal.SIGTERM, err
    assert "Traceback" not in err and "annulus-track: terminated" in err
    assert not out.exists()
    def alive():
        out = []
        for k in kids:
            try:
                if "zombie" not in Path(f"/proc/{k}/status").read_text().lower():
                    out.append(k)
            except OSError:
                pass
        return out

    t1 = time.monotonic()
    while alive() and time.monotonic() - t1 < 10:  # the resource tracker: its last clean-up
        time.sleep(0.1)
    assert not alive(), alive()


# ------------------------------------------------------------------ silently wrong, on footage
# A few rendered frames (test_bad_inputs' release segment and a short data stretch at 4 s).

@pytest.fixture(scope="module")
def good_clip(tmp_path_factory):
    from test_bad_inputs import _render

    return _render(tmp_path_factory.mktemp("hostile") / "good", (4.0, 4.06)) / "clips" / CAM


def _notes(clip: Path, tmp: Path, capsys, *extra: str) -> tuple[pd.DataFrame, list[str]]:
    out = tmp / "t.csv"
    rc = track_main([str(clip), "--out", str(out), *(extra or ("--model", "model3"))])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "Traceback" not in err
    return pd.read_csv(out), [ln for ln in err.splitlines() if ": note: " in ln]


def _renumber_data(clip: Path, tmp: Path, by: int) -> Path:
    c = tmp / "clip"
    shutil.copytree(clip, c)
    fr = sorted(int(p.stem[6:]) for p in c.glob("frame_*.png"))
    cut = int(np.argmax(np.diff(fr))) + 1
    for k in reversed(fr[cut:]):
        (c / f"frame_{k:06d}.png").rename(c / f"frame_{k + by:06d}.png")
    return c


@pytest.mark.slow
def test_right_model_and_numbering_give_no_note(good_clip, tmp_path, capsys):
    t, notes = _notes(good_clip, tmp_path, capsys)
    assert (t.status == "ok").sum() >= 5
    assert not notes, notes


@pytest.mark.slow
def test_gap_of_thousands_in_frame_numbers_is_noted(good_clip, tmp_path, capsys):
    c = _renumber_data(good_clip, tmp_path, 5000)
    before = _snapshot(c)
    _, notes = _notes(c, tmp_path, capsys)
    assert any("stamped after" in n and "frame numbering" in n for n in notes), notes
    assert _snapshot(c) == before


@pytest.mark.slow
def test_times_shifted_by_a_renumbering_are_noted(good_clip, tmp_path, capsys):
    """Data frames renumbered 60 later (0.6 s at 100 fps): the base is then higher than the
    model has fallen at the times stamped, and the note says so."""
    _, notes = _notes(_renumber_data(good_clip, tmp_path, 60), tmp_path, capsys)
    assert any("where model3 would have fallen to" in n for n in notes), notes


@pytest.mark.slow
@pytest.mark.parametrize("other", ["cone45", "cone70"])
def test_model_that_disagrees_with_the_footage_is_noted(good_clip, tmp_path, capsys, other):
    """The footage is model3's (light 3 in deep); told it is cone45 (5 in) or cone70 (2 in)
    the light's tilt and the ellipses' disagree, and a note names the light depth."""
    _, notes = _notes(good_clip, tmp_path, capsys, "--model", other)
    assert any(f"{other}'s light depth" in n for n in notes), notes


def test_clip_digest_of_a_folder_not_utf8(tmp_path):
    """The stage cache hashes a clip whose folder and files are not UTF-8 (and passes over a
    FIFO in it), and the digest of a UTF-8 clip is what it was (the same bytes hashed)."""
    from annulus.cache.store import clip_digest

    c = tmp_path / BAD
    _flat_clip(c, n=1)
    (c / os.fsdecode(b"notes\xff.txt")).write_bytes(b"x")
    os.mkfifo(c / "frame_000009.png")
    with open(c / "huge.bin", "wb") as f:  # a sparse 64 GB file beside the frames: not read
        f.truncate(64 << 30)
    d1 = clip_digest(c, memo_dir=tmp_path / "memo")
    assert d1 == clip_digest(c, memo_dir=tmp_path / "memo") == clip_digest(c)
    u = tmp_path / "utf8"
    _flat_clip(u, n=1)
    import hashlib

    from annulus.cache.store import _hash_file
    h = hashlib.sha256()
    (u / "notes.txt").write_text("not footage: not hashed")
    for f in sorted(p for p in u.iterdir() if p.is_file() and p.suffix != ".txt"):
        h.update(f"{f.name}\0{_hash_file(f)}\n".encode())
    assert clip_digest(u) == h.hexdigest()


def _top_table(n=8, t0=4.0, z=None, alpha=5.0, light=5.0):
    from annulus.track.consistency import fall_ft
    from annulus.world.registry import model

    t = np.linspace(t0, t0 + 0.07, n)
    if z is None:
        z = 466.0 - fall_ft(model("model3"), t)
    return pd.DataFrame({"status": ["ok"] * n, "t_s": t, "base_z_ft": z,
                         "alpha_t_deg": alpha, "alpha_light_deg": light,
                         "alpha_ellipse_deg": 5.0})


def test_model_notes_on_tables():
    """The checks of a track against its model, on made-up tables: none for a consistent
    one; one each for a base too high, a light at the wrong depth, an absurd tilt; none for
    the fall when the clip is not timed from release."""
    from annulus.track.consistency import model_notes
    from annulus.world.registry import camera_profile, model

    spec, m = camera_profile(CAM), model("model3")
    assert model_notes(_top_table(), spec, m) == []
    high = _top_table()
    high["base_z_ft"] += 60.0
    assert any("above where model3" in n for n in model_notes(high, spec, m))
    assert model_notes(high, spec, m, timed=False) == []
    assert any("light depth" in n for n in model_notes(_top_table(light=8.0), spec, m))
    assert any("beyond any drop" in n for n in model_notes(_top_table(alpha=89.0), spec, m))
    assert model_notes(_top_table(n=3, alpha=89.0), spec, m) == []  # too few frames
    assert model_notes(_top_table(), camera_profile("side356"), m) == []


def test_numbering_notes():
    from annulus.track.consistency import net_time_s, numbering_notes
    from annulus.world.registry import model

    m = model("model3")
    assert 8.0 < net_time_s(m) < 9.0
    rel = np.arange(0, 50)
    data = np.arange(500, 560)
    t = np.concatenate([rel, data]) / 100.0 - 0.25
    assert numbering_notes(np.concatenate([rel, data]), t, m, 100.0, True) == []
    late = np.concatenate([rel, data + 5000])
    notes = numbering_notes(late, late / 100.0 - 0.25, m, 100.0, True)
    assert any("stamped after" in n for n in notes)
    three = np.concatenate([rel, data, data + 200])
    assert any("jump 2 times" in n for n in numbering_notes(three, three / 100.0 - 0.25, m,
                                                             100.0, True))


def test_hostile_cache_entries_are_recomputed(tmp_path):
    """A cache entry nested too deeply for the JSON parser, or a memo that is a FIFO, is not
    usable: recomputed (never a hang or a traceback)."""
    from annulus.cache.store import StageCache, clip_digest

    cache = StageCache(tmp_path / ".cache")
    cache.log = lambda *a: None
    p = cache._path("fit", "k" * 64)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("[" * 100_000 + "]" * 100_000)
    assert cache.get("fit", "k" * 64) is None
    c = tmp_path / "clip"
    _flat_clip(c, n=1)
    memo = tmp_path / "memo"
    d0 = clip_digest(c)
    memo.mkdir()
    for f in memo.parent.glob("memo/*"):
        f.unlink()
    clip_digest(c, memo)
    (m,) = memo.glob("*.json")
    m.unlink()
    os.mkfifo(m)
    assert _run(lambda _: clip_digest(c, memo), None, timeout=10) == d0


def test_recording_is_complete_or_absent(tmp_path, capsys, monkeypatch):
    """--rerun is written to a temporary file and renamed once flushed: a recorder that
    fails leaves no recording and no temporary file, and says so in one line (exit 2);
    one that works leaves the whole recording."""
    import rerun as rr

    c = tmp_path / "clip"
    _flat_clip(c)
    res = tmp_path / "res"
    rrd = res / "t.rrd"
    assert _run(track_main, [str(c), "--model", "model3", "--out", str(res / "t.csv"),
                             "--rerun", str(rrd)]) == 0
    capsys.readouterr()
    good = rrd.read_bytes()
    assert good and sorted(p.name for p in res.iterdir()) == ["t.csv", "t.rrd"]

    def boom(self, *a, **k):
        raise RuntimeError("Failed to write: No space left on device (os error 28)")

    monkeypatch.setattr(rr.RecordingStream, "flush", boom)
    rc = _run(track_main, [str(c), "--model", "model3", "--out", str(res / "u.csv"),
                           "--rerun", str(rrd)])
    err = capsys.readouterr().err
    assert rc == 2
    _one_line_error(err, "annulus-track", str(rrd), "cannot write the recording",
                    "No space left")
    assert rrd.read_bytes() == good
    assert not [p.name for p in res.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_termination_signals_unwind_the_command(sig, capsys):
    """SIGTERM and SIGHUP are raised in the command as ^C is: its clean-up runs, one line,
    exit 128 + the signal; the default handlers are back afterwards."""
    from annulus.cli.common import guarded

    cleaned = []

    @guarded("annulus-x")
    def main(argv):
        try:
            os.kill(os.getpid(), sig)
            time.sleep(5)
            return 0
        finally:
            cleaned.append(True)

    # under nohup SIGHUP starts ignored, and a command leaves it so: the test wants a default
    before = signal.signal(sig, signal.SIG_DFL)
    try:
        assert main([]) == 128 + sig
        assert cleaned == [True]
        assert capsys.readouterr().err == "annulus-x: terminated\n"
        assert signal.getsignal(sig) is signal.SIG_DFL
    finally:
        signal.signal(sig, before)
