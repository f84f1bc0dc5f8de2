"""annulus-synth: render a drop description to film footage (clips, sidecars, manifest) with
its ground truth beside it.

    annulus-synth DESCRIPTION.toml --out DIR [--cameras mitchel10,side356] [--window T0:T1]
                  [--workers N]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from annulus.cli.common import cap_workers, guarded, make_parser
from annulus.errors import InputError, computing
from annulus.footage.safe_io import safe_resolve
from annulus.synth.description import load_description
from annulus.synth.drop import default_workers, plan_drop, render_drop


def parse_window(text: str) -> tuple[float, float]:
    a, sep, b = text.partition(":")
    try:
        t0, t1 = float(a), float(b)
    except ValueError:
        raise InputError(f"expected T0:T1 in seconds after release, got {text!r}",
                         field="--window") from None
    if not sep or not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
        raise InputError(f"expected T0:T1 with T0 <= T1, got {text!r}", field="--window")
    return t0, t1


def build_parser() -> argparse.ArgumentParser:
    p = make_parser("annulus-synth", __doc__,
                    "annulus-synth pipelines/drop16.toml --out out/quick --cameras mitchel10 "
                    "--window 3:5")
    p.add_argument("description", help="drop description TOML (pipelines/*.toml)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--cameras", help="comma-separated camera profiles (none: all six)")
    p.add_argument("--window", help="render only the data-segment frames stamped in "
                   "[T0, T1] s after release (the release segment is always rendered)")
    p.add_argument("--workers", type=int, default=default_workers(),
                   help="worker processes")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


@guarded("annulus-synth")
def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    a.workers = cap_workers(a.workers)
    out = Path(a.out)
    desc = load_description(a.description)
    # the description is not one of the outputs (DIR/manifest.toml, DIR/truth/, DIR/clips/)
    d, o = safe_resolve(a.description), safe_resolve(out)
    if d == o / "manifest.toml" or o / "truth" in d.parents or o / "clips" in d.parents:
        raise InputError(f"{a.description} would be overwritten by the output", field="--out")
    cams = None
    if a.cameras is not None:
        cams = list(dict.fromkeys(c.strip() for c in a.cameras.split(",") if c.strip()))
        if not cams:
            raise InputError("no camera named", field="--cameras")
    window = parse_window(a.window) if a.window is not None else None
    t0 = time.time()
    with computing("the drop's simulation", file=a.description):
        plan = plan_drop(desc, cams, window)
    tables = render_drop(plan, a.out, workers=a.workers, progress=not a.quiet)
    if not a.quiet:
        n = sum(len(t) for t in tables.values())
        per = ", ".join(f"{k} {len(v)}" for k, v in tables.items())
        print(f"annulus-synth: {desc.id}: {n} frames ({per}) in {time.time() - t0:.1f} s "
              f"-> {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
