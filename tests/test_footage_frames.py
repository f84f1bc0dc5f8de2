"""Frame sources: numbered PNG and TIFF sequences (8- and 16-bit) with gaps, video files,
and frames that cannot be read."""

import cv2
import numpy as np
import pytest

from annulus.errors import InputError
from annulus.footage.frames import FrameSource


def _img(v, dtype=np.uint8, shape=(48, 64)):
    return np.full(shape, v, dtype)


def test_png_and_tiff_sequences_with_gaps(tmp_path):
    cv2.imwrite(str(tmp_path / "frame_000007.png"), _img(10))
    cv2.imwrite(str(tmp_path / "frame_000008.tif"), _img(2570, np.uint16))
    cv2.imwrite(str(tmp_path / "frame_000120.tiff"), _img(99))
    (tmp_path / "notes.txt").write_text("not a frame")
    src = FrameSource(tmp_path)
    assert src.numbers == [7, 8, 120]
    frames = list(src)
    assert [f.number for f in frames] == [7, 8, 120]
    assert frames[0].image.dtype == np.float32 and frames[0].image.mean() == 10
    assert frames[1].image.mean() == pytest.approx(10.0) and frames[1].problem == "16-bit"


def test_bad_frames_are_values_not_errors(tmp_path):
    cv2.imwrite(str(tmp_path / "frame_000001.png"), _img(50))
    (tmp_path / "frame_000002.png").write_bytes(b"")
    good = cv2.imencode(".png", _img(50))[1].tobytes()
    (tmp_path / "frame_000003.png").write_bytes(good[: len(good) // 2])
    cv2.imwrite(str(tmp_path / "frame_000004.png"), _img(50, shape=(40, 64)))
    cv2.imwrite(str(tmp_path / "frame_000005.png"), _img(60))
    frames = list(FrameSource(tmp_path))
    assert [f.image is None for f in frames] == [False, True, True, True, False]
    assert frames[1].problem == "empty file"
    assert "differs" in frames[3].problem


def test_every_frame_decoded_once_in_order(tmp_path, monkeypatch):
    for k in (5, 3, 9, 4):
        cv2.imwrite(str(tmp_path / f"frame_{k:06d}.png"), _img(k))
    from annulus.footage import safe_io

    calls = []
    real = safe_io.read_input  # every frame file is read through it, then decoded from bytes
    monkeypatch.setattr(safe_io, "read_input", lambda p, *a: calls.append(str(p)) or real(p, *a))
    assert [f.image.mean() for f in FrameSource(tmp_path)] == [3, 4, 5, 9]
    assert len(calls) == len(set(calls)) == 4


@pytest.mark.parametrize("fourcc,ext", [("FFV1", "mkv"), ("MJPG", "avi")])
def test_video_numbered_from_zero(tmp_path, fourcc, ext):
    p = tmp_path / f"clip.{ext}"
    w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*fourcc), 100, (64, 48), isColor=True)
    for i in range(6):
        w.write(cv2.cvtColor(_img(30 * i + 20), cv2.COLOR_GRAY2BGR))
    w.release()
    frames = list(FrameSource(p))
    assert [f.number for f in frames] == list(range(6))
    assert [f.image.mean() for f in frames] == pytest.approx([30 * i + 20 for i in range(6)],
                                                              abs=3)


@pytest.mark.parametrize("setup,msg", [
    (lambda d: None, "no frames"),
    (lambda d: (d / "a.txt").write_text("x"), "no frames"),
    (lambda d: (cv2.imwrite(str(d / "frame_000001.png"), _img(1)),
                cv2.imwrite(str(d / "frame_1.png"), _img(1))), "duplicate frame number 1"),
])
def test_bad_folders(tmp_path, setup, msg):
    setup(tmp_path)
    with pytest.raises(InputError, match=msg):
        FrameSource(tmp_path)


def test_not_a_video(tmp_path):
    p = tmp_path / "clip.avi"
    p.write_bytes(b"RIFF nonsense")
    with pytest.raises(InputError, match="not a readable video"):
        FrameSource(p)


def _video(path, n, fourcc="MJPG"):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 100, (64, 48), isColor=True)
    for i in range(n):
        w.write(cv2.cvtColor(_img(10 * i + 5), cv2.COLOR_GRAY2BGR))
    w.release()


@pytest.mark.parametrize("fourcc,ext", [("MJPG", "avi"), ("mp4v", "mp4")])
def test_video_runs_seek_to_their_first_frame(tmp_path, fourcc, ext):
    p = tmp_path / f"clip.{ext}"
    _video(p, 20, fourcc)
    whole = [f.image for f in FrameSource(p)]
    part = list(FrameSource(p).iter_video(7, 12))
    assert [f.number for f in part] == list(range(7, 12))
    for f in part:
        np.testing.assert_array_equal(f.image, whole[f.number])
    assert [f.number for f in FrameSource(p).iter_video(15)] == list(range(15, 20))
    assert [f.number for f in FrameSource(p).iter_numbers({3, 4, 9})] == [3, 4, 9]


def test_folder_holding_one_video(tmp_path):
    _video(tmp_path / "scan.avi", 5)
    (tmp_path / "camera.toml").write_text("profile = 'mitchel10'\n")
    src = FrameSource(tmp_path)
    assert src.video and src.path.name == "scan.avi"
    assert [f.number for f in src] == list(range(5))
    assert FrameSource.is_video_clip(tmp_path) and FrameSource.is_video_clip(src.path)
    _video(tmp_path / "other.mp4", 3, "mp4v")
    with pytest.raises(InputError, match="several video files"):
        FrameSource(tmp_path)


def test_frames_beside_a_video_are_the_clip(tmp_path):
    _video(tmp_path / "scan.avi", 5)
    cv2.imwrite(str(tmp_path / "frame_000007.png"), _img(1))
    src = FrameSource(tmp_path)
    assert not src.video and src.numbers == [7]
    assert not FrameSource.is_video_clip(tmp_path)


def test_prefetched_frames_same_order_errors_raised_reader_stopped(tmp_path):
    import sys
    import threading

    from annulus.footage.frames import prefetched

    for k in range(1, 9):
        cv2.imwrite(str(tmp_path / f"frame_{k:06d}.png"), _img(10 * k))
    (tmp_path / "frame_000004.png").write_bytes(b"")
    src = FrameSource(tmp_path)
    switch = sys.getswitchinterval()
    got = [(f.number, None if f.image is None else float(f.image.mean()))
           for f in prefetched(iter(src), depth=2)]
    assert got == [(k, None if k == 4 else 10.0 * k) for k in range(1, 9)]
    assert sys.getswitchinterval() == switch   # restored

    def failing():
        yield from src
        raise OSError("disk gone")

    with pytest.raises(OSError, match="disk gone"):
        list(prefetched(failing(), depth=2))
    gen = prefetched(iter(src), depth=1)
    assert next(gen).number == 1
    gen.close()   # the reader ends with it, not left decoding
    assert not any(t.name == "frame-reader" for t in threading.enumerate())


def test_prefetched_work_runs_in_the_reader_and_pairs_each_frame(tmp_path):
    import threading

    from annulus.footage.frames import prefetched

    for k in range(1, 7):
        cv2.imwrite(str(tmp_path / f"frame_{k:06d}.png"), _img(10 * k))
    threads = cv2.getNumThreads()
    where = set()

    def work(fr, spare):
        where.add(threading.current_thread().name)
        assert isinstance(spare, bool)
        return 2 * fr.number

    got = [(f.number, x) for f, x in prefetched(iter(FrameSource(tmp_path)), 2, work)]
    assert got == [(k, 2 * k) for k in range(1, 7)]
    assert where == {"frame-reader"}
    assert cv2.getNumThreads() == threads   # OpenCV's own pool back as it was
