"""Fusion accuracy on whole rendered drops, against the renderer's truth (issue 4's numbers).

    python benchmarks/fusion_accuracy.py [--out /tmp/annulus-fuse] [--cases clean,pose,missing]
        [--pose-cameras 0,1,2,3] [--defects random] [--seed 16] [--workers 2]

Renders drop 16's description with its effect replaced by none (the clean drop: all six
cameras, about 4500 frames, several minutes), tracks every clip and fuses them. Then:

- pose: camera_pose_error with deg = 1 for each camera index given; only that camera is
  rendered again (the effect changes nothing else, frame for frame), the other clips are
  copied from the clean render;
- missing: the clean drop without mitchel10; without side154; with milliken10 cut at 5 s.

Prints for each case: the fused alpha_t RMS for t >= 2 s (<= 0.06 deg), the speed error at
both stations and along the track (<= 0.3 %), x(t) (<= 0.5 ft), the precession rate
(<= 0.3 %), Eq. (2)'s C_malpha against truth (<= 3 %), which cameras were used, and the
flagged camera's bias. A render is reused when its manifest exists.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import time
from dataclasses import replace
from pathlib import Path

from annulus.footage.manifest import read_manifest, write_manifest
from annulus.fuse.fuse import bias_report
from annulus.physics.effects import resolve_params
from annulus.pipeline.drop import fuse_drop
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.scene import TOP_ORDER
from annulus.synth.truth import fused_errors

ROOT = Path(__file__).resolve().parents[1]
ALL = ["side356", "side154", *TOP_ORDER]


def _render(desc, out: Path, cams, workers) -> None:
    if (out / "manifest.toml").exists():
        return
    t0 = time.time()
    render_drop(plan_drop(desc, cams), out, workers=workers, progress=False)
    print(f"rendered {out.name}: {', '.join(cams)} in {time.time() - t0:.0f} s", flush=True)


def _copy_from(clean: Path, out: Path, skip: set[str]) -> None:
    """The clean render's clips and truth into out (except `skip`), and its manifest."""
    for p in ALL:
        if p in skip or (out / "clips" / p).exists():
            continue
        shutil.copytree(clean / "clips" / p, out / "clips" / p)
        for ext in ("csv", "toml"):
            shutil.copy(clean / "truth" / f"{p}.{ext}", out / "truth" / f"{p}.{ext}")
    shutil.copy(clean / "manifest.toml", out / "manifest.toml")


def _variant(clean: Path, out: Path, drop=(), cut: dict | None = None) -> Path:
    """A copy of the clean drop without some clips or with clips cut at a time."""
    import pandas as pd

    if out.exists():
        shutil.rmtree(out)
    (out / "truth").mkdir(parents=True)
    _copy_from(clean, out, set(drop))
    shutil.copy(clean / "truth" / "trajectory.csv", out / "truth" / "trajectory.csv")
    m = read_manifest(out / "manifest.toml", check_clips=False)
    m = replace(m, top=tuple(c for c in m.top if Path(c).name not in drop),
                side=tuple(c for c in m.side if Path(c).name not in drop))
    write_manifest(out / "manifest.toml", m)
    for p, t1 in (cut or {}).items():
        truth = pd.read_csv(out / "truth" / f"{p}.csv")
        for k in truth.frame[truth.t_s > t1]:
            (out / "clips" / p / f"frame_{int(k):06d}.png").unlink(missing_ok=True)
    return out


def _report(name: str, fd, truth: Path, cma: float) -> dict:
    c = fused_errors(fd, truth, cma)
    st = {p: round(v["fit_speed_err_pct"], 4) for p, v in c.get("stations", {}).items()}
    stn = {p: round(v["station_speed_err_pct"], 4) for p, v in c.get("stations", {}).items()}
    flagged = {p: b["consensus"] for p, b in fd.bias.items()
               if b.get("consensus", {}).get("excluded")}
    print(f"\n== {name}")
    print(f"alpha_t RMS (t >= 2 s) {c['alpha_rms_deg']:.4f} deg (max {c['alpha_max_err_deg']:.3f})"
          f", phase RMS {c['phase_rms_deg']:.3f} deg")
    print(f"speed: fit at stations {st} %, stations alone {stn} %, along the track max "
          f"{c.get('speed_max_err_pct', math.nan):.4f} %; x(t) max {c.get('x_max_err_ft', math.nan):.3f} ft")
    if "precession_err_pct" in c:
        print(f"precession {c['precession_rps']:.5f} rps (err {c['precession_err_pct']:+.4f} %), "
              f"phi2' {fd.paper.phi2_rad_ft:.5f} rad/ft, p {c['roll_rps']:.5f} rps "
              f"(err {c['roll_err_pct']:+.4f} %), C_malpha Eq. 2 {c['cmalpha_eq2']:.4f} "
              f"(err {c['cmalpha_err_pct']:+.2f} %; the paper's way {c['cmalpha_paper_way_err_pct']:+.2f} %)")
    print(f"used: {json.dumps({k: v for k, v in fd.used.items() if k != 'coverage_s'})}")
    for p, b in flagged.items():
        print(f"flagged {p}: offset {b['offset_deg']:.3f} deg at az {b['offset_az_deg']:.0f} deg,"
              f" {b['significance']:.0f} sigma")
    for n in fd.notes:
        print(f"  note: {n}")
    return c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="/tmp/annulus-fuse")
    ap.add_argument("--cases", default="clean,pose,missing")
    ap.add_argument("--pose-cameras", default="0,1,2,3")
    ap.add_argument("--defects", default="random", choices=["random", "max", "none"])
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    out = Path(a.out)
    desc = load_description(ROOT / "pipelines" / "drop16.toml")
    desc = replace(desc, effect="none", effect_params=(), seed=a.seed).with_film(
        defects=a.defects)
    cma = desc.Cmalpha if desc.Cmalpha is not None else desc.model.Cmalpha
    clean = out / "clean"
    _render(desc, clean, ALL, a.workers)
    cases = a.cases.split(",")
    results = {}
    if "clean" in cases:
        t0 = time.time()
        fd = fuse_drop(clean / "manifest.toml", workers=a.workers)
        print(f"tracked and fused the clean drop in {time.time() - t0:.0f} s")
        results["clean"] = _report("clean drop", fd, clean / "truth", cma)
        (out / "clean_bias.json").write_text(json.dumps(bias_report(fd), indent=1,
                                                        default=float))
    if "pose" in cases:
        for i in (int(x) for x in a.pose_cameras.split(",")):
            cam = TOP_ORDER[i]
            params = resolve_params("camera_pose_error",
                                    {"deg": 1.0, "camera_index": i, "az_deg": 30.0 + 70 * i})
            d = replace(desc, effect="camera_pose_error",
                        effect_params=tuple(sorted(params.items())))
            po = out / f"pose{i}"
            if not (po / "manifest.toml").exists():
                render_drop(plan_drop(d, [cam]), po, workers=a.workers, progress=False)
                _copy_from(clean, po, {cam})
                shutil.copy(clean / "truth" / "trajectory.csv", po / "truth" / "trajectory.csv")
            fd = fuse_drop(po / "manifest.toml", workers=a.workers)
            results[f"pose{i}"] = _report(f"pose error 1 deg on {cam}", fd, po / "truth", cma)
    if "missing" in cases:
        for name, kw in (("no mitchel10", {"drop": ("mitchel10",)}),
                         ("no side154", {"drop": ("side154",)}),
                         ("milliken10 cut at 5 s", {"cut": {"milliken10": 5.0}})):
            v = _variant(clean, out / name.replace(" ", "_"), **kw)
            fd = fuse_drop(v / "manifest.toml", workers=a.workers)
            results[name] = _report(name, fd, v / "truth", cma)
    (out / "results.json").write_text(json.dumps(results, indent=1, default=float))


if __name__ == "__main__":
    main()
