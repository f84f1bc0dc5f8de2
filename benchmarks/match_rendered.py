"""Aerodynamics and C_dyn from rendered drops, against the truth (issues 5 and 14).

    python benchmarks/match_rendered.py [--work /tmp/annulus-match-rendered]
        [--drops clean/model1_p065,offtable/model3_low] [--workers 2] [--json results.json]

The drops are the descriptions in pipelines/clean/ (no effect, the models table's
coefficients: model1 at 0.65 and 1.30 rps, model3 at 1.32 and 2.61 rps, cone70 at 1.32 rps)
and pipelines/offtable/ (bodies off the table: model3 with C_Lalpha 27 % low, model1 27 %
high, cone70 22 % low, C_D and C_malpha off too). Every release wobbles (0.01-0.04 rad/s).
Each drop is rendered (all six cameras, several minutes) into WORK/<name>/ unless its
manifest is there already, then tracked and fused (`fuse_drop`) and fitted as annulus-drop
does (`drop_data`: the complex yaw, the c.g.'s swerve and the fall; C_D, C_Lalpha, C_malpha,
C_dyn free under the table's weak priors).

Per drop, against the truth: C_dyn +- sigma, its error and z; C_Lalpha, C_D and C_malpha
errors in %; the fused speed's RMS error (t >= 1 s); pass or fail on issue 14's bars.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from annulus.footage.manifest import read_manifest
from annulus.match.fit import fit_drop
from annulus.match.forward import drop_data
from annulus.pipeline.drop import fuse_drop
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.truth import fused_errors

ROOT = Path(__file__).resolve().parents[1]
SETS = ("clean", "offtable")
DROPS = [f"{s}/{p.stem}" for s in SETS for p in sorted((ROOT / "pipelines" / s).glob("*.toml"))]
# issue 14's bars
CDYN_TOL, CDYN_SIGMA_MAX, Z_MAX = 0.004, 0.005, 2.5
PCT_TOL = {"CLalpha": 8.0, "CD": 1.5, "Cmalpha": 3.0}
SPEED_RMS_PCT = 0.1


def run_drop(name: str, work: Path, workers: int) -> dict:
    desc = load_description(ROOT / "pipelines" / f"{name}.toml")
    out = work / name.replace("/", "_")
    if not (out / "manifest.toml").exists():
        t0 = time.time()
        render_drop(plan_drop(desc), out, workers=workers, progress=False)
        print(f"{name}: rendered in {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    t0 = time.time()
    fd = fuse_drop(out / "manifest.toml", workers=workers)
    t1 = time.time()
    m = read_manifest(out / "manifest.toml")
    data = drop_data(fd, desc.model, m.density_slug_ft3)
    fit = fit_drop(data)
    t2 = time.time()
    sp = desc.sim_params()
    r = {"name": name, "model": desc.model.id, "p_rps": desc.roll_rps,
         "fuse_s": round(t1 - t0, 1), "fit_s": round(t2 - t1, 1), "warnings": list(fit.warnings),
         "cdyn_true": sp.Cdyn, "cdyn": fit.value("Cdyn"), "cdyn_sigma": fit.sigma("Cdyn")}
    r["cdyn_err"] = r["cdyn"] - r["cdyn_true"]
    r["cdyn_z"] = r["cdyn_err"] / r["cdyn_sigma"] if r["cdyn_sigma"] > 0 else math.inf
    for k in PCT_TOL:
        r[f"{k}_err_pct"] = 100 * (fit.value(k) / sp.coeff(k) - 1)
        r[f"{k}_z"] = (fit.value(k) - sp.coeff(k)) / fit.sigma(k)
    if data.cd_fall is not None:  # C_D from the fall alone, before the joint fit
        r["cd_fall_err_pct"] = 100 * (data.cd_fall[0] / sp.coeff("CD") - 1)
        r["cd_fall_z"] = (data.cd_fall[0] - sp.coeff("CD")) / data.cd_fall[1]
    c = fused_errors(fd, out / "truth", sp.coeff("Cmalpha"))
    r["speed_rms_pct"] = c.get("speed_rms_err_pct", math.nan)
    r["pass"] = bool(abs(r["cdyn_err"]) <= CDYN_TOL and r["cdyn_sigma"] <= CDYN_SIGMA_MAX
                     and abs(r["cdyn_z"]) <= Z_MAX and fit.converged
                     and all(abs(r[f"{k}_err_pct"]) <= v for k, v in PCT_TOL.items())
                     and r["speed_rms_pct"] <= SPEED_RMS_PCT)
    print(f"{name}: tracked and fused in {t1 - t0:.0f} s, fitted in {t2 - t1:.1f} s",
          file=sys.stderr, flush=True)
    return r


def _yn(b: bool) -> str:
    return "yes" if b else "NO"


def print_table(rows: list[dict]) -> None:
    print(f"\nbars: |C_dyn err| <= {CDYN_TOL}, sigma <= {CDYN_SIGMA_MAX}, |z| <= {Z_MAX}; "
          + ", ".join(f"{k} within {v} %" for k, v in PCT_TOL.items())
          + f"; fused speed RMS <= {SPEED_RMS_PCT} %")
    print(f"{'drop':24s} {'p rps':>6s} {'truth':>7s} {'C_dyn +- sigma':>19s} {'err':>8s} "
          f"{'z':>6s} {'C_La % (z)':>14s} {'C_D % (z)':>14s} {'C_ma % (z)':>14s} "
          f"{'fall C_D % (z)':>15s} {'speed %':>8s} {'fit s':>6s}  result")
    for r in rows:
        print(f"{r['name']:24s} {r['p_rps']:6.3f} {r['cdyn_true']:+7.3f} "
              f"{r['cdyn']:+9.5f} +- {r['cdyn_sigma']:.5f} {r['cdyn_err']:+8.4f} "
              f"{r['cdyn_z']:+6.2f} "
              + "".join(f"{r[k + '_err_pct']:+7.3f} ({r[k + '_z']:+5.1f})" for k in PCT_TOL)
              + f" {r.get('cd_fall_err_pct', math.nan):+7.3f} ({r.get('cd_fall_z', math.nan):+5.1f})"
              f" {r['speed_rms_pct']:8.4f} {r['fit_s']:6.1f}  "
              f"{'pass' if r['pass'] else 'FAIL'}")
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
    rows = []
    for n in (n.strip() for n in a.drops.split(",")):
        if n:
            rows.append(run_drop(n, work, a.workers))
            print_table(rows[-1:])  # as each drop finishes: a long run shows its progress
    print_table(rows)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
