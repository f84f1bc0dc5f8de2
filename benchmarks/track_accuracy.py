"""Tracker accuracy against the renderer's truth, by camera and by range bin.

    python benchmarks/track_accuracy.py [--defects random|max|none] [--window 2:8.4]
        [--cameras mitchel10,mitchel6,...] [--out /tmp/annulus-acc] [--effect NAME] [--reuse]
        [--model ID] [--roll-rps P] [--seed N]

Renders drop 16's description (effect replaced by --effect, default none; model and roll rate
by --model and --roll-rps) for the cameras and window, tracks each clip, and prints the errors
issue 3 bounds: alpha_t RMS (10-in <= 0.10 deg, 6-in <= 0.18 deg), phase RMS where alpha_t >= 3
deg (<= 2 deg), range (<= 0.5%), roll rate (<= 0.2%), frame time (release <= 2 ms). Beside them,
how honest the sigmas are (issue 20: RMS of error / sigma, fraction within 1 sigma): each
track alone (`*_z_rms` rows of the first table: what one clip can show), and, with two or more
top cameras, each camera as annulus-drop writes it (calibrated against the others) and the
fused track (second table).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import pandas as pd

from annulus.footage.sidecar import read_sidecar
from annulus.fuse.fuse import fuse_tracks
from annulus.pipeline.drop import track_clip
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.truth import fused_honesty, sigma_honesty, track_errors
from annulus.world.registry import model

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--defects", default="random", choices=["random", "max", "none"])
    p.add_argument("--window", default="2:8.4")
    p.add_argument("--cameras", default="mitchel10,milliken10,mitchel6,milliken6")
    p.add_argument("--effect", default="none")
    p.add_argument("--seed", type=int, default=16)
    p.add_argument("--model", default=None, help="model id (default: drop 16's)")
    p.add_argument("--roll-rps", type=float, default=None)
    p.add_argument("--out", default="/tmp/annulus-acc")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--reuse", action="store_true",
                   help="track the render already in --out (made with the same arguments)")
    a = p.parse_args()
    desc = load_description(ROOT / "pipelines" / "drop16.toml")
    desc = replace(desc, effect=a.effect, effect_params=(), seed=a.seed).with_film(
        defects=a.defects)
    if a.model:
        desc = replace(desc, model=model(a.model))
    if a.roll_rps:
        desc = replace(desc, roll_rps=a.roll_rps, nominal_roll_rps=a.roll_rps)
    t0, t1 = (float(x) for x in a.window.split(":"))
    cams = a.cameras.split(",")
    out = Path(a.out)
    start = time.time()
    if not (a.reuse and (out / "manifest.toml").exists()):
        render_drop(plan_drop(desc, cams, (t0, t1)), out, workers=a.workers, progress=False)
    print(f"rendered {len(cams)} cameras, window {t0}-{t1} s, defects {a.defects} "
          f"in {time.time() - start:.0f} s")
    rows, tracks = [], {}
    traj = pd.read_csv(out / "truth" / "trajectory.csv")
    for cam in cams:
        clip = out / "clips" / cam
        res, _ = track_clip(clip, read_sidecar(clip), desc.model, workers=a.workers,
                            progress=False)
        tracks[cam] = res
        truth = pd.read_csv(out / "truth" / f"{cam}.csv")
        c = track_errors(res.table, truth)
        h = sigma_honesty(res.table, truth, traj, t_min=t0)
        rows.append({"camera": cam, **{k: v for k, v in c.items() if k != "alpha_rms_by_range"},
                     **{k: v for k, v in h.items() if "z_rms" in k or "1sigma" in k},
                     "base_px_rms": h["base_px_rms"], "cg_rms_in": h["cg_rms_in"]})
        print(f"{cam}: " + ", ".join(f"{k} {v[1]:.3f} deg (n={v[0]})"
                                     for k, v in c["alpha_rms_by_range"].items()))
    pd.set_option("display.width", 200)
    print(pd.DataFrame(rows).set_index("camera").round(4).T.to_string())
    if len(tracks) >= 2:
        fd = fuse_tracks(tracks, desc.model, 466.0, 0.00227)
        cal = {cam: sigma_honesty(fd.cameras[cam].table,
                                  pd.read_csv(out / "truth" / f"{cam}.csv"), traj, t_min=t0)
               for cam in cams}
        cal["fused"] = fused_honesty(fd, out / "truth", t_min=t0)
        df = pd.DataFrame(cal)
        df = df.loc[[i for i in df.index if "z_rms" in i or "1sigma" in i]]
        print("\nsigmas as annulus-drop writes them (calibrated against the other cameras; "
              "honest: z_rms 0.7-1.4, in_1sigma 0.55-0.80):")
        print(df.round(3).to_string())


if __name__ == "__main__":
    main()
