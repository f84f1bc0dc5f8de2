"""One track of the drop from all six cameras.

Stages (each takes the previous one's tables):

1. Each clip is tracked on its own clock (`annulus.track.run.track_clip`): release = 0 from
   its own release lamp, frame times from its timing lamp. The clocks are checked against
   each other through the c.g. heights and a whole-period offset (a lamp not seen) taken
   out (`fuse.timeline`).
2. Top cameras (`fuse.overhead`): per-frame axis (gnomonic tilt) and c.g. samples (`fuse.axes`), fitted
   locally onto a 100-Hz grid; each camera checked against the others' median and an
   offset camera excluded (`fuse.consensus`); the rest combined by inverse variance with
   outlier rejection. The c.g.'s lateral path is a local quadratic through all kept cameras'
   c.g. positions, which gives the lateral velocity.
3. Side cameras: each frame's c.g. is placed again, now in the vertical plane through the
   fused lateral position and with the fused axis (`annulus.track.side.silhouette.side_geometry`), and
   the pass gives the station's height and speed (`annulus.track.side.silhouette.station`).
4. Speed and distance: the drag model through the stations, the top cameras' heights and the
   release height (`fuse.trajectory`).
5. alpha_t and phase of the fused axis against the fused flight path (lateral velocity from
   step 2, speed from step 4); roll as the circular mean of the cameras' roll angles, p from
   its slope; the paper's quantities (`fuse.paper`).

`fuse_tracks` starts from tracked clips; `annulus.pipeline.drop.fuse_drop(manifest)` tracks
them first.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from annulus.footage.atomic import write_text
from annulus.fuse.overhead import FUSED_COLUMNS, fused_table, overhead_stage
from annulus.fuse.paper import PaperQuantities, paper_quantities
from annulus.fuse.stations import side_stations
from annulus.fuse.timeline import check_clocks
from annulus.fuse.trajectory import HeightTrack, TrajectoryFit, fit_trajectory
from annulus.track.run import ClipTrack
from annulus.track.side.silhouette import Station
from annulus.world.registry import Model

CUT_SHORT_S = 0.1  # a camera whose data end this much before the others' is reported


@dataclass(frozen=True)
class FusedDrop:
    """Everything fusion made of one drop.

    Attributes
    ----------
    table : DataFrame
        `FUSED_COLUMNS` on the grid, plus tilt_x/tilt_y (rad), vx_fps/vy_fps, z_ft.
    trajectory : TrajectoryFit
    cameras : dict of ClipTrack
        The tracked clips (side tables re-placed with the fused lateral position and axis).
    stations : dict of Station
    bias : dict
        Per camera (JSON-ready): kind; clock (rate, release lamp, the cross-camera check);
        consensus (tilt offset against the others, its significance, excluded and why);
        trajectory (height or station residuals); station; used; flagged (excluded,
        disagreeing, or its clock moved or off).
    paper : PaperQuantities or None
    used : dict
        Which cameras each product used.
    notes : tuple of str
    cg_corr_s : float
        Correlation time (s) of the c.g. path's errors, measured between the cameras
        (`fuse.calibrate.correlation_time_s`); the fit whitens the path's residuals over it.
    """

    table: pd.DataFrame
    trajectory: TrajectoryFit | None
    cameras: dict[str, ClipTrack]
    stations: dict[str, Station]
    bias: dict[str, dict]
    paper: PaperQuantities | None
    used: dict[str, list[str]]
    notes: tuple[str, ...] = field(default=())
    cg_corr_s: float = float("nan")


def _clock_report(ct: ClipTrack) -> dict:
    c = ct.clock
    if c is None:
        return {"clock": "none (nominal rate, t = 0 unknown)"}
    return {"fps": round(c.fps, 5), "sigma_fps": c.sigma_fps, "n_pulses": c.n_pulses,
            "release_lamp_ms": round(1e3 * c.release_lamp_t_s, 3)
            if math.isfinite(c.release_lamp_t_s) else None,
            "sigma_tau_ms": round(1e3 * c.sigma_tau_s, 4)}


def fuse_tracks(tracks: dict[str, ClipTrack], model: Model, release_height_ft: float,
                density: float, paper_from_s: float = 3.0,
                notes: list[str] | None = None) -> FusedDrop:
    """Fuse tracked clips (keyed by profile) into one track of the drop."""
    notes = list(notes or [])
    for p, c in tracks.items():
        notes += [f"{p}: {n}" for n in c.notes]
    tracks, clocks = check_clocks(tracks, model)
    notes += [f"{p}: {c.note}" for p, c in clocks.items() if c.shift_s != 0.0]
    top = {p: c for p, c in tracks.items() if c.spec.kind == "top"}
    side = {p: c for p, c in tracks.items() if c.spec.kind == "side"}
    ts = overhead_stage(top, model, notes)
    if ts is None:
        notes.append("no top camera with usable frames: no attitude")
    factors: dict[str, dict] = {}
    if ts is not None:
        top, factors = ts["tracks"], ts["sigma_factors"]
    stations, side_tracks = side_stations(side, model, ts, notes)
    heights = []
    if ts is not None:
        for p in ts["kept"]:
            s = ts["samples"][p]
            heights.append(HeightTrack(p, s.t_s.to_numpy(), s.cg_z.to_numpy(),
                                       float(top[p].spec.pose.position_ft[2])))
    traj = None
    if stations or heights:
        traj = fit_trajectory(list(stations.values()), heights, release_height_ft,
                              model.terminal_speed_fps(density))
        notes += list(traj.notes)
    else:
        notes.append("nothing to fit speed and distance to")
    table = fused_table(ts, traj)
    paper = paper_quantities(table, model, density, paper_from_s) if ts is not None else None
    if paper is None and ts is not None:
        notes.append(f"too little attitude after {paper_from_s} s for the paper's rates")
    bias: dict[str, dict] = {}
    for p, c in tracks.items():
        b: dict = {"kind": c.spec.kind, "clock": _clock_report(c)}
        if p in clocks:
            b["clock"]["check"] = clocks[p].as_dict()
        if ts is not None and p in ts["bias"]:
            b["consensus"] = ts["bias"][p].as_dict()
            b["noise_scale"] = round(ts["scales"][p], 3)
        if p in factors:
            b["sigma_factors"] = factors[p]
        if traj is not None and p in traj.residuals:
            b["trajectory"] = traj.residuals[p]
        if p in stations:
            b["station"] = {k: (round(v, 6) if isinstance(v, float) else v)
                            for k, v in stations[p].__dict__.items()}
        b["used"] = (p in stations) if c.spec.kind == "side" else (
            ts is not None and p in ts["kept"])
        cons = b.get("consensus", {})
        b["flagged"] = bool(cons.get("excluded") or cons.get("reason")
                            or (p in clocks and clocks[p].note != "agrees"
                                and not clocks[p].note.startswith("not checked")))
        bias[p] = b
    used = {"attitude": list(ts["kept"]) if ts else [],
            "lateral_path": list(ts["kept"]) if ts else [],
            "stations": list(stations), "heights": [h.profile for h in heights],
            "excluded": [p for p, b in (ts["bias"] if ts else {}).items() if b.excluded],
            "missing": []}
    cover = {}
    for p, c in tracks.items():
        ok = c.table[c.table.status == "ok"].t_s
        cover[p] = [round(float(ok.min()), 3), round(float(ok.max()), 3)] if len(ok) else None
    used["coverage_s"] = cover
    ends = [v[1] for p, v in cover.items() if v and tracks[p].spec.kind == "top"]
    for p, v in cover.items():
        if tracks[p].spec.kind == "top" and v and ends and v[1] < max(ends) - CUT_SHORT_S:
            notes.append(f"{p}: data end at {v[1]:.2f} s (others to {max(ends):.2f} s)")
        if v is None:
            notes.append(f"{p}: no usable frames")
    notes.append("used: attitude and lateral path from " + (", ".join(used["attitude"]) or
                 "no camera") + "; stations from " + (", ".join(used["stations"]) or
                 "no side camera") + "; heights from " + (", ".join(used["heights"]) or
                 "no top camera") + (f"; excluded {', '.join(used['excluded'])}"
                                     if used["excluded"] else ""))
    for p, b in (ts["bias"] if ts else {}).items():
        if b.excluded:
            notes.append(f"{p}: excluded: {b.reason}")
        elif b.reason:
            notes.append(f"{p}: {b.reason}")
    cams = dict(top)
    cams.update(side_tracks)
    return FusedDrop(table, traj, cams, stations, bias, paper, used, tuple(notes),
                     ts["cg_corr_s"] if ts is not None else float("nan"))


def bias_report(fd: FusedDrop) -> dict:
    """The JSON-ready report: per-camera checks, what was used, paper quantities, notes."""
    t = fd.trajectory
    return {
        "cameras": fd.bias, "used": fd.used, "notes": list(fd.notes),
        "paper": fd.paper.as_dict() if fd.paper is not None else None,
        "trajectory": None if t is None else {
            "terminal_speed_fps": t.vt_fps, "release_offset_s": t.t0_s,
            "sigma_terminal_speed_fps": math.sqrt(t.cov[0, 0]),
            "sigma_release_offset_s": math.sqrt(t.cov[1, 1]),
            "range_scale": t.range_scale},
    }


def write_outputs(fd: FusedDrop, folder: str | Path) -> tuple[Path, Path]:
    """fused.csv (FUSED_COLUMNS) and bias.json into folder, atomically."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    csv = write_text(folder / "fused.csv", fd.table[FUSED_COLUMNS].to_csv(
        index=False, float_format="%.6g", lineterminator="\n"))
    js = write_text(folder / "bias.json", json.dumps(bias_report(fd), indent=2, default=float))
    return csv, js
