"""Tracking throughput against decode-only throughput on the same clip, measured side by side.

    python benchmarks/track_speed.py [--clip DIR] [--workers 2] [--runs 3] [--stages]

Without --clip it renders a 2-s window of mitchel10 from the demo drop to /tmp first.
Decode only is the frame source's own loop (PNG decode to the grey float array every reader
gets); the bare cv2.imread rate is printed beside it. Decode and tracking (one process, then
the pool) alternate `--runs` times and the ratio of each pair is printed with their median:
on a loaded machine only paired ratios hold. The reader pool is started (and its start
timed) before tracking is timed: annulus-drop starts it once for all its clips.

--stages adds one more one-process tracking run with every reader stage timed (exclusive
wall seconds a frame: decode, locate, edge fits, light, fiducial, lamps, weave, the side
silhouette, the rest),
with the reader thread off so that the stages add up; the timers' own cost makes that run a
little slower than the plain ones. CPU seconds (all threads) of decode and tracking are
printed beside the wall-clock ratios: on a loaded machine they move less.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import statistics
import time
from pathlib import Path

from patching import patched  # benchmarks/, beside this script

from annulus.footage.frames import FrameSource
from annulus.footage.sidecar import read_sidecar
from annulus.pipeline.executor import local_pool
from annulus.track.run import analyse_clip, read_clip
from annulus.world import model

ROOT = Path(__file__).resolve().parents[1]

# stage: (module, function names looked up there at call time)
STAGES = {
    "decode": ("annulus.footage.frames", ("decode_image", "_to_grey")),
    "locate": ("annulus.track.top.frame", ("reduce_picture", "has_new_bright", "locate",
                                       "_damaged")),
    "edge fits": ("annulus.track.top.frame", ("fit_edge",)),
    "light": ("annulus.track.top.frame", ("measure_light", "_light_exclusion", "_without_light")),
    "fiducial": ("annulus.track.top.frame", ("coarse_param", "measure_fiducial")),
    "lamps": ("annulus.track.marks", ("box_level", "lamp_level")),
    "weave": ("annulus.track.top.measure", ("register", "background_roi")),
    "silhouette": ("annulus.track.side.measure", ("measure_silhouette",)),
    "clip geometry": ("annulus.track.run", ("analyse_clip",)),
}
# a stage's functions looked up in a second module too (the side reader's weave)
ALSO = [("weave", "annulus.track.side.measure", ("register",))]


def _render(out: Path) -> Path:
    from annulus.synth.description import load_description
    from annulus.synth.drop import plan_drop, render_drop

    clip = out / "clips" / "mitchel10"
    if not (out / "manifest.toml").exists():
        desc = load_description(ROOT / "pipelines" / "drop16.toml")
        render_drop(plan_drop(desc, ["mitchel10"], (3.0, 5.0)), out, workers=2, progress=False)
    return clip


@contextlib.contextmanager
def stage_clock():
    """Exclusive wall seconds spent in each of STAGES' functions while inside (a stage's
    time leaves out the stages it calls)."""
    seen = {k: 0.0 for k in STAGES}
    stack = []   # [label, start, seconds in timed callees]

    def timed(f, label):
        def g(*a, **kw):
            stack.append([label, time.perf_counter(), 0.0])
            try:
                return f(*a, **kw)
            finally:
                lab, t0, inner = stack.pop()
                dt = time.perf_counter() - t0
                seen[lab] += dt - inner
                if stack:
                    stack[-1][2] += dt
        return g

    with patched([(k, mod, None, names) for k, (mod, names) in STAGES.items()]
                 + [(k, mod, None, names) for k, mod, names in ALSO], timed):
        yield seen


def _decode(clip: Path) -> tuple[float, float]:
    """(wall, CPU) seconds to decode the clip in this process."""
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in FrameSource(clip):
        pass
    return time.perf_counter() - t0, time.process_time() - c0


def _track(clip: Path, spec, workers: int) -> tuple[float, float]:
    """(wall, CPU) seconds to track the clip; CPU is this process's (all its threads)."""
    t0, c0 = time.perf_counter(), time.process_time()
    raw, _ = read_clip(clip, spec, workers=workers, progress=False,
                       executor=local_pool(workers) if workers > 1 else None)
    run = importlib.import_module("annulus.track.run")
    run.analyse_clip(raw, spec, model("model3"))
    return time.perf_counter() - t0, time.process_time() - c0


def _in_turn(frames, depth=3, work=None):
    """`prefetched` without its thread (and so with no time to spare for `work`)."""
    return iter(frames) if work is None else ((f, work(f, False)) for f in frames)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--clip")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--runs", type=int, default=3, help="alternating decode/track runs")
    p.add_argument("--stages", action="store_true", help="time each reader stage")
    a = p.parse_args()
    clip = Path(a.clip) if a.clip else _render(Path("/tmp/annulus-speed"))
    spec = read_sidecar(clip)
    n = len(FrameSource(clip))
    import cv2

    t0 = time.perf_counter()
    for f in FrameSource(clip).files:
        cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
    imread = n / (time.perf_counter() - t0)
    starts = {}
    ws = sorted({1, a.workers})
    for w in ws:
        if w > 1:
            t0 = time.perf_counter()
            list(local_pool(w).map(abs, range(w)))
            starts[w] = time.perf_counter() - t0
    raw, _ = read_clip(clip, spec, workers=1, progress=False)   # warm: kernels, file cache
    analyse_clip(raw, spec, model("model3"))
    dec, rat, cpu = [], {w: [] for w in ws}, []
    for _ in range(a.runs):
        for w in ws:
            d, dc = _decode(clip)
            dec.append(d)
            t, tc = _track(clip, spec, w)
            rat[w].append(d / t)
            if w == 1:
                cpu.append(dc / tc)
    print(f"clip {clip} ({n} frames), {a.runs} alternating runs")
    print(f"decode only, 1 process:  {n / statistics.median(dec):7.1f} frames/s median   "
          f"(bare cv2.imread {imread:.1f})")
    for w in ws:
        r = rat[w]
        print(f"tracking, {w} worker(s): ratio to decode " + ", ".join(f"{x:.2f}" for x in r)
              + f"; median {statistics.median(r):.2f}"
              + (f"   (pool start {starts[w]:.1f} s, not timed)" if w in starts else ""))
    print("CPU seconds, decode / tracking in 1 process (both threads): "
          + ", ".join(f"{x:.2f}" for x in cpu) + f"; median {statistics.median(cpu):.2f}")
    if a.stages:
        d, _ = _decode(clip)
        run = importlib.import_module("annulus.track.run")
        threaded, run.prefetched = run.prefetched, _in_turn   # one thread: the stages add up
        try:
            with stage_clock() as seen:
                total, _ = _track(clip, spec, 1)
        finally:
            run.prefetched = threaded
        seen["the rest"] = total - sum(seen.values())
        print(f"stages, 1 process (ms a frame; decode alone {1e3 * d / n:.2f}):")
        for k, v in seen.items():
            print(f"  {k:<14} {1e3 * v / n:6.2f}   {v / seen['decode']:5.2f}x decode")
        print(f"  {'total':<14} {1e3 * total / n:6.2f}   readers (all but decode) "
              f"{(total - seen['decode']) / seen['decode']:.2f}x decode")


if __name__ == "__main__":
    main()
