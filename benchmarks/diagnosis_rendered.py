"""The diagnosis from rendered footage, every kind of drop: one effect (the cases of
tests/test_diagnose_rendered.py), two effects at once, clean drops whose release leaves a
transverse rate of 0.01-0.04 rad/s, clean drops whose body is off the models table, and a
nonlinear_damping drop's limit cycle. Two top cameras, random film defects; each case is
rendered if missing, tracked, fused and diagnosed from the fused drop alone (the truth is
read here, from the description).

Prints per case: the truth's effects and what was named, each named effect's size against
the truth's, the final model's RMS over the fused noise floor, its C_dyn +- sigma against the
truth (within 0.01, and z = error / sigma), and for nonlinear_damping the predicted limit
cycle against the truth model run on at terminal speed.

    python benchmarks/diagnosis_rendered.py [--work /tmp/annulus-diag-rendered]
        [--cases a,b,...] [--render-only]
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from pathlib import Path

from annulus.diagnose import diagnose
from annulus.diagnose.inputs import from_fused
from annulus.physics.effects import EFFECTS
from annulus.pipeline.drop import fuse_drop
from annulus.synth.description import description_from_dict
from annulus.synth.drop import plan_drop, render_drop
from annulus.world.registry import model

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_diagnose_rendered import CAMERAS, CASES, WINDOW


def _case(effects: dict, mid: str = "model1", roll: float = 1.3, seed: int = 5,
          cdyn: float = -0.10, rate: float = 0.0, coeff: dict | None = None,
          window=WINDOW) -> dict:
    d = {"drop": {"id": "diag", "model": mid, "roll_rps": roll, "seed": seed},
         "coefficients": {"Cdyn": cdyn, **(coeff or {})},
         "release": {"alpha0_deg": 4.0, "transverse_rate_rad_s": rate, "transverse_az_deg": 130.0},
         "film": {"defects": "random", "bit_depth": 8}}
    for key, (name, params) in zip(("effect", "effect2"), effects.items()):
        d[key] = {"name": name, "params": params}
    return {"desc": d, "window": window}


def _off(mid: str, f_cl: float, f_cd: float, f_cm: float) -> dict:
    m = model(mid)
    return {"CLalpha": m.CLalpha * f_cl, "CD": m.CD * f_cd, "Cmalpha": m.Cmalpha * f_cm}


ALL = {e: _case({} if e == "none" else {e: p}) for e, (p, _, _) in CASES.items()}
ALL.update({
    "release_0.01": _case({}, seed=21, rate=0.01),
    "release_0.04": _case({}, "cone70", 1.32, seed=22, rate=0.04),
    "off_table_low": _case({}, "model3", 1.32, seed=23, rate=0.02,
                           coeff=_off("model3", 0.73, 1.04, 0.93)),
    "off_table_high": _case({}, "model1", 1.30, seed=24, rate=0.03,
                            coeff=_off("model1", 1.27, 0.96, 1.06)),
    "air_current+roll_decay": _case({"air_current": {"speed_fps": 2.0, "az_deg": 200.0},
                                     "roll_decay": {"fraction": 0.3}}, seed=25, rate=0.02),
    "light_offset+air_current": _case({"light_offset": {"offset_in": 0.15, "az_deg": 40.0},
                                       "air_current": {"speed_fps": 1.5, "az_deg": 100.0}},
                                      seed=26, rate=0.02),
    "aero_trim+roll_decay": _case({"aero_trim": {"trim_deg": 2.5, "az_deg": 70.0},
                                   "roll_decay": {"fraction": 0.25}}, seed=27, rate=0.02),
    "mass_asymmetry+air_current": _case({"mass_asymmetry": {"tilt_deg": 0.6, "az_deg": 30.0},
                                         "air_current": {"speed_fps": 2.0, "az_deg": 300.0}},
                                        seed=28, rate=0.02),
    "nonlinear_damping": _case({"nonlinear_damping": {"limit_cycle_deg": 10.0}}, seed=29,
                               cdyn=-0.03, rate=0.02, window=(2.0, 8.0)),
})


def render(name: str, work: Path) -> Path:
    out = work / name
    if not (out / "manifest.toml").is_file():
        c = ALL[name]
        render_drop(plan_drop(description_from_dict(c["desc"]), CAMERAS, c["window"]), out,
                    workers=2, progress=False)
    return out / "manifest.toml"


def fused(name: str, work: Path):
    """The case's fused drop, kept beside its clips (fusion is the slow part of a re-run)."""
    cache = work / name / "fused.pickle"
    if cache.is_file():
        return pickle.loads(cache.read_bytes())
    fd = fuse_drop(render(name, work), workers=2, progress=False)
    cache.write_bytes(pickle.dumps(fd))
    return fd


def run(name: str, work: Path) -> dict:
    from annulus.diagnose.limit import settled_amplitude_deg

    c = ALL[name]
    desc = description_from_dict(c["desc"])
    fd = fused(name, work)
    d = diagnose(from_fused(fd, desc.model))
    truth = [e for e in (desc.effect, desc.effect2) if e != "none"]
    fit = d.extended.fit if d.extended is not None and d.extended.fit is not None \
        else d.baseline
    cd, sd = fit.cdyn
    sizes = {}
    for e in truth:
        k = EFFECTS[e].size_param
        want = desc.params_of(e).get(k)
        ext = d.extended.size if d.extended is not None else {}
        got = ext.get(k) if len(d.named_causes) == 1 else ext.get(f"{e}.{k}")
        sizes[e] = (got, want)
    out = {"case": name, "truth": truth or ["none"], "named": list(d.named_causes) or ["none"],
           "sizes": sizes, "rms_over_floor": fit.rms_deg / d.noise_floor_deg,
           "C_dyn": cd, "C_dyn_sigma": sd, "C_dyn_truth": desc.Cdyn,
           "aero": d.aero, "notes": list(d.notes)}
    if "nonlinear_damping" in truth:
        out["limit_truth_deg"] = settled_amplitude_deg(desc.sim_params())
        out["limit_cycle"] = d.limit_cycle
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", default="/tmp/annulus-diag-rendered")
    ap.add_argument("--cases", default=",".join(ALL))
    ap.add_argument("--render-only", action="store_true")
    a = ap.parse_args()
    work = Path(a.work)
    names = a.cases.split(",")
    if a.render_only:
        for n in names:
            render(n, work)
            print(f"rendered {n}", flush=True)
        return
    print(f"{'case':<28}{'named':<30}{'rms/floor':>10}{'C_dyn':>9}{'+-':>7}{'truth':>7}"
          f"{'|err|<=0.01':>12}{'z':>6}  sizes (got/truth)")
    for n in names:
        r = run(n, work)
        err = r["C_dyn"] - r["C_dyn_truth"]
        z = err / r["C_dyn_sigma"] if r["C_dyn_sigma"] else float("nan")
        sz = ", ".join(f"{e} {g:.3g}/{w:.3g}" if g is not None else f"{e} -/{w:.3g}"
                       for e, (g, w) in r["sizes"].items())
        print(f"{n:<28}{'+'.join(r['named']):<30}{r['rms_over_floor']:>10.2f}"
              f"{r['C_dyn']:>9.4f}{r['C_dyn_sigma']:>7.4f}{r['C_dyn_truth']:>7.3f}"
              f"{abs(err) <= 0.01!s:>12}{z:>6.1f}  {sz}", flush=True)
        if "limit_truth_deg" in r:
            lc = r["limit_cycle"] or {}
            print(f"{'':<28}limit cycle: predicted {lc.get('amplitude_deg', float('nan')):.2f}"
                  f" +- {lc.get('sigma_deg', float('nan')):.2f} deg (6-DOF run on "
                  f"{lc.get('amplitude_deg_6dof', float('nan')):.2f}), truth run on "
                  f"{r['limit_truth_deg']:.2f} deg", flush=True)
        print(f"{'':<28}{json.dumps({'aero': r['aero'], 'notes': r['notes']})}",
              file=sys.stderr)


if __name__ == "__main__":
    main()
