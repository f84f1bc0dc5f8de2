"""Render speed of annulus-synth: a whole drop (all six cameras) or a short window of it,
printing frames per second and the extrapolated time for the whole drop.

    python benchmarks/render_speed.py [--window T0:T1] [--workers 2] [--out DIR]

The issue's target: a whole drop with all 6 cameras in <= 5 min on 2 workers.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

from annulus.cli.synth import parse_window
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--description", default=str(ROOT / "pipelines" / "drop16.toml"))
    ap.add_argument("--window", help="data-segment window T0:T1 (default: the whole drop)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", help="keep the output here (default: a temporary folder)")
    a = ap.parse_args()
    desc = load_description(a.description)
    window = parse_window(a.window) if a.window else None
    full = plan_drop(desc)
    n_full = sum(len(c.frames) for c in full.cameras)
    plan = plan_drop(desc, window=window) if window else full
    n = sum(len(c.frames) for c in plan.cameras)
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="annulus-bench-"))
    try:
        t0 = time.perf_counter()
        render_drop(plan, out, workers=a.workers, progress=False)
        dt = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in out.rglob("*.png"))
    finally:
        if not a.out:
            shutil.rmtree(out, ignore_errors=True)
    per = {c.profile: len(c.frames) for c in full.cameras}
    print(f"frames per camera (whole drop): {per}")
    print(f"rendered {n} frames in {dt:.1f} s with {a.workers} workers: {n / dt:.1f} frames/s, "
          f"{size / max(n, 1) / 1e6:.2f} MB/frame")
    print(f"whole drop ({n_full} frames): {'measured' if n == n_full else 'extrapolated'} "
          f"{dt * n_full / n:.0f} s (target <= 300 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
