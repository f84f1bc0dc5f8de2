"""The side reader against footage that differs from its own model (issue 14, the fall
channel): station speed and c.g. height against the renderer's truth.

    python benchmarks/side_accuracy.py [--cases 6] [--seed 100] [--cameras side356,side154]
        [--model model3] [--span 1.0] [--lateral-error-ft 0] [--axis-error-deg 0]

Each case is drop 16's description (effect none, random film defects) with its own seed (the
cameras' poses, clocks and defects change with it) and, except case 0 (the project's own
footage), a `SideLook` drawn from what WORLD.md leaves open: the outline's base radius, nose
radius, nose-to-base length and rounded edge each within +-0.02 in and the cone's half angle
within +-0.02 in over its slant, a different edge profile (a gamma on the coverage, and in
the odd cases a logistic ramp in the distance to the outline), a lens blur of 0.6-1.2 px,
the wall's texture at 0.5-1 of the renderer's and (half the cases) the vignetting fixed to
the scan; motion blur always.

Only the side camera's pass is rendered (frames in memory, nothing written), read with the
tracker's own per-frame reader (`annulus.track.side.measure.measure_side`, gate weave included,
the reference being the first release-segment frame), placed with the true lateral position
and axis (what fusion hands the side reader) at the true time stamps, and fitted by
`annulus.track.side.silhouette.station`. Prints per case and camera the station speed error (%), the
height error at the station and the largest height error over the pass (ft), the same from
the silhouette's edges (z_edge_ft), and the fusion's fall model (`annulus.fuse.trajectory`)
fitted through the two stations alone: its speed at the stations and x(t) from 0.5 s to the
net against the truth. Then the RMS over the perturbed cases and over the own one.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from annulus.fuse.trajectory import distance, fit_trajectory, speed
from annulus.geometry.camera import Camera
from annulus.physics.rigid import axis_angle_matrix
from annulus.synth.description import load_description
from annulus.synth.drop import ClipRenderer, plan_drop, side_view_interval
from annulus.synth.scene import SideLook
from annulus.track.side.measure import measure_side
from annulus.track.side.silhouette import side_geometry, sight_normal, station
from annulus.track.weave import reference
from annulus.world.registry import WORLD
from annulus.world.registry import model as get_model

ROOT = Path(__file__).resolve().parents[1]
TOL_IN = 0.02


def draw_look(rng: np.random.Generator, mdl, soft_edge: bool) -> SideLook:
    """A SideLook within a careful machinist's tolerance and WORLD.md's blur range; with
    `soft_edge` the edge is a logistic ramp of scale 0.15-0.6 px."""
    slant = (mdl.d_in / 2 - 1.75) / math.sin(math.radians(mdl.half_angle_deg))
    u = lambda: float(rng.uniform(-TOL_IN, TOL_IN))
    soft = float(rng.uniform(0.15, 0.6)) if soft_edge else 0.0
    return SideLook(base_radius_in=u(), nose_radius_in=u(), nose_to_base_in=u(),
                    edge_radius_in=u() if mdl.edge_radius_in > 0 else abs(u()),
                    half_angle_deg=math.degrees(u() / slant), edge_soft_px=soft,
                    edge_gamma=float(np.exp(rng.uniform(-0.35, 0.35))),
                    lens_sigma_px=float(rng.uniform(0.6, 1.2)),
                    wall_texture=float(rng.uniform(0.5, 1.0)),
                    vignette_after_weave=bool(rng.uniform() < 0.5))


def run_pass(desc, profile: str, span: float | None = None):
    """Render and read one side camera's pass. Returns (table, truth trajectory, plan)."""
    plan0 = plan_drop(desc, [profile])
    iv = side_view_interval(plan0.cameras[0].true, plan0.body)
    if iv is None:
        raise RuntimeError(f"{profile} never sees the model")
    mid = 0.5 * (iv[0] + iv[1])
    half = 0.5 * (iv[1] - iv[0]) * (1.0 if span is None else span)
    plan = plan_drop(desc, [profile], (mid - half, mid + half))
    cp = plan.cameras[0]
    cr = ClipRenderer(cp, plan.body, desc)
    intr = cp.stated.intrinsics
    img0, _ = cr.frame(int(cp.release_frames[0]))
    ref = reference(img0.astype(np.float32), intr.picture_columns, intr.principal_point_px,
                    texture="wall")
    rows, prior = [], None
    for k in cp.frames[len(cp.release_frames):]:
        img, tr = cr.frame(int(k))
        if img is None or tr["damaged"]:
            continue
        # the weave's search starts from the frame before's, as the tracker's does
        cols, status = measure_side(img.astype(np.float32), intr.picture_columns, ref,
                                    intr.principal_point_px, prior)
        prior = (cols["weave_dx_px"], cols["weave_dy_px"], cols["weave_deg"])
        rows.append({"frame": int(k), "t_s": tr["t_s"], "status": status, **cols})
    return pd.DataFrame(rows), plan


def score(table: pd.DataFrame, plan, desc, lateral_error_ft: float = 0.0,
          axis_error_deg: float = 0.0) -> dict:
    cp = plan.cameras[0]
    sim = plan.body.traj
    t = np.arange(0.0, sim.t_net_s, 0.002)
    r, v, _, _ = sim.states_at(t)
    cam = Camera.from_spec(cp.stated)
    off = lateral_error_ft * sight_normal(cam)[:2]

    def lateral(tt):
        return (float(np.interp(tt, t, r[:, 0])) + off[0],
                float(np.interp(tt, t, r[:, 1])) + off[1])

    # an axis error: turned toward the camera about the horizontal across the line of sight
    n = sight_normal(cam)
    turn = axis_angle_matrix(np.array([-n[1], n[0], 0.0]), math.radians(axis_error_deg))

    def axis(tt):
        return turn @ sim.states_at(np.array([tt]))[2][0][:, 0]

    g = side_geometry(table, cam, desc.model, cp.stated.intrinsics.picture_columns,
                      lateral, axis)
    st = station(g, cp.profile)
    ok = g[g.status == "ok"]
    ez = ok.z_ft.to_numpy() - np.interp(ok.t_s, t, r[:, 2])
    speed = np.linalg.norm(v, axis=1)
    vt = float(np.interp(st.t_s, t, speed))
    # the same from the silhouette's edges (z_edge_ft) instead of its centroid
    ge = g.assign(z_ft=g.z_edge_ft)
    ste = station(ge, cp.profile)
    oke = ge[(ge.status == "ok") & np.isfinite(ge.z_ft)]
    eze = oke.z_ft.to_numpy() - np.interp(oke.t_s, t, r[:, 2])
    vte = float(np.interp(ste.t_s, t, speed))
    return {"speed_err_pct": 100 * (st.speed_fps / vt - 1),
            "sigma_pct": 100 * st.sigma_speed_fps / vt,
            "z_station_err_ft": st.z_ft - float(np.interp(st.t_s, t, r[:, 2])),
            "z_max_err_ft": float(np.max(np.abs(ez))), "n_ok": len(ok),
            "edge_speed_err_pct": 100 * (ste.speed_fps / vte - 1),
            "edge_sigma_pct": 100 * ste.sigma_speed_fps / vte,
            "edge_z_max_err_ft": float(np.max(np.abs(eze))),
            "edge_z_mean_err_ft": float(np.mean(eze)), "station": st, "edge_station": ste}


def fall_fit(stations: list, traj) -> tuple[list[float], float]:
    """The fusion's fall model (`annulus.fuse.trajectory`) through the stations alone: its
    speed error at each station (%) and the largest error of x(t) from 0.5 s to the net."""
    fit = fit_trajectory(stations, [], WORLD.release_point_ft[2])
    out = []
    for st in stations:
        _, v, _, _ = traj.states_at(np.array([st.t_s]))
        out.append(100 * (float(speed(st.t_s, fit.vt_fps, fit.t0_s)) / np.linalg.norm(v[0]) - 1))
    t = np.arange(0.5, traj.t_net_s, 0.01)
    z = traj.states_at(t)[0][:, 2]
    x = distance(t, fit.vt_fps, fit.t0_s)
    return out, float(np.max(np.abs(x - (WORLD.release_point_ft[2] - z))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=6)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--cameras", default="side356,side154")
    ap.add_argument("--model", default="model3")
    ap.add_argument("--span", type=float, default=1.0,
                    help="fraction of the pass rendered, about its middle")
    ap.add_argument("--lateral-error-ft", type=float, default=0.0,
                    help="move the plane the c.g. is placed in by this much along the line "
                         "of sight (a lateral position from the top cameras that far off)")
    ap.add_argument("--axis-error-deg", type=float, default=0.0,
                    help="turn the axis the c.g. is placed with toward the camera by this much")
    a = ap.parse_args()
    base = load_description(ROOT / "pipelines" / "drop16.toml")
    base = replace(base, effect="none", effect_params=(), model=get_model(a.model))
    rng = np.random.default_rng(a.seed)
    res = {"own": [], "perturbed": []}
    fits = {"own": [], "perturbed": []}
    for i in range(a.cases):
        look = None if i == 0 else draw_look(rng, base.model, i % 2 == 1)
        desc = replace(base, seed=a.seed + i, side_look=look)
        sts = []
        for p in a.cameras.split(","):
            t0 = time.time()
            table, plan = run_pass(desc, p, a.span)
            s = score(table, plan, desc, a.lateral_error_ft, a.axis_error_deg)
            res["own" if look is None else "perturbed"].append(s)
            sts.append(s)
            print(f"case {i} {p}: speed {s['speed_err_pct']:+.4f} % (sigma "
                  f"{s['sigma_pct']:.4f}), z at station {s['z_station_err_ft']:+.4f} ft, "
                  f"z max {s['z_max_err_ft']:.4f} ft, {s['n_ok']} frames, "
                  f"{time.time() - t0:.0f} s; edges: speed {s['edge_speed_err_pct']:+.4f} % "
                  f"(sigma {s['edge_sigma_pct']:.4f}), z mean "
                  f"{s['edge_z_mean_err_ft']:+.4f} max {s['edge_z_max_err_ft']:.4f} ft",
                  flush=True)
        if look is not None:
            print(f"  look: {look}")
        if len(sts) > 1:
            f = fall_fit([x["station"] for x in sts], plan.body.traj)
            fe = fall_fit([x["edge_station"] for x in sts], plan.body.traj)
            fits["own" if look is None else "perturbed"].append((f, fe))
            print(f"  fall fit through the stations: speed at them {np.round(f[0], 4)} %, "
                  f"x(t) max {f[1]:.3f} ft; from the edges {np.round(fe[0], 4)} %, "
                  f"{fe[1]:.3f} ft", flush=True)
    for k, v in res.items():
        if v:
            e = np.array([s["speed_err_pct"] for s in v])
            z = max(s["z_max_err_ft"] for s in v)
            print(f"{k}: speed RMS {np.sqrt(np.mean(e ** 2)):.4f} % over {len(e)} passes "
                  f"(max {np.max(np.abs(e)):.4f} %), z max {z:.4f} ft")
            e = np.array([s["edge_speed_err_pct"] for s in v])
            z = max(s["edge_z_max_err_ft"] for s in v)
            print(f"{k}, from the edges: speed RMS {np.sqrt(np.mean(e ** 2)):.4f} % "
                  f"(max {np.max(np.abs(e)):.4f} %), z max {z:.4f} ft")
        if fits[k]:
            for j, name in ((0, "centroid"), (1, "edges")):
                e = np.concatenate([f[j][0] for f in fits[k]])
                x = max(f[j][1] for f in fits[k])
                print(f"{k}, fall fit through the stations ({name}): speed RMS "
                      f"{np.sqrt(np.mean(e ** 2)):.4f} % over {len(e)} stations, x(t) max "
                      f"{x:.3f} ft")


if __name__ == "__main__":
    main()
