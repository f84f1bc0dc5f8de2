"""Tracking throughput against decode-only throughput on the same clip, measured side by side.

    python benchmarks/track_speed.py [--clip DIR] [--workers 2]

Without --clip it renders a 2-s window of mitchel10 from the demo drop to /tmp first.
Decode only is the frame source's own loop (PNG decode to the grey float array every reader
gets); the bare cv2.imread rate is printed beside it. The reader pool is started (and its
start timed) before tracking is timed: annulus-drop starts it once for all its clips.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from annulus.footage.frames import FrameSource
from annulus.footage.sidecar import read_sidecar
from annulus.pipeline.executor import local_pool
from annulus.track.run import analyse_clip, read_clip
from annulus.world import model

ROOT = Path(__file__).resolve().parents[1]


def _render(out: Path) -> Path:
    from annulus.synth.description import load_description
    from annulus.synth.drop import plan_drop, render_drop

    clip = out / "clips" / "mitchel10"
    if not (out / "manifest.toml").exists():
        desc = load_description(ROOT / "pipelines" / "drop16.toml")
        render_drop(plan_drop(desc, ["mitchel10"], (3.0, 5.0)), out, workers=2, progress=False)
    return clip


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--clip")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    clip = Path(a.clip) if a.clip else _render(Path("/tmp/annulus-speed"))
    spec = read_sidecar(clip)
    n = len(FrameSource(clip))
    t0 = time.perf_counter()
    for _ in FrameSource(clip):
        pass
    decode = n / (time.perf_counter() - t0)
    import cv2

    t0 = time.perf_counter()
    for f in FrameSource(clip).files:
        cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
    imread = n / (time.perf_counter() - t0)
    rates, starts = {}, {}
    for w in sorted({1, a.workers}):
        if w > 1:
            t0 = time.perf_counter()
            list(local_pool(w).map(abs, range(w)))
            starts[w] = time.perf_counter() - t0
        t0 = time.perf_counter()
        raw, _ = read_clip(clip, spec, workers=w, progress=False,
                           executor=local_pool(w) if w > 1 else None)
        analyse_clip(raw, spec, model("model3"))
        rates[w] = n / (time.perf_counter() - t0)
    print(f"clip {clip} ({n} frames)")
    print(f"decode only, 1 process:  {decode:7.1f} frames/s   (bare cv2.imread {imread:.1f})")
    for w, r in rates.items():
        print(f"tracking, {w} worker(s):   {r:7.1f} frames/s   ratio to decode {r / decode:.2f}"
              + (f"   (pool start {starts[w]:.1f} s, not timed)" if w in starts else ""))


if __name__ == "__main__":
    main()
