"""Confusion matrix of the discrepancy diagnosis at the measurement level.

For every single-drop effect of WORLD.md and for `none`: drops at three sizes across the
effect's range (low end, middle, high end) and several seeds (each seed draws the model, roll
rate, C_dyn, release tilt and the effect's other parameters), made by the simulator plus the
cameras' measurement noise (annulus.diagnose.synthetic). The diagnosis sees only the data.
Prints the confusion matrix, the accuracy, false alarms on `none`, and for correct names the
extended model's RMS over the noise and the recovered size's error.

With ``--pairs``: every unordered pair of the single-drop effects (magnus aside), each at a
size drawn within its range, for each seed; a pair is named right when `named_causes` holds
both (either order). The single effects at the three sizes and clean drops (`none`, every
release with a transverse rate drawn up to 0.04 rad/s) run alongside. Prints the pairs'
confusion (what each pair was named), the share right, the singles' accuracy and the false
alarms; ``--markdown`` prints the pairs' table for docs/diagnosis.md. With ``--off-table`` every
body departs from the models table (C_D, C_Lalpha, C_malpha drawn within WORLD.md's +-6, 30,
10 %). Every drop carries the fused c.g. path and the fall, from which the diagnosis measures
C_D and C_Lalpha (annulus.diagnose.aero). The final model's C_dyn against the truth is
summarised: within 0.01, and within 2.5 sigma.

    python benchmarks/diagnosis_confusion.py [--seeds 3] [--workers 2]
    python benchmarks/diagnosis_confusion.py --pairs [--seeds 3] [--workers 2] [--markdown]
        [--off-table]
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from annulus.diagnose import diagnose
from annulus.diagnose.synthetic import hidden_effect_drop, hidden_effects_drop
from annulus.physics.effects import EFFECTS

SIZES = (0.0, 0.5, 1.0)


def _cdyn(d, truth, out):
    fit = d.extended.fit if d.extended is not None and d.extended.fit is not None \
        else d.baseline
    out["C_dyn"] = truth["Cdyn"]
    out["C_dyn_fit"], out["C_dyn_sigma"] = fit.cdyn
    return out


def one(job):
    effect, size, seed, off = job
    inp, truth = hidden_effect_drop(effect, size, seed, off_table=off)
    t0 = time.perf_counter()
    d = diagnose(inp)
    dt = time.perf_counter() - t0
    named = "+".join(d.named_causes) or "none"
    out = _cdyn(d, truth, {"effect": effect, "size": size, "seed": seed, "named": named,
                           "s": dt})
    if d.extended is not None and d.named_cause == effect:
        sp = EFFECTS[effect].size_param
        got = d.extended.size.get(sp)
        want = truth["params"].get(sp)
        out["size_err"] = abs(got / want - 1) if got is not None and want else float("nan")
        fit = d.extended.fit
        out["rms_over_noise"] = (fit.rms_deg if fit is not None else d.baseline.rms_deg) \
            / truth["noise_deg"]
    return out


def one_pair(job):
    pair, seed, off = job
    rng = np.random.default_rng(seed)
    fracs = tuple(float(x) for x in rng.uniform(0, 1, len(pair)))
    inp, truth = hidden_effects_drop(pair, fracs, seed, off_table=off)
    t0 = time.perf_counter()
    d = diagnose(inp)
    return _cdyn(d, truth, {"pair": pair, "seed": seed, "fracs": fracs,
                            "named": tuple(d.named_causes), "s": time.perf_counter() - t0})


def _cdyn_text(r: dict) -> str:
    err = r["C_dyn_fit"] - r["C_dyn"]
    return f"  C_dyn error {err:+.5f} ({err / r['C_dyn_sigma']:+.1f} sigma)"


def cdyn_summary(label: str, rr: list[dict]) -> None:
    """The final model's C_dyn against the truth: within 0.01, within 2.5 sigma."""
    err = np.array([r["C_dyn_fit"] - r["C_dyn"] for r in rr])
    z = err / np.array([r["C_dyn_sigma"] for r in rr])
    ok = np.isfinite(err)
    print(f"C_dyn of the final model, {label}: within 0.01 {np.mean(np.abs(err[ok]) <= 0.01):.1%}"
          f", within 2.5 sigma {np.mean(np.abs(z[ok]) <= 2.5):.1%}, both "
          f"{np.mean((np.abs(err[ok]) <= 0.01) & (np.abs(z[ok]) <= 2.5)):.1%} "
          f"(n = {ok.sum()}); |error| median {np.median(np.abs(err[ok])):.4f}, "
          f"max {np.max(np.abs(err[ok])):.4f}")


def pairs_main(a) -> None:
    effects = [e for e in a.effects.split(",") if e != "none"]
    pairs = list(itertools.combinations(effects, 2))
    jobs = [(p, 50000 + 100 * i + k, a.off_table) for i, p in enumerate(pairs)
            for k in range(a.seeds)]
    ns = a.single_seeds if a.single_seeds is not None else a.seeds
    singles = [(e, s, 1000 * i + 10 * j + k, a.off_table)
               for i, e in enumerate(effects + ["none"])
               for j, s in enumerate(SIZES) for k in range(ns)] if a.singles else []
    with ProcessPoolExecutor(a.workers) as ex:
        res, sres = [], []
        for r in ex.map(one_pair, jobs, chunksize=1):
            res.append(r)
            print(f"  {'+'.join(r['pair'])} seed {r['seed']} -> {'+'.join(r['named']) or 'none'}"
                  f"{_cdyn_text(r)}", file=sys.stderr, flush=True)
        for r in ex.map(one, singles, chunksize=1):
            sres.append(r)
            print(f"  {r['effect']} size {r['size']} seed {r['seed']} -> {r['named']}"
                  f"{_cdyn_text(r)}", file=sys.stderr, flush=True)
    right = [set(r["named"]) == set(r["pair"]) for r in res]
    either = [bool(set(r["named"]) & set(r["pair"])) for r in res]
    rows = []
    for p in pairs:
        rr = [r for r in res if r["pair"] == p]
        got = ["+".join(r["named"]) or "none" for r in rr]
        rows.append((p, sum(set(r["named"]) == set(p) for r in rr), len(rr), got))
    if a.markdown:
        print("| pair | right | named (each seed) |\n|---|---|---|")
        for p, k, n, got in rows:
            print(f"| {p[0]} + {p[1]} | {k}/{n} | {', '.join(got)} |")
    else:
        for p, k, n, got in rows:
            print(f"{p[0] + ' + ' + p[1]:<42}{k}/{n}  {', '.join(got)}")
    print(f"\npairs named right (both, either order): {np.mean(right):.1%} "
          f"({sum(right)}/{len(right)}); at least one of the two: {np.mean(either):.1%}")
    cdyn_summary("pairs named right", [r for r, k in zip(res, right) if k])
    if sres:
        ok = [r["named"] == r["effect"] for r in sres if r["effect"] != "none"]
        none = [r for r in sres if r["effect"] == "none"]
        print(f"singles named right: {np.mean(ok):.1%} ({sum(ok)}/{len(ok)}); false alarms "
              f"on clean drops: {sum(r['named'] != 'none' for r in none)}/{len(none)}")
        for r in sres:
            if r["named"] != r["effect"]:
                print(f"  wrong single: {r['effect']} size {r['size']} seed {r['seed']} -> "
                      f"{r['named']}")
        cdyn_summary("singles named right", [r for r in sres if r["named"] == r["effect"]
                                             and r["effect"] != "none"])
        cdyn_summary("clean drops", none)
    print(f"median diagnosis time {np.median([r['s'] for r in res + sres]):.1f} s")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--effects", default=",".join(k for k in EFFECTS if k != "magnus"))
    ap.add_argument("--pairs", action="store_true")
    ap.add_argument("--no-singles", dest="singles", action="store_false")
    ap.add_argument("--single-seeds", type=int, default=None)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--off-table", action="store_true")
    a = ap.parse_args()
    if a.pairs:
        pairs_main(a)
        return
    effects = a.effects.split(",")
    jobs = [(e, s, 1000 * i + 10 * j + k, a.off_table) for i, e in enumerate(effects)
            for j, s in enumerate(SIZES) for k in range(a.seeds)]
    with ProcessPoolExecutor(a.workers) as ex:
        res = list(ex.map(one, jobs))
    names = effects + sorted({r["named"] for r in res} - set(effects))
    print("named as (columns): " + ", ".join(f"{i}={n}" for i, n in enumerate(names)))
    print(f"{'truth':<20}" + "".join(f"{i:>4}" for i in range(len(names))))
    for e in effects:
        row = [sum(r["named"] == n for r in res if r["effect"] == e) for n in names]
        print(f"{e:<20}" + "".join(f"{c:>4}" for c in row))
    ok = [r["named"] == r["effect"] for r in res]
    none = [r for r in res if r["effect"] == "none"]
    print(f"\naccuracy {np.mean(ok):.1%} ({sum(ok)}/{len(ok)}); false alarms on none: "
          f"{sum(r['named'] != 'none' for r in none)}/{len(none)}; "
          f"missed (named none): {sum(r['named'] == 'none' and r['effect'] != 'none' for r in res)}")
    print(f"{'effect':<20}{'size_err max':>14}{'rms/noise max':>15}")
    for e in effects:
        rr = [r for r in res if r["effect"] == e and "size_err" in r]
        if rr:
            print(f"{e:<20}{max(r['size_err'] for r in rr):>14.3f}"
                  f"{max(r['rms_over_noise'] for r in rr):>15.2f}")
    wrong = [r for r in res if r["named"] != r["effect"]]
    for r in wrong:
        print(f"  wrong: {r['effect']} size {r['size']} seed {r['seed']} -> {r['named']}")
    cdyn_summary("named right", [r for r, k in zip(res, ok) if k])
    for r in res:
        print(f"  {r['effect']} size {r['size']} seed {r['seed']} -> {r['named']}{_cdyn_text(r)}")
    print(f"median diagnosis time {np.median([r['s'] for r in res]):.1f} s")


if __name__ == "__main__":
    main()
