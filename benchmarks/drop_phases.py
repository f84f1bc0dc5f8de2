"""Where an uncached annulus-drop run's time goes, phase by phase, for this source tree and
(optionally) another one, their runs taken in turn.

    python benchmarks/drop_phases.py [--drop out/demo] [--other /path/to/old/src] [--pairs 3]

Each run is `annulus-drop <drop>/manifest.toml --no-cache --workers 2` in a fresh process
(PYTHONPATH set to the tree's src/), timed from the process's start: the start (until the
first reader task is submitted), the tracking (to the tracks collected), the fusion, the
diagnosis with the fit, the writing of the outputs (tables, JSON, figures, report), and the
tail after the tracking. On a machine shared with other work only runs taken in turn
compare; `--other` gives the "before" of a change (a `git worktree` of the older commit;
its first run also compiles its kernels, so one unpaired warm-up run of it comes first).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PHASES = ("start", "tracking", "fusion", "diagnosis", "write", "tail", "total")

# run inside the timed process: marks the phases' starts on stderr
_HOOK = r'''
import sys, time
T0 = time.perf_counter()
def mark(what):
    print(f"[phase] {what} {time.perf_counter() - T0:.3f}", file=sys.stderr, flush=True)
import concurrent.futures.process as cfp
_submit = cfp.ProcessPoolExecutor.submit
def submit(self, fn, *a, **kw):
    if getattr(fn, "__name__", "") == "_run_job" and not getattr(submit, "seen", False):
        submit.seen = True
        mark("submitted")
    return _submit(self, fn, *a, **kw)
cfp.ProcessPoolExecutor.submit = submit
import annulus.pipeline.drop as d
_start, _diagnosis, _write = d.start_tracks, d.diagnosis, d.write
def start_tracks(*a, **kw):
    collect = _start(*a, **kw)
    def collected():
        out = collect()
        mark("collected")
        return out
    return collected
def diagnosis(*a, **kw):
    mark("diagnosis")
    return _diagnosis(*a, **kw)
def write(*a, **kw):
    mark("write")
    out = _write(*a, **kw)
    mark("end")
    return out
d.start_tracks, d.diagnosis, d.write = start_tracks, diagnosis, write
from annulus.cli.drop import main
sys.exit(main(sys.argv[1:]))
'''


def _run(src: Path, manifest: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(src))
    with tempfile.TemporaryDirectory() as out:
        p = subprocess.run([sys.executable, "-c", _HOOK, str(manifest), "--out", out,
                            "--no-cache", "--workers", "2"], check=False, env=env,
                           capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"drop_phases: annulus-drop from {src} failed:\n{p.stderr[-2000:]}")
    t = {m[1]: float(m[2]) for m in re.finditer(r"\[phase\] (\w+) ([\d.]+)", p.stderr)}
    return {"start": t["submitted"], "tracking": t["collected"] - t["submitted"],
            "fusion": t["diagnosis"] - t["collected"], "diagnosis": t["write"] - t["diagnosis"],
            "write": t["end"] - t["write"], "tail": t["end"] - t["collected"],
            "total": t["end"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--drop", default=str(ROOT / "out" / "demo"))
    ap.add_argument("--other", help="another tree's src/ folder (the 'before')")
    ap.add_argument("--pairs", type=int, default=3)
    a = ap.parse_args()
    manifest = Path(a.drop) / "manifest.toml"
    trees = {"this": ROOT / "src"}
    if a.other:
        trees = {"other": Path(a.other).resolve(), **trees}
        _run(trees["other"], manifest)   # (its kernels compiled and cached: not timed)
    seen = {k: {p: [] for p in PHASES} for k in trees}
    print(f"{a.drop}, annulus-drop --no-cache --workers 2, {a.pairs} runs each in turn "
          f"(wall s; {time.strftime('%H:%M')})")
    print(f"{'tree':<6} " + " ".join(f"{p:>9}" for p in PHASES))
    for _ in range(a.pairs):
        for name, src in trees.items():
            r = _run(src, manifest)
            for p in PHASES:
                seen[name][p].append(r[p])
            print(f"{name:<6} " + " ".join(f"{r[p]:9.2f}" for p in PHASES), flush=True)
    for name in trees:
        print(f"{name + ' median':<6} "
              + " ".join(f"{statistics.median(seen[name][p]):9.2f}" for p in PHASES))


if __name__ == "__main__":
    main()
