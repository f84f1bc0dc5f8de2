"""annulus-demo: the main job on the bundled demo drop (drop 16 of the paper).

Renders the drop's footage if it is missing, tracks every top camera, and prints a summary
of the simulated and the measured alpha_t and where the results are.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from annulus.cli.common import guarded
from annulus.errors import InputError
from annulus.footage.atomic import write_text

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
    from annulus.footage.manifest import read_manifest
    from annulus.footage.sidecar import read_sidecar
    from annulus.track.run import track_clip

    m = read_manifest(manifest_path)
    results = out / "results"
    lines = []
    for rel in m.top:
        clip = m.folder / rel
        spec = read_sidecar(clip)
        res, _ = track_clip(clip, spec, m.model, workers=a.workers)
        path = results / "tracks" / f"{spec.profile}.csv"
        write_text(path, res.table.to_csv(index=False, float_format="%.6g",
                                          lineterminator="\n"))
        ok = res.table[res.table.status == "ok"]
        lines.append(f"  {spec.profile:11s} {len(ok):4d} frames ok, alpha_t "
                     f"{ok.alpha_t_deg.min():5.2f}-{ok.alpha_t_deg.max():5.2f} deg, "
                     f"median sigma {ok.sigma_alpha_deg.median():.3f} deg, "
                     f"fps {res.clock.fps if res.clock else float('nan'):.3f}")
    sim = simulated_summary(desc)
    print(f"drop {m.id}: model {m.model.id}, nominal roll {m.nominal_roll_rps} rps")
    print("simulated alpha_t (the drop as described):")
    print("  " + "  ".join(f"t={t:.0f}s {a:.2f}" for t, a in zip(sim.t_s, sim.alpha_t_deg)))
    print("measured, per top camera:")
    print("\n".join(lines))
    print(f"results in {results}")
    return 0
