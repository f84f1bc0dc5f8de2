"""annulus-demo: the main job on the bundled demo drop (drop 16 of the paper).

Renders the drop's footage if it is missing, runs the analysis of annulus-drop on it (track,
fuse, fit, report, recording), and prints a summary and where the report is.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from annulus.cli.common import guarded
from annulus.errors import InputError

DEMO = "drop16.toml"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise InputError(message)


def demo_description() -> Path:
    """pipelines/drop16.toml from the working folder or the source checkout."""
    here = Path(__file__).resolve()
    for root in (Path.cwd(), *here.parents):
        p = root / "pipelines" / DEMO
        if p.is_file():
            return p
    raise InputError("pipelines/drop16.toml not found (run from the repository)")


def ensure_footage(desc_path: Path, out: Path, workers: int) -> Path:
    """Render the drop into out/ unless a finished render (its manifest) is there."""
    from annulus.synth.description import load_description
    from annulus.synth.drop import plan_drop, render_drop

    manifest = out / "manifest.toml"
    if manifest.is_file():
        print(f"annulus-demo: footage found in {out}", file=sys.stderr)
        return manifest
    print(f"annulus-demo: rendering {desc_path.name} to {out} (a few minutes)", file=sys.stderr)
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
    p = _Parser(prog="annulus-demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/demo", help="folder for footage and results")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    out = Path(a.out)
    desc = demo_description()
    manifest_path = ensure_footage(desc, out, a.workers)
    from annulus.cli.drop import analyse_drop

    results = out / "results"
    r = analyse_drop(manifest_path, results, a.workers, rerun=True)
    fit = r["fit"]
    sim = simulated_summary(desc)
    print(f"drop {r['id']}: model {r['model']}, roll {fit.p_rps:.3f} rps")
    print("simulated alpha_t (the drop as described):")
    print("  " + "  ".join(f"t={t:.0f}s {a:.2f}" for t, a in zip(sim.t_s, sim.alpha_t_deg)))
    cd, cm = fit.params["Cdyn"], fit.params["Cmalpha"]
    print(f"fitted: C_dyn {cd.value:.4f} +- {cd.sigma:.4f}, C_malpha {cm.value:.4f} "
          f"+- {cm.sigma:.4f}, residual RMS {fit.rms_deg:.3f} deg")
    for w in fit.warnings:
        print(f"warning: {w}")
    print(f"report: {results / 'report.md'}  recording: {results / 'drop.rrd'}")
    return 0
