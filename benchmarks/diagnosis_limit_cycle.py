"""The predicted limit cycle against the truth at the measurement level.

nonlinear_damping drops (annulus.diagnose.synthetic) at sizes across WORLD.md's range and
several seeds; for each, the diagnosis's `limit_cycle` (linear theory with the fitted
coefficients, and the fitted 6-DOF run on past the net) against the truth model run on at
terminal speed until its amplitude settles (`diagnose.limit.settled_amplitude_deg`).

    python benchmarks/diagnosis_limit_cycle.py [--seeds 2] [--workers 2]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from annulus.diagnose import diagnose
from annulus.diagnose.limit import settled_amplitude_deg
from annulus.diagnose.synthetic import hidden_effect_drop

SIZES = (0.0, 0.5, 1.0)


def one(job):
    size, seed = job
    inp, truth = hidden_effect_drop("nonlinear_damping", size, seed)
    d = diagnose(inp)
    want = settled_amplitude_deg(truth["sim"])
    lc = d.limit_cycle or {}
    return {"size": size, "seed": seed, "named": "+".join(d.named_causes) or "none",
            "world_deg": truth["params"]["limit_cycle_deg"], "truth_6dof_deg": want,
            "pred_deg": lc.get("amplitude_deg", np.nan), "sigma_deg": lc.get("sigma_deg", np.nan),
            "pred_6dof_deg": lc.get("amplitude_deg_6dof", np.nan),
            "reached": lc.get("reached")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    jobs = [(s, 7000 + 10 * j + k) for j, s in enumerate(SIZES) for k in range(a.seeds)]
    with ProcessPoolExecutor(a.workers) as ex:
        res = list(ex.map(one, jobs))
    print(f"{'size':>5}{'seed':>6}  {'named':<28}{'truth 6dof':>11}{'linear':>9}{'+-':>6}"
          f"{'6dof':>8}{'err lin':>9}{'err 6dof':>9}  reached")
    for r in res:
        el = r["pred_deg"] / r["truth_6dof_deg"] - 1
        e6 = r["pred_6dof_deg"] / r["truth_6dof_deg"] - 1
        r["el"], r["e6"] = el, e6
        print(f"{r['size']:>5}{r['seed']:>6}  {r['named']:<28}{r['truth_6dof_deg']:>11.2f}"
              f"{r['pred_deg']:>9.2f}{r['sigma_deg']:>6.2f}{r['pred_6dof_deg']:>8.2f}"
              f"{el:>+9.1%}{e6:>+9.1%}  {r['reached']}")
    print(f"max |error|: linear {np.nanmax(np.abs([r['el'] for r in res])):.1%}, "
          f"6-DOF {np.nanmax(np.abs([r['e6'] for r in res])):.1%} (of the truth run on)")


if __name__ == "__main__":
    main()
