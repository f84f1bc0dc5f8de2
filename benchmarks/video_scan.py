"""A rendered clip tracked from its PNG frames and from video files made of them (issue 16):
MJPEG-AVI (OpenCV's own writer at quality 100, and FFmpeg's, the default backend, at its
default quality) and MP4: mp4v (grey; its quality cannot be set through OpenCV) and VP9
(`vp09`, OpenCV's VIDEOWRITER_PROP_CRF at 4 and 16; the opencv-python wheel has no H.264
encoder), each as one reel (release + data segment) and as the data segment alone.

    python benchmarks/video_scan.py [--out DIR] [--camera mitchel10] [--window 4.0:4.6]
                                    [--defects random] [--seed 5] [--writers mp4v,vp09-crf4]

Prints, per file: data frames measured (status ok) of the data frames in it, alpha_t RMS
against the renderer's truth (t >= 2 s, ok frames) and its ratio to the PNG clip's, the
largest time error, and the note on t = 0.
"""

from __future__ import annotations

import argparse
import shutil
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from annulus.footage.sidecar import read_sidecar
from annulus.synth.truth import track_errors
from annulus.track.run import track_clip

ROOT = Path(__file__).resolve().parents[1]
WRITERS = {  # name: fourcc, extension, backend, parameters, written as colour
    "mjpg-q100": ("MJPG", "avi", cv2.CAP_OPENCV_MJPEG, [cv2.VIDEOWRITER_PROP_QUALITY, 100], True),
    "mjpg-ffmpeg": ("MJPG", "avi", cv2.CAP_FFMPEG, [], True),  # cv2.VideoWriter's default
    "mp4v": ("mp4v", "mp4", cv2.CAP_FFMPEG, [cv2.VIDEOWRITER_PROP_IS_COLOR, 0], False),
    # VP9 in MP4, the wheel's only modern inter-frame encoder (no H.264 in it), by its CRF
    "vp09-crf4": ("vp09", "mp4", cv2.CAP_FFMPEG,
                  [cv2.VIDEOWRITER_PROP_IS_COLOR, 0, cv2.VIDEOWRITER_PROP_CRF, 4], False),
    "vp09-crf16": ("vp09", "mp4", cv2.CAP_FFMPEG,
                   [cv2.VIDEOWRITER_PROP_IS_COLOR, 0, cv2.VIDEOWRITER_PROP_CRF, 16], False),
}


def write_video(files, path: Path, writer: str) -> None:
    fourcc, _, api, params, colour = WRITERS[writer]
    w = cv2.VideoWriter(str(path), api, cv2.VideoWriter_fourcc(*fourcc), 100.0, (1024, 752),
                        params)
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None:
            img = np.zeros((752, 1024), np.uint8)
        if img.dtype == np.uint16:
            img = np.clip(np.round(img / 257.0), 0, 255).astype(np.uint8)
        w.write(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if colour else img)
    w.release()


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--out", default="/tmp/annulus_video_scan")
    p.add_argument("--camera", default="mitchel10")
    p.add_argument("--window", default="4.0:4.6")
    p.add_argument("--defects", default="random")
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--writers", default=",".join(WRITERS), help="comma-separated, of: "
                   + ", ".join(WRITERS))
    a = p.parse_args()
    from annulus.synth.description import load_description
    from annulus.synth.drop import plan_drop, render_drop

    out = Path(a.out)
    d = load_description(ROOT / "pipelines" / "drop16.toml")
    d = replace(d, effect="none", effect_params=(), seed=a.seed).with_film(defects=a.defects)
    if not (out / "manifest.toml").exists():
        w0, w1 = map(float, a.window.split(":"))
        render_drop(plan_drop(d, [a.camera], (w0, w1)), out, workers=2, progress=False)
    folder = out / "clips" / a.camera
    truth = pd.read_csv(out / "truth" / f"{a.camera}.csv", keep_default_na=False)
    png, _ = track_clip(folder, read_sidecar(folder), d.model, workers=1, progress=False)
    base = track_errors(png.table, truth)["alpha_rms_deg"]
    print(f"PNG clip: alpha_t RMS {base:.4f} deg")
    files = {int(f.stem.split("_")[1]): f for f in folder.glob("frame_*.png")}
    first_data = truth.frame[truth.segment == "data"].min()
    for writer in a.writers.split(","):
        for part in ("reel", "data"):
            nums = np.array(sorted(k for k in files if part == "reel" or k >= first_data))
            vdir = out / "videos" / f"{writer}_{part}"
            vdir.mkdir(parents=True, exist_ok=True)
            shutil.copy(folder / "camera.toml", vdir)
            path = vdir / f"scan.{WRITERS[writer][1]}"
            write_video([files[k] for k in nums], path, writer)
            res, _ = track_clip(path, read_sidecar(vdir), d.model, workers=1, progress=False)
            t = res.table.assign(frame=nums[res.table.frame.to_numpy()])
            m = t.merge(truth, on="frame", suffixes=("", "_true"))
            data = (m.segment == "data").to_numpy()
            c = track_errors(t, truth)
            note = next((n for n in res.notes if "not on the film" in n), "")
            print(f"{writer:13s} {part:5s} {path.stat().st_size / len(nums) / 1e3:6.1f} kB/frame"
                  f"  data ok {(m.status[data] == 'ok').sum()}/{data.sum()}"
                  f"  alpha_t RMS {c['alpha_rms_deg']:.4f} deg ({c['alpha_rms_deg'] / base:.2f}x)"
                  f"  time max err {c['time_max_err_ms']:.3f} ms  | {note[:70]}")


if __name__ == "__main__":
    main()
