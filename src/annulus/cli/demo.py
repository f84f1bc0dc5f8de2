"""annulus-demo: the main job on the bundled demo drop (drop 16 of the paper).

Renders the drop's footage if it is missing, runs the analysis of annulus-drop on it (track,
fuse, fit, report, recording), and prints where the report is and, last, the verdict.

The first run renders the footage: about 4-6 minutes on two cores in all, writing about
1.3 GB of footage and 40 MB of results; a re-run reuses the footage and every finished stage.

The drop's description is package data (`annulus/synth/demo/drop16.toml`), so the demo runs
from an installed wheel; `pipelines/drop16.toml` in the source checkout links to it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from annulus.cli.common import guarded, make_parser
from annulus.errors import InputError

DEMO = "drop16.toml"


def demo_description() -> Path:
    """The demo drop's description, installed with the package."""
    from importlib.resources import files

    p = Path(str(files("annulus.synth") / "demo" / DEMO))
    if not p.is_file():
        raise InputError("the demo's description is missing from the installed package", p)
    return p


# what the demo costs, from the README's measurements (2 workers, 6 cameras, 4451 frames)
RENDER_MIN = (3, 4)        # minutes to render the footage
ANALYSE_MIN = (1, 2)       # minutes to track, fuse, fit, diagnose and record it
FOOTAGE_GB = 1.3           # the rendered clips
RESULTS_MB = 40            # report, tables, figures, drop.rrd (28 MB) and the cache: 41 MB


def cost_note(rendering: bool) -> str:
    """What the run is about to take, said before it starts."""
    lo, hi = ANALYSE_MIN
    if rendering:
        lo, hi = lo + RENDER_MIN[0], hi + RENDER_MIN[1]
        disk = f"about {FOOTAGE_GB:.1f} GB of footage and {RESULTS_MB} MB of results"
    else:
        disk = f"about {RESULTS_MB} MB of results"
    return (f"annulus-demo: this takes about {lo}-{hi} minutes on two cores and writes {disk}"
            + (" (the footage is rendered once; a re-run reuses it)" if rendering else ""))


def ensure_footage(desc_path: Path, out: Path, workers: int) -> Path:
    """Render the drop into out/ unless a finished render (its manifest) is there."""
    from annulus.synth.description import load_description
    from annulus.synth.drop import plan_drop, render_drop

    manifest = out / "manifest.toml"
    if manifest.is_file():
        print(f"annulus-demo: footage found in {out}", file=sys.stderr)
        return manifest
    print(f"annulus-demo: rendering {desc_path.name} to {out}", file=sys.stderr)
    render_drop(plan_drop(load_description(desc_path)), out, workers=workers)
    return manifest


def simulated_summary(desc_path: Path) -> pd.DataFrame:
    from annulus.physics.observables import observables
    from annulus.physics.sixdof import simulate
    from annulus.synth.description import load_description

    tr = simulate(load_description(desc_path).sim_params())
    return observables(tr, np.arange(1.0, tr.t_net_s, 1.0))


@guarded("annulus-demo")
def main(argv: list[str] | None = None) -> int:
    p = make_parser("annulus-demo", __doc__, "annulus-demo --out out/demo --workers 2")
    p.add_argument("--out", default="out/demo", help="folder for footage and results")
    p.add_argument("--workers", type=int, default=2, help="worker processes")
    a = p.parse_args(argv)
    out = Path(a.out)
    desc = demo_description()
    print(cost_note(not (out / "manifest.toml").is_file()), file=sys.stderr)
    manifest_path = ensure_footage(desc, out, a.workers)
    from annulus.pipeline import run_drop

    results = out / "results"
    r = run_drop(manifest_path, results, workers=a.workers, cache_dir=results / ".cache",
                 rerun=True)
    sim = simulated_summary(desc)
    print(f"drop {r.id}: model {r.model.id}, roll {r.fit.p_rps:.3f} rps")
    print("simulated alpha_t (deg) of the drop as described (its truth):")
    print("  " + "  ".join(f"t={t:.0f}s {a:.2f}" for t, a in zip(sim.t_s, sim.alpha_t_deg)))
    print(f"report: {results / 'report.md'}  recording: {results / 'drop.rrd'}")
    print()
    print(r.verdict.text(), end="")
    return 0
