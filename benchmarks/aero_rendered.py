"""Aerodynamics from the data on rendered drops (issue 14): C_dyn, C_Lalpha, C_D, C_malpha.

    python benchmarks/aero_rendered.py [--out /tmp/annulus-aero] [--window 2:8.4]
        [--drops low,high,cone,table] [--reuse]

Renders drops whose body departs from the models table (its [coefficients] table: C_Lalpha
27 % low, 27 % high, a 70-deg cone off in all three) and one on the table, four top cameras,
random film defects; tracks and fuses them and fits the 6-DOF twice: with the c.g.'s swerve
and the fall (the pipeline's fit) and with the complex yaw alone. Prints each coefficient
against the truth with its sigma and z = error / sigma, the fit's time, and C_dyn's sigma
without the swerve. The analysis sees only the footage; the truth is read here.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import pandas as pd

from annulus.footage.sidecar import read_sidecar
from annulus.fuse.fuse import fuse_tracks
from annulus.match.fit import fit_drop
from annulus.match.forward import drop_data
from annulus.pipeline.drop import track_clip
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.world.registry import model

ROOT = Path(__file__).resolve().parents[1]
TOP = ["mitchel10", "milliken10", "mitchel6", "milliken6"]
# name: (model, roll rps, seed, C_Lalpha, C_D, C_malpha as factors of the table's)
DROPS = {"low": ("model3", 1.32, 61, 0.73, 1.04, 0.93),
         "high": ("model1", 1.30, 62, 1.27, 0.96, 1.06),
         "cone": ("cone70", 1.32, 63, 0.78, 1.05, 1.08),
         "table": ("model3", 2.61, 64, 1.0, 1.0, 1.0)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="/tmp/annulus-aero")
    p.add_argument("--window", default="2:8.4")
    p.add_argument("--drops", default=",".join(DROPS))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--reuse", action="store_true")
    a = p.parse_args()
    t0, t1 = (float(x) for x in a.window.split(":"))
    rows = []
    for name in a.drops.split(","):
        mid, roll, seed, fcl, fcd, fcm = DROPS[name]
        m = model(mid)
        d = load_description(ROOT / "pipelines" / "drop16.toml")
        d = replace(d, model=m, roll_rps=roll, nominal_roll_rps=roll, effect="none",
                    effect_params=(), seed=seed, CLalpha=m.CLalpha * fcl, CD=m.CD * fcd,
                    Cmalpha=m.Cmalpha * fcm).with_film(defects="random")
        out = Path(a.out) / name
        if not (a.reuse and (out / "manifest.toml").exists()):
            render_drop(plan_drop(d, TOP, (t0, t1)), out, workers=a.workers, progress=False)
        tracks = {c: track_clip(out / "clips" / c, read_sidecar(out / "clips" / c), m,
                                workers=a.workers, progress=False)[0] for c in TOP}
        fd = fuse_tracks(tracks, m, 466.0, 0.00227)
        data = drop_data(fd, m, 0.00227)
        start = time.perf_counter()
        fit = fit_drop(data)
        dt = time.perf_counter() - start
        yaw = fit_drop(replace(data, cg_t_s=None, cg_xy_ft=None, cg_sigma_ft=None))
        sp = d.sim_params()
        row = {"drop": name, "model": mid, "fit_s": round(dt, 2),
               "cdyn_sigma_yaw_only": yaw.sigma("Cdyn")}
        for k in ("Cdyn", "CLalpha", "CD", "Cmalpha"):
            tv = sp.coeff(k)
            row[k] = fit.value(k)
            row[f"{k}_true"] = tv
            row[f"{k}_sigma"] = fit.sigma(k)
            row[f"{k}_z"] = (fit.value(k) - tv) / fit.sigma(k)
            if k != "Cdyn":
                row[f"{k}_err_pct"] = 100 * (fit.value(k) / tv - 1)
        row["cdyn_err"] = fit.value("Cdyn") - sp.Cdyn
        rows.append(row)
        print(pd.Series(row).to_string(), flush=True)
    pd.set_option("display.width", 200)
    print(pd.DataFrame(rows).set_index("drop").T.to_string())


if __name__ == "__main__":
    main()
