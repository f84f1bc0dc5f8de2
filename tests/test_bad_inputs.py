"""Bad input and faults (issue 9): clear errors, nothing lost.

The contract every command keeps:

* Bad input (a file that is not what WORLD.md says, an option that makes no sense) is exit
  code 2 and exactly one line on stderr, ``<prog>: error: <file>: [<field>: ]<what is wrong>``,
  never a traceback. For a command-line option the option takes the file's place.
* A fault of the system (read-only output folder, full disk) is also one line naming the
  output path and the OS's reason, exit 2; the output is written atomically, so an earlier
  output file is left whole (and no temporary file is left behind).
* A clip that is partly good is measured: the frames that cannot be used are rows with status
  ``damaged`` (undecodable, truncated, empty, of another size than the camera's scans, of an
  unsupported pixel type, all black or white), the run exits 0. Only when *no* frame can be
  used at all is it an error (exit 2), since there is nothing to measure.
* Footage that is readable but shows nothing is not an error: a clip with the model never in
  view gives exit 0 with every data frame ``no_model`` (and a note on stderr that nothing was
  measured); a clip where the light is never visible gives exit 0 with the base measured and
  status ``no_light``. The table is the honest answer there; refusing it would lose the
  frames' times and the release.
* Frames are taken in film-frame order from the numbers in their names, whatever the names'
  zero padding or the folder's listing order; two files with one number (``frame_000001.png``
  and ``frame_1.png``) are an error, since which is the real scan cannot be known.

The exit-2 corpus needs no rendering (it fails before any frame is measured, or on frames made
here); the partly-good clips and the kill test use a few frames rendered by annulus.synth.
"""

import copy
import errno
import math
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import tomli_w

import annulus
from annulus.cli.drop import main as drop_main
from annulus.cli.sim import main as sim_main
from annulus.cli.synth import main as synth_main
from annulus.cli.track import main as track_main
from annulus.footage.sidecar import sidecar_dict
from annulus.world.registry import camera_profile

CAM = "mitchel10"
H, W = 752, 1024
PROGS = {track_main: "annulus-track", drop_main: "annulus-drop", sim_main: "annulus-sim",
         synth_main: "annulus-synth"}
MANIFEST = """\
[drop]
id = "d"
model = "model3"
release_height_ft = 466.0
net_height_ft = 7.0
nominal_roll_rps = 1.3
[atmosphere]
density_slug_ft3 = 0.00227
[clips]
top = ["clips/mitchel10"]
side = []
"""
DESCRIPTION = """\
[drop]
id = "t"
model = "model3"
roll_rps = 1.32
seed = 3
[coefficients]
Cdyn = -0.10
"""


def _one_line_error(err: str, prog: str, *needles: str) -> str:
    """stderr is exactly one line: the command's error, naming the file and the problem."""
    assert "Traceback" not in err, err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith(f"{prog}: error: "), err
    for n in needles:
        assert n in err, (n, err)
    return err


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new)


def _sidecar(**edits) -> dict:
    """The profile's sidecar as data; edits are 'section.key' (or 'key') = value, None
    deletes the field."""
    d = sidecar_dict(camera_profile(CAM))
    for path, v in edits.items():
        *sec, key = path.split(".")
        t = d[sec[0]] if sec else d
        if v is None:
            del t[key]
        else:
            t[key] = v
    return d


def _grey_png(path: Path, value: int = 60, shape=(H, W), dtype=np.uint8) -> None:
    cv2.imwrite(str(path), np.full(shape, value, dtype))


def _clip(tmp: Path, sidecar: dict | bytes | None = None, frames: int = 1) -> Path:
    """drop/clips/mitchel10 with a sidecar (data, raw bytes, or none) and flat frames, under
    a drop folder whose manifest names it."""
    (tmp / "drop").mkdir(exist_ok=True)
    (tmp / "drop" / "manifest.toml").write_text(MANIFEST)
    c = tmp / "drop" / "clips" / CAM
    c.mkdir(parents=True)
    if isinstance(sidecar, bytes):
        (c / "camera.toml").write_bytes(sidecar)
    elif sidecar is not None:
        (c / "camera.toml").write_text(tomli_w.dumps(sidecar))
    for k in range(frames):
        _grey_png(c / f"frame_{100 + k:06d}.png", 40 + k)
    return c


# ---------------------------------------------------------------- the exit-2 corpus
# Each case: (main, argv, the things the one error line must say), set up under tmp.

CASES = {}


def case(fn):
    CASES[fn.__name__] = fn
    return fn


@case
def empty_folder(tmp):
    d = tmp / "empty"
    d.mkdir()
    return track_main, [str(d), "--camera", CAM, "--model", "model3"], [str(d), "no frames"]


@case
def no_image_files(tmp):
    d = tmp / "junk"
    d.mkdir()
    (d / "notes.txt").write_text("scan log")
    (d / "Thumbs.db").write_bytes(b"\x00" * 64)
    _grey_png(d / "frame_000001.jpg")  # a picture, but not a scan format the clip holds
    return track_main, [str(d), "--camera", CAM, "--model", "model3"], [str(d), "no frames"]


@case
def frames_that_are_not_images(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    for k in range(4):
        (c / f"frame_{k:06d}.png").write_text("this is not a PNG")
    return track_main, [str(c)], [str(c), "none of the 4 frames", "unreadable or truncated"]


@case
def zero_byte_and_truncated_pngs_only(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    (c / "frame_000001.png").write_bytes(b"")
    good = cv2.imencode(".png", np.full((H, W), 60, np.uint8))[1].tobytes()
    (c / "frame_000002.png").write_bytes(good[: len(good) // 3])
    return track_main, [str(c)], [str(c), "none of the 2 frames", "empty file"]


@case
def every_frame_of_another_size(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    for k in range(3):
        _grey_png(c / f"frame_{k:06d}.png", shape=(376, 512))
    return track_main, [str(c)], [str(c), "size 512x376", "1024x752"]


@case
def every_frame_black(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    for k in range(3):
        _grey_png(c / f"frame_{k:06d}.png", 0)
    return track_main, [str(c)], [str(c), "every one of the 3 frames is damaged"]


@case
def duplicate_frame_numbers(tmp):
    c = _clip(tmp, _sidecar(), frames=2)
    shutil.copy(c / "frame_000100.png", c / "frame_0100.png")
    return track_main, [str(c)], [str(c), "duplicate frame number 100", "frame_0100.png"]


@case
def frame_number_out_of_range(tmp):
    c = _clip(tmp, _sidecar(), frames=2)
    shutil.copy(c / "frame_000100.png", c / "frame_99999999999999.png")
    return track_main, [str(c)], [str(c), "frame number 99999999999999 out of range"]


@case
def video_that_is_not_a_video(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    v = c / "drop16.avi"
    v.write_bytes(b"RIFF\x00\x00\x00\x00AVI " + np.random.default_rng(1).bytes(4000))
    return track_main, [str(v), "--model", "model3"], [str(v), "not a readable video file"]


@case
def empty_video_file(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    v = c / "drop16.mkv"
    v.write_bytes(b"")
    return track_main, [str(v), "--model", "model3"], [str(v), "not a readable video file"]


@case
def clip_is_a_text_file(tmp):
    c = _clip(tmp, _sidecar(), frames=0)
    f = c / "clip.txt"
    f.write_text("frames are elsewhere")
    return track_main, [str(f), "--model", "model3"], [str(f), "expected a clip folder"]


@case
def clip_not_found(tmp):
    return track_main, [str(tmp / "gone"), "--camera", CAM], [str(tmp / "gone"),
                                                              "clip not found"]


# sidecars (camera.toml)

@case
def sidecar_missing_field(tmp):
    c = _clip(tmp, _sidecar(profile=None))
    return track_main, [str(c)], [str(c / "camera.toml"), "profile: missing field"]


@case
def sidecar_mistyped_field(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.focal_length_mm": "254 mm"}))
    return track_main, [str(c)], [str(c / "camera.toml"), "intrinsics.focal_length_mm",
                                  "expected a number, got str '254 mm'"]


@case
def sidecar_misspelt_field(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.focal_lenght_mm": 254.0}))
    return track_main, [str(c)], [str(c / "camera.toml"), "intrinsics.focal_lenght_mm",
                                  "unknown field"]


@case
def sidecar_out_of_range(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.radial_k1": 5.0}))
    return track_main, [str(c)], [str(c / "camera.toml"), "intrinsics.radial_k1",
                                  "must be <= 1.0"]


@case
def sidecar_principal_point_off_the_frame(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.principal_point_px": [5000.0, 376.0]}))
    return track_main, [str(c)], [str(c / "camera.toml"), "principal_point_px",
                                  "outside the frame"]


@case
def sidecar_timing_box_off_the_frame(tmp):
    c = _clip(tmp, _sidecar(**{"marks.timing_lamp_box_px": [2, 40, 2000, 60]}))
    return track_main, [str(c)], [str(c / "camera.toml"), "timing_lamp_box_px",
                                  "inside the frame"]


@case
def sidecar_pulse_longer_than_period(tmp):
    c = _clip(tmp, _sidecar(**{"marks.timing_pulse_s": 0.2}))
    return track_main, [str(c)], [str(c / "camera.toml"), "marks.timing_pulse_s",
                                  "shorter than timing_period_s"]


@case
def sidecar_image_up_along_the_line_of_sight(tmp):
    c = _clip(tmp, _sidecar(**{"pose.image_up": [0.0, 0.0, 1.0]}))
    return track_main, [str(c)], [str(c / "camera.toml"), "pose.image_up", "parallel"]


@case
def sidecar_unknown_profile(tmp):
    c = _clip(tmp, _sidecar(profile="hubble"))
    return track_main, [str(c)], [str(c / "camera.toml"), "profile",
                                  "unknown camera profile 'hubble'"]


@case
def sidecar_profile_not_the_camera_given(tmp):
    c = _clip(tmp, _sidecar())
    return track_main, [str(c), "--camera", "milliken10"], [
        str(c / "camera.toml"), "sidecar says 'mitchel10'", "'milliken10'"]


@case
def sidecar_nan(tmp):
    c = _clip(tmp, _sidecar(**{"intrinsics.nominal_fps": math.nan}))
    return track_main, [str(c)], [str(c / "camera.toml"), "intrinsics.nominal_fps",
                                  "must be finite, got nan"]


@case
def sidecar_inf_in_an_array(tmp):
    c = _clip(tmp, _sidecar(**{"pose.position_ft": [0.0, math.inf, 472.0]}))
    return track_main, [str(c)], [str(c / "camera.toml"), "pose.position_ft", "finite"]


@case
def sidecar_position_beyond_any_building(tmp):
    c = _clip(tmp, _sidecar(**{"pose.position_ft": [1e308, 0.0, 472.0]}))
    return track_main, [str(c)], [str(c / "camera.toml"), "pose.position_ft", "within"]


@case
def sidecar_table_given_as_an_array_of_tables(tmp):
    c = _clip(tmp, b'profile = "mitchel10"\n[[pose]]\nposition_ft = [0.0, 1.5, 472.0]\n')
    return track_main, [str(c)], [str(c / "camera.toml"), "pose", "expected a table"]


@case
def sidecar_not_toml(tmp):
    c = _clip(tmp, b'profile = "mitchel10\n[intrinsics\n')
    return track_main, [str(c)], [str(c / "camera.toml"), "not valid TOML", "line 1"]


@case
def sidecar_not_utf8(tmp):
    c = _clip(tmp, b'profile = "mitchel10"\n# \xff\xfe scanner junk\n')
    return track_main, [str(c)], [str(c / "camera.toml"), "not UTF-8 text"]


@case
def sidecar_is_a_folder(tmp):
    c = _clip(tmp, None)
    (c / "camera.toml").mkdir()
    return track_main, [str(c)], [str(c / "camera.toml"), "is a directory"]


@case
def no_sidecar_and_no_camera(tmp):
    c = _clip(tmp, None)
    return track_main, [str(c)], [str(c), "no camera.toml", "--camera"]


# options

@case
def unknown_camera_option(tmp):
    c = _clip(tmp, _sidecar())
    return track_main, [str(c), "--camera", "hubble"], ["--camera", "invalid choice: 'hubble'"]


@case
def unknown_model_option(tmp):
    c = _clip(tmp, _sidecar())
    return track_main, [str(c), "--model", "apollo"], ["--model", "unknown model 'apollo'"]


@case
def workers_zero(tmp):
    c = _clip(tmp, _sidecar())
    return track_main, [str(c), "--workers", "0"], ["--workers", "must be >= 1"]


# manifests: annulus-track looks for the model in the manifest naming the clip

@case
def no_manifest_names_the_clip(tmp):
    c = _clip(tmp, _sidecar())
    (tmp / "drop" / "manifest.toml").unlink()
    return track_main, [str(c)], [str(c), "no drop manifest names this clip", "--model"]


@case
def manifest_beside_the_clip_with_unknown_model(tmp):
    c = _clip(tmp, _sidecar())
    m = tmp / "drop" / "manifest.toml"
    m.write_text(_edit(MANIFEST, 'model = "model3"', 'model = "model9"'))
    return track_main, [str(c)], [str(c), str(m), "drop.model", "unknown model 'model9'"]


# manifests: annulus-drop reads them first (these fail before any clip is tracked)

def _drop_with(tmp, text: str | bytes):
    _clip(tmp, _sidecar())
    m = tmp / "drop" / "manifest.toml"
    m.write_bytes(text if isinstance(text, bytes) else text.encode())
    return drop_main, [str(m), "--out", str(tmp / "res")], m


@case
def manifest_path_escapes_its_folder(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, '"clips/mitchel10"',
                                        '"clips/../../elsewhere"'))
    return fn, argv, [str(m), "clips.top", "escapes the manifest's folder"]


@case
def manifest_absolute_clip_path(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, "side = []", f'side = ["{tmp}"]'))
    return fn, argv, [str(m), "clips.side", "escapes the manifest's folder"]


@case
def manifest_unknown_model(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, '"model3"', '"modelX"'))
    return fn, argv, [str(m), "drop.model", "unknown model 'modelX'"]


@case
def manifest_nan(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, "= 1.3", "= nan"))
    return fn, argv, [str(m), "drop.nominal_roll_rps", "must be finite"]


@case
def manifest_inf(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, "= 466.0", "= inf"))
    return fn, argv, [str(m), "drop.release_height_ft", "must be finite"]


@case
def manifest_nul_in_a_clip_path(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, '"clips/mitchel10"', '"clips/\\u0000x"'))
    return fn, argv, [str(m), "clips.top", "NUL"]


@case
def manifest_clip_path_too_long(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, '"clips/mitchel10"', '"' + "x" * 5000 + '"'))
    return fn, argv, [str(m), "clips.top", "not a usable path"]


@case
def manifest_names_no_clips(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, '["clips/mitchel10"]', "[]"))
    return fn, argv, [str(m), "clips.top", "names no clips"]


@case
def manifest_clips_not_a_list(tmp):
    fn, argv, m = _drop_with(tmp, _edit(MANIFEST, '["clips/mitchel10"]', '"clips/mitchel10"'))
    return fn, argv, [str(m), "clips.top", "expected an array of strings"]


@case
def manifest_not_found(tmp):
    m = tmp / "nowhere.toml"
    return drop_main, [str(m), "--out", str(tmp / "res")], [str(m), "manifest not found"]


# the other commands

@case
def description_with_nan(tmp):
    p = tmp / "drop.toml"
    p.write_text(_edit(DESCRIPTION, "-0.10", "nan"))
    return synth_main, [str(p), "--out", str(tmp / "o"), "--quiet"], [
        str(p), "coefficients.Cdyn", "finite"]


@case
def sim_unknown_model(tmp):
    return sim_main, ["--model", "gemini", "--roll-rps", "1.3", "--cdyn", "-0.1"], [
        "unknown model 'gemini'"]


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_is_one_line_exit_2(name, tmp_path, capsys):
    fn, argv, needles = CASES[name](tmp_path)
    rc = fn(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    _one_line_error(err, PROGS[fn], *needles)


def test_corpus_size():
    assert len(CASES) >= 25


def test_missing_clips_in_a_manifest(tmp_path, capsys):
    """Every clip the manifest names is missing: exit 2, one line naming the manifest and
    the missing folder, before any work starts."""
    _clip(tmp_path, _sidecar())
    shutil.rmtree(tmp_path / "drop" / "clips")
    m = tmp_path / "drop" / "manifest.toml"
    rc = drop_main([str(m), "--out", str(tmp_path / "res")])
    err = capsys.readouterr().err
    assert rc == 2
    _one_line_error(err, "annulus-drop", str(m), "clips/mitchel10",
                    "none of the manifest's clip folders exists")
    assert not (tmp_path / "res").exists()


# ---------------------------------------------------------------- faults while writing

def _no_temp_left(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]


@pytest.fixture
def video_clip(tmp_path):
    """A tiny clip that tracks in well under a second: a video of three frames of grain
    (nothing to measure, but a complete table) beside a camera.toml."""
    c = _clip(tmp_path, _sidecar(), frames=0)
    v = c / "clip.mkv"
    w = cv2.VideoWriter(str(v), cv2.VideoWriter_fourcc(*"FFV1"), 100, (W, H), isColor=True)
    rng = np.random.default_rng(2)
    for _ in range(3):
        w.write(np.repeat(rng.integers(40, 90, (H, W, 1), dtype=np.uint8), 3, axis=2))
    w.release()
    return v


def _track_ok(clip: Path, out: Path, capsys) -> bytes:
    assert track_main([str(clip), "--model", "model3", "--out", str(out)]) == 0
    capsys.readouterr()
    return out.read_bytes()


@pytest.mark.parametrize("where,code", [("mkstemp", errno.EROFS), ("mkstemp", errno.EACCES),
                                        ("fsync", errno.ENOSPC), ("replace", errno.EXDEV),
                                        ("fsync", errno.EIO)])
def test_write_fault_is_one_line_and_keeps_the_old_output(video_clip, tmp_path, capsys,
                                                          monkeypatch, where, code):
    """A read-only folder (EROFS; EACCES as for a non-root user), a full disk (ENOSPC, seen at
    the latest when the data are flushed to disk), a failed rename or an I/O error: one line
    naming the output file and the OS's reason, exit 2, the earlier output untouched and no
    temporary file left."""
    res = tmp_path / "res"
    out = res / "track.csv"
    before = _track_ok(video_clip, out, capsys)

    def boom(*a, **k):
        raise OSError(code, os.strerror(code), str(res / ".track.csv.xyz.tmp"))

    target = {"mkstemp": (tempfile, "mkstemp"), "fsync": (os, "fsync"),
              "replace": (os, "replace")}[where]
    monkeypatch.setattr(*target, boom)
    rc = track_main([str(video_clip), "--model", "model3", "--out", str(out)])
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert rc == 2
    _one_line_error(err, "annulus-track", f"{out}: {os.strerror(code)}")
    assert out.read_bytes() == before
    _no_temp_left(res)


def test_out_is_a_folder(video_clip, tmp_path, capsys):
    out = tmp_path / "res"
    out.mkdir()
    assert track_main([str(video_clip), "--model", "model3", "--out", str(out)]) == 2
    _one_line_error(capsys.readouterr().err, "annulus-track", str(out), "Is a directory")


def test_out_under_a_file(video_clip, tmp_path, capsys):
    (tmp_path / "res").write_text("a file, not a folder")
    out = tmp_path / "res" / "track.csv"
    assert track_main([str(video_clip), "--model", "model3", "--out", str(out)]) == 2
    err = _one_line_error(capsys.readouterr().err, "annulus-track", str(out))
    assert "File exists" in err or "Not a directory" in err
    assert (tmp_path / "res").read_text() == "a file, not a folder"


@pytest.fixture
def devices_guarded(monkeypatch):
    """Make sure nothing is ever created in /dev or renamed over a device node, even if the
    code regressed to temp-file-and-rename for such targets (these tests run as root)."""
    real_mkstemp, real_replace = tempfile.mkstemp, os.replace

    def mkstemp(*a, **k):
        assert not str(k.get("dir", "")).startswith("/dev"), "temporary file in /dev"
        return real_mkstemp(*a, **k)

    def replace_(src, dst, *a, **k):
        assert not str(dst).startswith("/dev"), "rename over a device"
        return real_replace(src, dst, *a, **k)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    monkeypatch.setattr(os, "replace", replace_)


def _is_char_device(p: str) -> bool:
    return os.path.exists(p) and stat.S_ISCHR(os.stat(p).st_mode)


@pytest.mark.skipif(not _is_char_device("/dev/full"), reason="no /dev/full")
def test_writing_to_dev_full(video_clip, capsys, devices_guarded):
    """A real full device: /dev/full takes no byte (ENOSPC). It is written directly, not
    replaced."""
    rc = track_main([str(video_clip), "--model", "model3", "--out", "/dev/full"])
    assert rc == 2
    _one_line_error(capsys.readouterr().err, "annulus-track",
                    "/dev/full: No space left on device")
    assert _is_char_device("/dev/full")


@pytest.mark.skipif(not _is_char_device("/dev/null"), reason="no /dev/null")
def test_writing_to_dev_null(video_clip, capsys, devices_guarded):
    assert track_main([str(video_clip), "--model", "model3", "--out", "/dev/null"]) == 0
    assert _is_char_device("/dev/null")


def test_fifo_target_is_written_not_replaced(tmp_path):
    """An output that is a FIFO (a pipe to another program) gets the data; it is not swapped
    for a regular file."""
    import threading

    from annulus.footage.atomic import write_text

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    t = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    t.start()
    write_text(fifo, "a,b\n1,2\n")
    t.join(5)
    assert got == [b"a,b\n1,2\n"] and stat.S_ISFIFO(os.stat(fifo).st_mode)


# ---------------------------------------------------------------- partly good clips
# A few rendered frames: part of the release segment (three timing pulses, the release lamp
# going dark) and a short stretch of the data segment, as annulus-synth writes them.

def _render(out: Path, window, light: bool = True) -> Path:
    from annulus.synth.drop import plan_drop, render_drop
    from annulus.synth.render import CameraRenderer
    from synthkit import description

    plan = plan_drop(description(defects="none", bit_depth=8), [CAM], window)
    cp = plan.cameras[0]
    t = cp.t_mid(cp.release_frames)
    rel = cp.release_frames[(t >= -0.12) & (t <= 0.12)]
    data = [k for k in cp.frames if k > cp.release_frames[-1]]
    cp = replace(cp, frames=np.concatenate([rel, data]).astype(int))
    with pytest.MonkeyPatch.context() as mp:
        if not light:
            picture = CameraRenderer.picture
            mp.setattr(CameraRenderer, "picture",
                       lambda self, exp, light=True, lamp=True: picture(self, exp, False, lamp))
        render_drop(replace(plan, cameras=(cp,)), out, workers=1, progress=False)
    return out


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    base = tmp_path_factory.mktemp("rendered")
    drops = {"good": _render(base / "good", (4.0, 4.05)),
             "hidden": _render(base / "hidden", (1.0, 1.04)),  # before the model is in view
             "dark": _render(base / "dark", (4.0, 4.05), light=False)}
    tables = {}
    for name, d in drops.items():
        out = base / f"{name}.csv"
        assert track_main([str(d / "clips" / CAM), "--out", str(out)]) == 0
        tables[name] = out.read_bytes()
    return drops, tables


def _table(data: bytes) -> pd.DataFrame:
    return pd.read_csv(pd.io.common.BytesIO(data)).set_index("frame")


def _copy(rendered, tmp: Path, name: str = "good") -> Path:
    shutil.copytree(rendered[0][name], tmp / "drop")
    return tmp / "drop" / "clips" / CAM


def _run_clip(clip: Path, tmp: Path, capsys) -> tuple[bytes, str]:
    out = tmp / "t.csv"
    rc = track_main([str(clip), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "Traceback" not in err
    return out.read_bytes(), err


def _frames(clip: Path) -> list[Path]:
    return sorted(clip.glob("frame_*.png"))


@pytest.mark.slow
def test_baseline(rendered):
    """The rendered clips track as expected: the release segment and measured data frames;
    the hidden model's clip has only no_model data frames; the dark one only no_light."""
    good = _table(rendered[1]["good"])
    assert (good.status == "release_segment").sum() >= 20
    assert (good.status == "ok").sum() >= 5
    data = {k: _table(v).status[lambda s: s != "release_segment"]
            for k, v in rendered[1].items()}
    assert set(data["hidden"]) == {"no_model"}
    assert set(data["dark"]) == {"no_light"}


@pytest.mark.slow
def test_truncated_and_empty_frames_among_good_ones(rendered, tmp_path, capsys):
    clip = _copy(rendered, tmp_path)
    fr = _frames(clip)
    trunc, empty = fr[-2], fr[5]
    trunc.write_bytes(trunc.read_bytes()[:3000])
    empty.write_bytes(b"")
    got, _ = _run_clip(clip, tmp_path, capsys)
    t, base = _table(got), _table(rendered[1]["good"])
    bad = [int(f.stem[6:]) for f in (trunc, empty)]
    assert list(t.loc[bad, "status"]) == ["damaged", "damaged"]
    assert list(t.loc[bad, "problem"]) == ["unreadable or truncated image", "empty file"]
    rest = t.index.difference(bad)
    assert (t.loc[rest, "status"] == base.loc[rest, "status"]).all()
    assert (t.status == "ok").sum() == (base.status == "ok").sum() - 1


@pytest.mark.slow
@pytest.mark.parametrize("first", [False, True])
def test_frames_of_mixed_size(rendered, tmp_path, capsys, first):
    """Frames of another size than the camera's 1024x752 scans are damaged, also when the
    odd one is the clip's first frame (the camera, not the first file, fixes the size)."""
    clip = _copy(rendered, tmp_path)
    fr = _frames(clip)
    odd = [fr[0]] if first else [fr[3], fr[-3]]
    for f in odd:
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(f), cv2.resize(img, (W // 2, H // 2)))
    got, _ = _run_clip(clip, tmp_path, capsys)
    t, base = _table(got), _table(rendered[1]["good"])
    nums = [int(f.stem[6:]) for f in odd]
    assert (t.loc[nums, "status"] == "damaged").all()
    assert t.loc[nums, "problem"].str.contains("size 512x376 differs").all()
    assert (t.status == "ok").sum() == (base.status == "ok").sum() - (not first)


@pytest.mark.slow
def test_mixed_bit_depth_and_colour(rendered, tmp_path, capsys):
    """8- and 16-bit frames (and an RGB one) in one clip are all scans: each is read in 8-bit
    units, so the clip measures as the all-8-bit one does."""
    clip = _copy(rendered, tmp_path)
    fr = _frames(clip)
    for f in fr[::2]:
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        f.unlink()
        cv2.imwrite(str(f.with_suffix(".tif")), img.astype(np.uint16) * 257)
    img = cv2.imread(str(fr[-1]), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(fr[-1]), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    got, _ = _run_clip(clip, tmp_path, capsys)
    t, base = _table(got), _table(rendered[1]["good"])
    assert (t.status == base.status).all()
    ok = base.status == "ok"
    assert np.allclose(t.alpha_t_deg[ok], base.alpha_t_deg[ok], atol=1e-3)
    assert np.allclose(t.t_s, base.t_s, atol=1e-6)


@pytest.mark.slow
def test_unusable_entries_among_frames(rendered, tmp_path, capsys):
    """A float TIFF, a folder and a dangling link named like frames are damaged rows; files
    that are not frames (notes, thumbnails, JPEG previews, sub-folders) are ignored."""
    clip = _copy(rendered, tmp_path)
    cv2.imwrite(str(clip / "frame_001400.tif"), np.full((H, W), 0.5, np.float32))
    (clip / "frame_001401.png").mkdir()
    (clip / "frame_001402.png").symlink_to(clip / "frame_gone.png")
    (clip / "notes.txt").write_text("scanned 1969-06-12")
    (clip / ".DS_Store").write_bytes(b"\x00\x01")
    cv2.imwrite(str(clip / "frame_000897.jpg"), np.zeros((8, 8), np.uint8))
    (clip / "previews").mkdir()
    got, _ = _run_clip(clip, tmp_path, capsys)
    t, base = _table(got), _table(rendered[1]["good"])
    extra = t.loc[[1400, 1401, 1402]]
    assert (extra.status == "damaged").all()
    assert extra.problem.tolist() == ["unsupported pixel type float32 (expected 8- or 16-bit)",
                                      "not a regular file", "not a regular file"]
    assert (t.drop(index=[1400, 1401, 1402]).status == base.status).all()


@pytest.mark.slow
def test_names_out_of_order_are_read_in_film_order(rendered, tmp_path, capsys):
    """Zero padding that differs from file to file (so that name order is not number order)
    and shuffled modification times change nothing: the frames are read by film number and
    the table is byte for byte the one of the tidy clip."""
    clip = _copy(rendered, tmp_path)
    fr = _frames(clip)
    rng = np.random.default_rng(4)
    for i, f in enumerate(fr):
        k = int(f.stem[6:])
        new = f.with_name(f"frame_{k:0{[1, 5, 9, 6][i % 4]}d}.png")
        f.rename(new)
        t = 1e9 + rng.uniform(0, 1e6)
        os.utime(new, (t, t))
    names = sorted(p.name for p in clip.glob("frame_*"))
    assert [int(n[6:-4]) for n in names] != sorted(int(n[6:-4]) for n in names)
    got, _ = _run_clip(clip, tmp_path, capsys)
    assert got == rendered[1]["good"]


@pytest.mark.slow
def test_model_never_in_view(rendered, tmp_path, capsys):
    """Not an error: the clip is readable, its clock and release are found, and every data
    frame says no_model; stderr notes that the model was measured nowhere."""
    got, err = _run_clip(_copy(rendered, tmp_path, "hidden"), tmp_path, capsys)
    t = _table(got)
    assert set(t.status) == {"release_segment", "no_model"}
    assert t.alpha_t_deg.isna().all()
    assert np.isfinite(t.t_s).all()
    assert "the model was not measured in any frame" in err


@pytest.mark.slow
def test_light_never_visible(rendered, tmp_path, capsys):
    """Not an error: the base is measured in every data frame (its ellipse is in the table),
    the status says no_light, and there is no note that nothing was measured."""
    got, err = _run_clip(_copy(rendered, tmp_path, "dark"), tmp_path, capsys)
    t = _table(got)
    data = t[t.status != "release_segment"]
    assert set(data.status) == {"no_light"}
    assert np.isfinite(data.cx_px).all() and np.isfinite(data.a_px).all()
    assert data.light_x_px.isna().all()
    assert "not measured in any frame" not in err


# ---------------------------------------------------------------- killed midway

def _track_cmd(clip: Path, out: Path, slow_write: bool = False,
               midway: Path | None = None) -> list[str]:
    """annulus-track as its own process (python -c, so that this checkout's package runs).
    slow_write: the output's data are written to the temporary file and then the process
    sleeps before the rename, so that a kill lands while the output is being written.
    midway: a file created once the fifth frame is being measured (then sleeps a little per
    frame), so that a kill lands in the middle of reading the clip."""
    code = "import sys; from annulus.cli.track import main; sys.exit(main(sys.argv[1:]))"
    if slow_write:
        code = ("import os, time; _f = os.fsync\n"
                "def fsync(fd):\n    _f(fd); time.sleep(60)\n"
                "os.fsync = fsync\n" + code)
    if midway is not None:
        code = ("import time, annulus.track.run as r; _m = r._measure; n = [0]\n"
                "def m(*a):\n    n[0] += 1\n"
                f"    if n[0] == 5: open({str(midway)!r}, 'w').close()\n"
                "    time.sleep(0.2 if n[0] >= 5 else 0)\n    return _m(*a)\n"
                "r._measure = m\n" + code)
    return [sys.executable, "-c", code, str(clip), "--out", str(out)]


def _env() -> dict:
    src = str(Path(annulus.__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": os.pathsep.join(
        [src, *filter(None, [os.environ.get("PYTHONPATH")])])}


def _kill_when(cmd: list[str], ready, timeout: float = 60.0) -> None:
    p = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    try:
        while not ready():
            assert p.poll() is None, p.stderr.read().decode()
            assert time.monotonic() - t0 < timeout, "never got to the point of the kill"
            time.sleep(0.01)
        p.send_signal(signal.SIGKILL)
        assert p.wait(10) == -signal.SIGKILL
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stderr.close()


@pytest.mark.slow
def test_killed_midway_leaves_the_old_output_whole(rendered, tmp_path, capsys):
    """SIGKILL while the table is being written (its data in the temporary file, not yet
    renamed) and again early in a run: the output of an earlier complete run with the same
    --out is untouched; with no earlier output there is none (never a half-written file).
    The re-run's output is byte for byte the uninterrupted run's."""
    clip = _copy(rendered, tmp_path)
    res = tmp_path / "res"
    out = res / "track.csv"
    ref = rendered[1]["good"]  # an uninterrupted run of the same clip
    # the earlier complete run with the same --out, of another clip (so that its table
    # cannot be mistaken for the killed run's)
    earlier = rendered[1]["hidden"]
    assert earlier != ref
    assert track_main([str(rendered[0]["hidden"] / "clips" / CAM), "--out", str(out)]) == 0
    capsys.readouterr()
    assert out.read_bytes() == earlier

    def writing():
        """Data on their way: in a temporary file, or (were the write not atomic) in the
        output itself."""
        if any(f.name.startswith(".track.csv.") and f.stat().st_size > 0
               for f in res.iterdir()):
            return True
        return out.exists() and out.read_bytes() != earlier if seen_earlier[0] else \
            out.exists()

    seen_earlier = [True]

    # killed while writing, over the earlier output
    _kill_when(_track_cmd(clip, out, slow_write=True), writing)
    assert out.read_bytes() == earlier
    # killed in the middle of reading the clip's frames
    mid = tmp_path / "midway"
    _kill_when(_track_cmd(clip, out, midway=mid), mid.exists)
    assert out.read_bytes() == earlier
    # killed while writing, no earlier output: no output file at all
    out.unlink()
    seen_earlier[0] = False
    _kill_when(_track_cmd(clip, out, slow_write=True), writing)
    assert not out.exists()
    # what a kill leaves is only hidden temporary files, never anything under the output's name
    assert all(f.name.startswith(".track.csv.") and f.name.endswith(".tmp")
               for f in res.iterdir())
    # the re-run, in its own process as the killed ones: whole, and the same bytes
    p = subprocess.run(_track_cmd(clip, out), env=_env(), capture_output=True, timeout=300,
                       check=False)
    assert p.returncode == 0, p.stderr.decode()
    assert out.read_bytes() == ref


# ---------------------------------------------------------------- no pickle or eval

def test_no_pickle_or_eval_on_input_paths():
    """Inputs are TOML (tomllib), images and video (OpenCV) and CSV; nothing in the package
    unpickles, unmarshals or evaluates what it reads (names in code, not in docstrings)."""
    import io
    import tokenize

    banned = {"pickle", "cPickle", "_pickle", "dill", "marshal", "shelve", "eval", "exec",
              "allow_pickle", "__import__", "literal_eval"}
    loaders = {("np", "load"), ("numpy", "load"), ("joblib", "load"), ("yaml", "load"),
               ("yaml", "unsafe_load"), ("torch", "load"), ("pd", "read_pickle")}
    src = Path(annulus.__file__).resolve().parent
    hits = []
    for f in sorted(src.rglob("*.py")):
        toks = [t for t in tokenize.generate_tokens(io.StringIO(f.read_text()).readline)
                if t.type in (tokenize.NAME, tokenize.OP)]
        for i, t in enumerate(toks):
            if t.type != tokenize.NAME:
                continue
            pair = (toks[i - 2].string, t.string) if i >= 2 and toks[i - 1].string == "." \
                else None
            if t.string in banned or pair in loaders:
                hits.append(f"{f.relative_to(src)}:{t.start[0]}: {t.line.strip()}")
    assert not hits, hits


def test_helpers_do_not_hide_a_case():
    """_sidecar's edits and _edit's replacements really change what they are given."""
    assert "profile" not in _sidecar(profile=None)
    assert _sidecar(**{"intrinsics.radial_k1": 5.0})["intrinsics"]["radial_k1"] == 5.0
    with pytest.raises(AssertionError):
        _edit(MANIFEST, "not there", "x")
    assert copy.deepcopy(_sidecar()) == sidecar_dict(camera_profile(CAM))
