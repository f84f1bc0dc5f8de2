"""C_dyn and C_malpha from rendered clean drops, against the truth (issue 5's must-show).

    python benchmarks/match_rendered.py [--work /tmp/annulus-match-rendered]
        [--drops model1_p065,model3_p132] [--workers 2] [--json results.json]

The drops are the descriptions in pipelines/clean/ (no effect, the models table's
coefficients, the default random film defects): model1 at 0.65 and 1.30 rps, model3 at 1.32
and 2.61 rps, cone70 at 1.32 rps, each with the paper's C_dyn for that drop. Each is rendered
(all six cameras, several minutes) into WORK/<name>/ unless its manifest is there already,
then tracked and fused (`fuse_drop`) and fitted (`fit_drop`, the default C_Lalpha prior: the
models table's value, sigma 0.1).

Per drop: the true C_dyn; the fitted C_dyn +- sigma, its error and whether the truth lies in
the 2-sigma interval; C_dyn with C_Lalpha at the table's value (`cdyn_given_clalpha`) and its
error (bar 0.005); the fitted C_Lalpha; C_malpha against the table's (bar 3 %); and pass or
fail (`annulus.synth.truth.fit_score`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from annulus.match import DropData, fit_drop
from annulus.pipeline.drop import fuse_drop
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.truth import CDYN_TOL, CMALPHA_TOL, fit_score

ROOT = Path(__file__).resolve().parents[1]
CLEAN = ROOT / "pipelines" / "clean"
DROPS = ["model1_p065", "model1_p130", "model3_p132", "model3_p261", "cone70_p132"]


def run_drop(name: str, work: Path, workers: int) -> dict:
    desc = load_description(CLEAN / f"{name}.toml")
    out = work / name
    if not (out / "manifest.toml").exists():
        t0 = time.time()
        render_drop(plan_drop(desc), out, workers=workers, progress=False)
        print(f"{name}: rendered in {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    t0 = time.time()
    fd = fuse_drop(out / "manifest.toml", workers=workers)
    t1 = time.time()
    fit = fit_drop(DropData.from_track(fd.table, desc.model))
    t2 = time.time()
    cma = desc.Cmalpha if desc.Cmalpha is not None else desc.model.Cmalpha
    s = fit_score(fit, desc.Cdyn, cma)
    s.update(name=name, model=desc.model.id, roll_rps=desc.roll_rps,
             fuse_s=round(t1 - t0, 1), fit_s=round(t2 - t1, 1),
             cameras=list(fd.used["attitude"]), warnings=list(fit.warnings))
    print(f"{name}: tracked and fused in {t1 - t0:.0f} s, fitted in {t2 - t1:.1f} s",
          file=sys.stderr, flush=True)
    return s


def _yn(b: bool) -> str:
    return "yes" if b else "NO"


def print_table(rows: list[dict]) -> None:
    print(f"\nbars: |C_dyn(C_Lalpha = table) - truth| <= {CDYN_TOL}; truth within 2 sigma of "
          f"the fitted C_dyn; |C_malpha / table - 1| <= {100 * CMALPHA_TOL:.0f} %")
    head = (f"{'drop':12s} {'p rps':>6s} {'truth':>7s} {'fit C_dyn +- sigma':>19s} "
            f"{'|err|':>7s} {'z':>6s} {'in 2s':>5s} {'C_dyn(table C_La)':>18s} {'|err|':>7s} "
            f"{'C_Lalpha':>15s} {'C_malpha':>9s} {'err %':>7s} {'s2':>5s} {'tau':>5s} "
            f"{'n':>4s}  result")
    print(head)
    for r in rows:
        print(f"{r['name']:12s} {r['p_rps']:6.3f} {r['cdyn_true']:+7.3f} "
              f"{r['cdyn']:+9.4f} +- {r['cdyn_sigma']:.4f} {abs(r['cdyn_err']):7.4f} "
              f"{r['cdyn_z']:+6.2f} {_yn(r['pass_2sigma']):>5s} "
              f"{r['cdyn_cond']:+9.4f}+-{r['cdyn_cond_sigma']:.4f} "
              f"{abs(r['cdyn_cond_err']):7.4f} {r['clalpha']:+7.3f}+-{r['clalpha_sigma']:.3f} "
              f"{r['cmalpha']:+9.5f} {r['cmalpha_err_pct']:+7.2f} {r['s2']:5.2f} "
              f"{r['tau']:5.1f} {r['n']:4d}  {'pass' if r['pass'] else 'FAIL'}")
        for w in r["warnings"]:
            print(f"    warning: {w}")
    print(f"\n{sum(r['pass'] for r in rows)} of {len(rows)} drops pass")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default="/tmp/annulus-match-rendered",
                    help="cache of rendered drops, one folder per description")
    ap.add_argument("--drops", default=",".join(DROPS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="also write the numbers here")
    a = ap.parse_args()
    work = Path(a.work)
    rows = [run_drop(n.strip(), work, a.workers) for n in a.drops.split(",") if n.strip()]
    print_table(rows)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
