"""Speed against the decode limit, all measured in one run on one rendered drop.

    python benchmarks/scale.py [--drop DIR] [--cameras mitchel10,milliken6] [--window 3:5]

Without --drop it renders drop 16's `--cameras` over `--window` s to /tmp/annulus-scale first
(if missing). Prints, with the targets beside:

- tracking frames/s against decode-only frames/s on the same clip (one process each, and
  tracking on the 2-worker pool against the same one-process decode);
- tracking a whole drop's clips on a Dask LocalCluster of 2 worker processes against 1
  (`annulus.pipeline`'s tracking on the cluster's executor, as annulus-drop --scheduler runs it), timed after
  the cluster is up and each worker warmed (`annulus.track.top.measure.warm_up`); the start-up
  is printed apart;
- one simulated 6-DOF drop (release to net) and one single-drop fit (`annulus.match.fit_drop`
  on `annulus.match.synthetic_track`), after a warm-up call each;
- annulus-drop on the whole drop without the cache (local processes, --workers 2, start-up
  of its worker pool included) against the time to decode all its frames in one process,
  and where that run's time went, stage by stage (the fit runs alongside the diagnosis, so
  its line is only the wait for it), with the rerun recording (--rerun, not in the end to
  end) timed after it. The figures are drawn on the pool's workers while the report is
  written: their line is what this process waits for them and writes them.

BLAS threads are limited to one before numpy loads. Timings are of one run each: on a
machine shared with other work, say so beside the numbers.
"""

from __future__ import annotations

import argparse
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import contextlib
import io
import tempfile
import time
from pathlib import Path

from patching import patched  # benchmarks/, beside this script

ROOT = Path(__file__).resolve().parents[1]


def _render(out: Path, cameras: list[str], window: tuple[float, float]) -> Path:
    from annulus.synth.description import load_description
    from annulus.synth.drop import plan_drop, render_drop

    if not (out / "manifest.toml").exists():
        print(f"rendering drop 16, {','.join(cameras)}, {window[0]}-{window[1]} s to {out}")
        desc = load_description(ROOT / "pipelines" / "drop16.toml")
        render_drop(plan_drop(desc, cameras, window), out, workers=2, progress=False)
    return out


def _decode_s(folder: Path) -> tuple[int, float]:
    from annulus.footage.frames import FrameSource
    from annulus.footage.sidecar import read_sidecar

    spec = read_sidecar(folder)
    src = FrameSource(folder, (spec.intrinsics.height_px, spec.intrinsics.width_px))
    t0 = time.perf_counter()
    n = sum(1 for _ in src)
    return n, time.perf_counter() - t0


def _track_on_cluster(clips: dict, model, n_workers: int) -> tuple[float, float]:
    """(start-up, tracking) seconds on a fresh LocalCluster of n_workers: start-up is the
    cluster's start and every worker's warm-up, then the clock for tracking every clip."""
    from distributed import Client, LocalCluster

    from annulus.cache.store import StageCache
    from annulus.pipeline.executor import executor_for
    from annulus.pipeline.stages import Stages
    from annulus.track.top.measure import warm_up

    t0 = time.perf_counter()
    with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.wait_for_workers(n_workers)
        client.run(warm_up)
        t1 = time.perf_counter()
        st = Stages(StageCache(None), executor_for(2, client), 2, progress=False)
        for done in [st.track(f, spec, model, None, None) for f, spec in clips.items()]:
            done()
        return t1 - t0, time.perf_counter() - t1


STAGES = {  # label: where annulus-drop spends it (in this process; a starter's time is
    #          its start and the wait for its result)
    "tracking": ("annulus.pipeline.drop", None, "start_tracks"),
    "fusion": ("annulus.pipeline.stages", None, "_fuse"),
    "diagnosis (fit alongside)": ("annulus.pipeline.drop", None, "diagnosis"),
    "fit (what is left of it)": ("annulus.pipeline.stages", "Stages", "_fit_start"),
    # (drawn on the pool's workers: what this process waits for them, and writes them)
    "figures": ("annulus.report.drop", None, "_figure"),
}
STARTERS = ("tracking", "fit (what is left of it)", "figures")


@contextlib.contextmanager
def _stage_clock(seen: dict):
    """Sum of wall seconds in each of STAGES' functions while inside; restored after."""

    def timed(f, label, starter=True):
        def g(*a, **kw):
            t = time.perf_counter()
            try:
                out = f(*a, **kw)
            finally:
                seen[label] = seen.get(label, 0.0) + time.perf_counter() - t
            # a starter's thunk is timed too, but not what the thunk returns
            return timed(out, label, False) if starter and label in STARTERS else out
        return g

    with patched([(k, *v) for k, v in STAGES.items()], timed):
        yield seen


def _breakdown(seen: dict, total: float) -> list[tuple[str, str, str]]:
    parts = {k: seen.get(k, 0.0) for k in STAGES}
    parts["the rest (outputs, report, imports)"] = total - sum(parts.values())
    rows = [(f"  {k}", f"{v:.2f} s", "") for k, v in parts.items()]
    rows.append(("  after tracking", f"{total - parts['tracking']:.2f} s", ""))
    return rows


def _recording_s(result, out: Path) -> float:
    from annulus.pipeline.drop import extended_sim
    from annulus.pipeline.executor import local_pool, warm
    from annulus.viz.write import write_drop_recording

    t = time.perf_counter()
    write_drop_recording(out / "drop.rrd", result, warm(local_pool(2)),
                         *(extended_sim(result.diagnosis) or ()))
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drop", help="a drop folder with manifest.toml (default: render one)")
    ap.add_argument("--cameras", default="mitchel10,milliken6")
    ap.add_argument("--window", default="3:5")
    a = ap.parse_args()
    t0, t1 = (float(x) for x in a.window.split(":"))
    drop = Path(a.drop) if a.drop else _render(Path("/tmp/annulus-scale"),
                                               a.cameras.split(","), (t0, t1))
    from annulus.cli.drop import main as drop_main
    from annulus.footage.manifest import read_manifest
    from annulus.footage.sidecar import read_sidecar
    from annulus.match.fit import fit_drop
    from annulus.match.synthetic import synthetic_track
    from annulus.physics.sixdof import SimParams, simulate
    from annulus.track.run import analyse_clip, read_clip
    from annulus.world.registry import model as model_of

    m = read_manifest(drop / "manifest.toml", check_clips=False)
    clips = {f: read_sidecar(f) for f in m.clip_dirs().values() if f.is_dir()}
    rows = []

    # 1. tracking against decode, the same clip (a top camera if any), one process each
    clip = next((f for f, s in clips.items() if s.kind != "side"), next(iter(clips)))
    n, dec = _decode_s(clip)
    t = time.perf_counter()
    raw, _ = read_clip(clip, clips[clip], workers=1, progress=False)
    analyse_clip(raw, clips[clip], m.model)
    trk = time.perf_counter() - t
    rows.append((f"tracking / decode frames/s ({clip.name}, {n} frames, 1 process)",
                 f"{n / trk:.1f} / {n / dec:.1f} = {dec / trk:.2f}x", ">= 0.8x"))
    from annulus.pipeline.executor import local_pool

    list(local_pool(2).map(abs, range(2)))   # started and warmed once, as annulus-drop does
    t = time.perf_counter()
    raw, _ = read_clip(clip, clips[clip], workers=2, progress=False, executor=local_pool(2))
    analyse_clip(raw, clips[clip], m.model)
    trk2 = time.perf_counter() - t
    rows.append(("  the same on the 2-worker pool / decode in 1 process",
                 f"{n / trk2:.1f} / {n / dec:.1f} = {dec / trk2:.2f}x", ">= 0.8x"))

    # 2. a whole drop's clips on 2 workers against 1, after each cluster's start-up
    up_one, t_one = _track_on_cluster(clips, m.model, 1)
    up_two, t_two = _track_on_cluster(clips, m.model, 2)
    rows.append((f"tracking {len(clips)} clips, 2 workers vs 1 (LocalCluster, warm)",
                 f"{t_one:.1f} s / {t_two:.1f} s = {t_one / t_two:.2f}x", ">= 1.8x"))
    rows.append(("  cluster start-up and warm-up, 1 / 2 workers (not in the above)",
                 f"{up_one:.1f} s / {up_two:.1f} s", ""))

    # 3. one simulated drop; 4. one single-drop fit
    sp = SimParams(model_of("model3"), 1.32, -0.10)
    simulate(sp)
    t = time.perf_counter()
    simulate(sp)
    rows.append(("one 6-DOF drop, release to net", f"{(time.perf_counter() - t) * 1e3:.1f} ms",
                 "<= 50 ms"))
    fsp = SimParams(model_of("model3"), 1.32, -0.10, alpha0_deg=4.0, phase0_deg=30.0,
                    cone_deg=0.5, cone_az_deg=100.0)
    track = synthetic_track(fsp, seed=1, noise_deg=0.07)
    fit_drop(track, "model3")
    t = time.perf_counter()
    fit_drop(track, "model3")
    rows.append((f"one single-drop fit ({len(track)} samples)",
                 f"{time.perf_counter() - t:.2f} s", "<= 5 s"))

    # 5. the whole drop end to end against decoding all its frames
    decoded = [_decode_s(f) for f in clips]
    n_all, dec_all = sum(x[0] for x in decoded), sum(x[1] for x in decoded)
    import annulus.pipeline.drop as drop_mod

    results = []
    analyse = drop_mod.analyse
    drop_mod.analyse = lambda *a, **kw: results.append(analyse(*a, **kw)) or results[-1]
    with tempfile.TemporaryDirectory() as tmp, _stage_clock({}) as seen:
        t = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            code = drop_main([str(drop / "manifest.toml"), "--out", tmp, "--no-cache",
                              "--workers", "2"])
        e2e = time.perf_counter() - t
        drop_mod.analyse = analyse
        assert code == 0, code
        rec = _recording_s(results[0], Path(tmp))
    rows.append((f"annulus-drop end to end / decode all {n_all} frames",
                 f"{e2e:.1f} s / {dec_all:.1f} s = {e2e / dec_all:.2f}x", "<= 1.2x"))
    rows += _breakdown(seen, e2e)
    rows.append(("  rerun recording (--rerun; not in the end to end)", f"{rec:.2f} s", ""))

    print(f"\ndrop {drop} ({len(clips)} clips, {os.cpu_count()} cores); one run each")
    w = max(len(r[0]) for r in rows)
    for what, value, target in rows:
        print(f"{what:<{w}}  {value:<32} {'target ' + target if target else ''}".rstrip())


if __name__ == "__main__":
    main()
