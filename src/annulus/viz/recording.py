"""Rerun recordings: one stream per run, written to an .rrd file, with entity paths that mirror
the system. Time is on the `film_time` timeline (s since release).

- /camera/<profile>/image: the frame as JPEG (annulus-drop: one frame per `FRAME_EVERY_S` of
  film time, at most `FRAME_WIDTH_PX` wide);
- /camera/<profile>/annulus, light, fiducial: overlays of the fitted outer and inner ellipses,
  the light and the fiducial's direction; side cameras: silhouette (its box) and cg;
- /track/<alpha_t, phase, roll, alpha_light, alpha_ellipse>/<profile or "fused">: deg;
  /track/roll_rate/<profile or "fused">: rev/s (the roll panel: a rate, not roll's sawtooth);
- /sim/<alpha_t, phase, roll, roll_rate>/<baseline or extended>: the baseline 6-DOF's best
  fit and the model extended by the named cause, each series named in the plot;
- /world/...: the 3-D replay in the building frame B (ft, z up): building (drop line, net,
  release point), cameras, path/measured and path/sim (the c.g.), body and sim_body (pose
  over time, drawn `BODY_SCALE` times their size).

The recording is named by the drop id and carries the verdict as its properties
(`log_verdict`); the 3-D view opens following the body (`drop_blueprint`).

Overlays are in the image's pixels, with the project's convention (origin at the centre of
pixel (0, 0)) moved to rerun's (origin at pixel (0, 0)'s corner) and scaled with the image.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from annulus.geometry.conic import ellipse_points

TIMELINE = "film_time"
FRAME_EVERY_S = 0.05   # one recorded frame per 50 ms of film: every 5th at 100 fps
FRAME_WIDTH_PX = 768   # JPEG width (frames are 1024 wide): about 35 kB a frame at quality 70
FRAME_QUALITY = 70
BODY_SCALE = 10.0      # the 14-in body drawn 10 times its size, to be seen in the building


def new_recording(app_id: str = "annulus") -> rr.RecordingStream:
    return rr.RecordingStream(app_id, recording_id=None)


def encode_frame(image: np.ndarray, quality: int = 80, max_width: int = 1024) -> bytes:
    """JPEG bytes of a grey frame (compressed for the recording)."""
    img = np.clip(image, 0, 255).astype(np.uint8)
    if img.shape[1] > max_width:
        s = max_width / img.shape[1]
        img = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return buf.tobytes() if ok else b""


def _view(x, scale: float):
    """Project pixel coordinates (centre of pixel (0, 0) at 0) to rerun's image coordinates
    (corner at 0) of an image resized by `scale`."""
    return (np.asarray(x, float) + 0.5) * scale


def log_frame(rec: rr.RecordingStream, profile: str, t_s: float, jpeg: bytes,
              row: dict | None = None, scale: float = 1.0) -> None:
    """One camera frame with overlays: the fitted ellipses, the light and the fiducial (top
    cameras), the silhouette's box and the c.g. (side cameras). `scale`: the JPEG's size over
    the frame's (the overlays follow it)."""
    base = f"/camera/{profile}"
    rec.set_time(TIMELINE, duration=float(t_s))
    if jpeg:
        rec.log(f"{base}/image", rr.EncodedImage(contents=jpeg, media_type="image/jpeg"))
    if row is None:
        return
    strips = []
    for pre in ("", "in_"):
        e = [row.get(pre + k, np.nan) for k in ("cx_px", "cy_px", "a_px", "b_px", "theta_deg")]
        if np.all(np.isfinite(e)):
            p = ellipse_points(*e, n=96)
            strips.append(_view(np.vstack([p, p[:1]]), scale))
    if strips:
        rec.log(f"{base}/annulus", rr.LineStrips2D(strips, colors=[[0, 200, 255]], radii=0.6))
    lx, ly = row.get("light_x_px", np.nan), row.get("light_y_px", np.nan)
    if np.isfinite(lx) and np.isfinite(ly):
        rec.log(f"{base}/light", rr.Points2D([_view([lx, ly], scale)], colors=[[255, 80, 0]],
                                             radii=2.5))
    fid = row.get("fid_deg", np.nan)
    cx, cy, a = row.get("cx_px", np.nan), row.get("cy_px", np.nan), row.get("a_px", np.nan)
    if np.isfinite(fid) and np.isfinite(cx) and np.isfinite(a):
        v = a * scale * np.array([np.cos(np.radians(fid)), np.sin(np.radians(fid))])
        rec.log(f"{base}/fiducial", rr.Arrows2D(vectors=[v], origins=[_view([cx, cy], scale)],
                                                colors=[[255, 255, 0]]))
    box = [row.get(k, np.nan) for k in ("left_u_px", "top_v_px", "right_u_px", "bottom_v_px")]
    if np.all(np.isfinite(box)):
        lo, hi = _view(box[:2], scale), _view(box[2:], scale)
        rec.log(f"{base}/silhouette", rr.Boxes2D(mins=[lo], sizes=[hi - lo],
                                                 colors=[[0, 200, 255]]))
    cg = [row.get("cg_u_px", np.nan), row.get("cg_v_px", np.nan)]
    if np.all(np.isfinite(cg)):
        rec.log(f"{base}/cg", rr.Points2D([_view(cg, scale)], colors=[[255, 80, 0]], radii=2.5))


def log_clip_frames(rec: rr.RecordingStream, profile: str, clip: str | Path,
                    table: pd.DataFrame, every_s: float = FRAME_EVERY_S,
                    max_width: int = FRAME_WIDTH_PX, quality: int = FRAME_QUALITY,
                    frames: list | None = None) -> int:
    """A clip's frames, one per `every_s` of film time (every 5th at 100 fps, every 20th at
    400 fps), as JPEG at most `max_width` wide, with the track's overlays where the frame's
    status is ok or partial (`frames`: `clip_frames`' result, if made already). Returns the
    number of frames logged."""
    if frames is None:
        frames = clip_frames(clip, table, every_s, max_width, quality)
    for t_s, jpeg, row, scale in frames:
        log_frame(rec, profile, t_s, jpeg, row, scale)
    return len(frames)


def clip_frames(clip: str | Path, table: pd.DataFrame, every_s: float = FRAME_EVERY_S,
                max_width: int = FRAME_WIDTH_PX, quality: int = FRAME_QUALITY) -> list:
    """What `log_clip_frames` logs, as (t_s, JPEG, overlay row or None, scale) per frame:
    the decoding, apart from the recording, can run in another process."""
    from annulus.footage.frames import FrameSource

    tab = table.dropna(subset=["t_s"]).sort_values("frame")
    if tab.empty:
        return []
    frames = tab.frame.to_numpy()
    dt = np.median(np.diff(tab.t_s.to_numpy())) if len(tab) > 1 else every_s
    step = max(1, int(round(every_s / dt))) if np.isfinite(dt) and dt > 0 else 1
    wanted = {int(f) for f in frames[::step]}
    rows = {int(r["frame"]): r for r in tab.to_dict("records") if int(r["frame"]) in wanted}
    out = []
    for fr in FrameSource(clip).iter_numbers(wanted):
        row = rows.get(fr.number)
        if row is None or fr.image is None:
            continue
        scale = min(1.0, max_width / fr.image.shape[1])
        jpeg = encode_frame(fr.image, quality=quality, max_width=max_width)
        good = row.get("status") in ("ok", "partial")
        out.append((row["t_s"], jpeg, row if good else None, scale))
    return out


def log_series(rec: rr.RecordingStream, entity: str, t_s: np.ndarray, values: np.ndarray
               ) -> None:
    """A whole time series at once (send_columns); NaNs are left out."""
    t_s, values = np.asarray(t_s, float), np.asarray(values, float)
    ok = np.isfinite(t_s) & np.isfinite(values)
    if not ok.any():
        return
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t_s[ok])],
                     columns=rr.Scalars.columns(scalars=values[ok]))


def log_track_series(rec: rr.RecordingStream, table: pd.DataFrame, source: str) -> None:
    for col, name in (("alpha_t_deg", "alpha_t"), ("phase_deg", "phase"), ("roll_deg", "roll"),
                      ("alpha_light_deg", "alpha_light"), ("alpha_ellipse_deg", "alpha_ellipse")):
        if col in table:
            log_series(rec, f"/track/{name}/{source}", table.t_s.to_numpy(),
                       table[col].to_numpy())
    if "t_s" in table:
        t = table.t_s.to_numpy(float)
        rate = (table.p_rps.to_numpy(float) if "p_rps" in table
                else roll_rate_rps(t, table.roll_deg.to_numpy(float)) if "roll_deg" in table
                else None)
        if rate is not None:
            log_series(rec, f"/track/roll_rate/{source}", t, rate)


def roll_rate_rps(t_s: np.ndarray, roll_deg: np.ndarray, span_s: float = 0.2) -> np.ndarray:
    """Roll rate (rev/s) from a roll angle that wraps at 360 deg: the unwrapped angle's slope
    over `span_s` centred on each sample (NaN where too few samples)."""
    t, r = np.asarray(t_s, float), np.asarray(roll_deg, float)
    out = np.full(len(t), np.nan)
    ok = np.flatnonzero(np.isfinite(t) & np.isfinite(r))
    if len(ok) < 3:
        return out
    tt = t[ok]
    ru = np.degrees(np.unwrap(np.radians(r[ok])))
    lo = np.searchsorted(tt, tt - span_s / 2)
    hi = np.searchsorted(tt, tt + span_s / 2, side="right") - 1
    good = (hi > lo) & (tt[hi] > tt[lo])
    out[ok[good]] = (ru[hi[good]] - ru[lo[good]]) / (tt[hi[good]] - tt[lo[good]]) / 360.0
    return out


def name_series(rec: rr.RecordingStream, entity: str, name: str, color=None) -> None:
    """The name (and colour) a series is plotted with."""
    rec.log(entity, rr.SeriesLines(names=[name], colors=None if color is None else [color]),
            static=True)


def log_verdict(rec: rr.RecordingStream, drop: str, verdict) -> None:
    """The recording's name (the drop id) and the verdict as its properties."""
    rec.send_recording_name(drop)
    if verdict is None:
        return
    j = verdict.to_json()
    rec.send_property("verdict", rr.AnyValues(
        headline=j["headline"], named_causes=", ".join(j["named_causes"]) or "none",
        model=j["model"], C_dyn=_num(j["C_dyn"]), C_dyn_sigma=_num(j["C_dyn_sigma"]),
        rms_over_noise_floor=_num(j["rms_over_noise_floor"]),
        baseline_rms_over_noise_floor=_num(j["baseline_rms_over_noise_floor"]),
        baseline_rejected=bool(j["baseline_rejected"])))


def _num(v) -> float:
    return float("nan") if v is None else float(v)


def track_blueprint(profiles: list[str]) -> rrb.Blueprint:
    cams = [rrb.Spatial2DView(origin=f"/camera/{p}", name=p) for p in profiles]
    series = rrb.Vertical(
        rrb.TimeSeriesView(origin="/track/alpha_t", name="alpha_t (deg)"),
        rrb.TimeSeriesView(origin="/track/phase", name="phase (deg)"),
        rrb.TimeSeriesView(origin="/track/roll_rate", name="roll rate (rev/s)"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Grid(*cams) if len(cams) > 1 else cams[0], series),
                         collapse_panels=True)


def drop_blueprint(profiles: list[str], follow: str = "/world/body") -> rrb.Blueprint:
    """annulus-drop's default layout: the cameras' pictures, the 3-D replay (its eye
    following `follow`, the body, not framing the 466-ft drop line), and alpha_t, phase and
    roll rate of each camera, the fusion and the simulations."""
    cams = [rrb.Spatial2DView(origin=f"/camera/{p}", name=p) for p in profiles]
    pictures = rrb.Grid(*cams) if len(cams) > 1 else cams[0]
    world = rrb.Spatial3DView(origin="/world", name="replay in the building (ft)",
                              eye_controls=rrb.EyeControls3D(tracking_entity=follow))
    series = rrb.Vertical(*[
        rrb.TimeSeriesView(origin="/", contents=[f"/track/{q}/**", f"/sim/{q}/**"],
                           name=f"{q} ({unit}): cameras, fused, 6-DOF baseline and extended")
        for q, unit in (("alpha_t", "deg"), ("phase", "deg"), ("roll_rate", "rev/s"))])
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(pictures, world), series,
                                        column_shares=[3, 2]), collapse_panels=True)


SIM_COLOURS = {"baseline": [150, 150, 150], "extended": [220, 40, 40]}


def log_sim(rec: rr.RecordingStream, obs: pd.DataFrame, which: str = "baseline",
            label: str | None = None) -> None:
    """A simulation's alpha_t, phase, roll and roll rate (an `observables` table) under
    /sim/<quantity>/<which>, each series named `label`."""
    t = obs.t_s.to_numpy()
    for col, name in (("alpha_t_deg", "alpha_t"), ("phase_deg", "phase"), ("roll_deg", "roll"),
                      ("p_rps", "roll_rate")):
        if col in obs:
            entity = f"/sim/{name}/{which}"
            name_series(rec, entity, label or which, SIM_COLOURS.get(which))
            log_series(rec, entity, t, obs[col].to_numpy())


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()  # scalar last, as rerun wants


def body_mesh(model) -> tuple[np.ndarray, np.ndarray]:
    """A cone for the body in body axes about the c.g. (ft): apex (nose) along +x_b, base
    disc at the base plane; vertices and triangles."""
    n = 32
    r = model.d_ft / 2.0
    x_base = -model.cg_to_base_ft
    x_nose = x_base + model.nose_to_base_in / 12.0
    s = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([np.full(n, x_base), r * np.cos(s), r * np.sin(s)])
    verts = np.vstack([ring, [[x_nose, 0, 0], [x_base, 0, 0]]])
    tri = [[i, (i + 1) % n, n] for i in range(n)] + [[(i + 1) % n, i, n + 1] for i in range(n)]
    return verts, np.asarray(tri, np.uint32)


def fused_attitude(fused: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Body -> B rotations of the fused track (where tilt and roll exist) and their mask: the
    axis from the gnomonic tilt (tilt_x, tilt_y), the fiducial from roll_deg."""
    from annulus.physics.rigid import release_attitude

    need = [c for c in ("tilt_x", "tilt_y", "roll_deg") if c in fused]
    if len(need) < 3:
        return np.empty((0, 3, 3)), np.zeros(len(fused), bool)
    tx, ty = fused.tilt_x.to_numpy(float), fused.tilt_y.to_numpy(float)
    roll = np.radians(fused.roll_deg.to_numpy(float))
    ok = np.isfinite(tx) & np.isfinite(ty) & np.isfinite(roll)
    Rs = [release_attitude(float(np.arctan(np.hypot(a, b))), float(np.arctan2(b, a)), float(c))
          for a, b, c in zip(tx[ok], ty[ok], roll[ok])]
    return np.asarray(Rs).reshape(-1, 3, 3), ok


def fused_positions(fused: pd.DataFrame, start_xy: tuple[float, float] = (0.0, 0.0)
                    ) -> np.ndarray:
    """c.g. positions in B (ft) of the fused track: z_ft, and the lateral velocity integrated
    from `start_xy` at the first sample (the fused table has no lateral position)."""
    t = fused.t_s.to_numpy(float)
    z = fused.z_ft.to_numpy(float) if "z_ft" in fused else np.full(len(t), np.nan)
    xy = np.zeros((len(t), 2))
    for j, c in enumerate(("vx_fps", "vy_fps")):
        v = fused[c].to_numpy(float) if c in fused else np.zeros(len(t))
        v = np.where(np.isfinite(v), v, 0.0)
        steps = np.concatenate([[0.0], 0.5 * (v[1:] + v[:-1]) * np.diff(t)])
        xy[:, j] = start_xy[j] + np.cumsum(steps)
    return np.column_stack([xy, z])


def log_replay(rec: rr.RecordingStream, model, fused: pd.DataFrame | None = None,
               sim=None, cameras: dict | None = None, world=None) -> None:
    """The 3-D replay under /world (building frame B, ft, z up): the drop line, the net and
    the release point, the cameras, and for the measurement (the fused track) and the
    simulation (a `sixdof.Trajectory`) the c.g.'s path and the body's pose over time.

    The body, its axis (nose direction x_b) and its fiducial (y_b) are drawn `BODY_SCALE`
    times their size (the 14-in body is invisible at the building's scale otherwise)."""
    from annulus.world.registry import WORLD

    world = world or WORLD
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    x0, y0, z0 = world.release_point_ft
    h = world.net_size_ft / 2.0
    zn = world.net_height_ft
    net = [[x0 - h, y0 - h, zn], [x0 + h, y0 - h, zn], [x0 + h, y0 + h, zn],
           [x0 - h, y0 + h, zn], [x0 - h, y0 - h, zn]]
    rec.log("/world/building/net", rr.LineStrips3D([net], colors=[[120, 120, 120]], radii=0.1),
            static=True)
    rec.log("/world/building/drop_line", rr.LineStrips3D([[[x0, y0, z0], [x0, y0, 0.0]]],
                                                         colors=[[80, 80, 80]], radii=0.05),
            static=True)
    rec.log("/world/building/release", rr.Points3D([[x0, y0, z0]], radii=0.6,
                                                   colors=[[255, 255, 255]],
                                                   labels=["release"]), static=True)
    if cameras:
        names = sorted(cameras)
        pos = [cameras[n].pose.position_ft for n in names]
        look = [np.subtract(cameras[n].pose.look_at_ft, cameras[n].pose.position_ft)
                for n in names]
        look = [8.0 * v / np.linalg.norm(v) for v in look]
        rec.log("/world/cameras", rr.Arrows3D(origins=pos, vectors=look, labels=names,
                                              colors=[[200, 200, 0]], radii=0.15), static=True)
    verts, tri = body_mesh(model)
    arrows = np.array([[1.5 * model.d_ft, 0, 0], [0, 0.8 * model.d_ft, 0]])

    def body(entity: str, t: np.ndarray, r: np.ndarray, R: np.ndarray, color) -> None:
        if len(t) == 0:
            return
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                         columns=rr.Transform3D.columns(translation=r,
                                                        quaternion=_quat_xyzw(R)))
        rec.log(f"{entity}/shape", rr.Transform3D(scale=BODY_SCALE), static=True)
        rec.log(f"{entity}/shape/mesh", rr.Mesh3D(vertex_positions=verts,
                                                  triangle_indices=tri, albedo_factor=color),
                static=True)
        rec.log(f"{entity}/shape/axes", rr.Arrows3D(vectors=arrows, colors=[[255, 80, 0],
                                                                            [255, 255, 0]],
                                                    labels=["x_b (nose)", "fiducial y_b"]),
                static=True)

    start = (x0, y0)
    if sim is not None:
        t = sim.t[::10]
        r, _, R, _ = sim.states_at(t)
        rec.log("/world/path/sim", rr.LineStrips3D([r], colors=[[255, 140, 0]], radii=0.08),
                static=True)
        body("/world/sim_body", t, r, R, [255, 140, 0, 255])
    if fused is not None and len(fused):
        Rm, ok = fused_attitude(fused)
        pos = fused_positions(fused)
        good = ok & np.all(np.isfinite(pos), axis=1)
        if good.any():
            i0 = int(np.flatnonzero(good)[0])
            if sim is not None:
                r0, _, _, _ = sim.states_at(np.array([fused.t_s.iloc[i0]]))
                start = (float(r0[0, 0]), float(r0[0, 1]))
            pos[:, :2] += np.asarray(start) - pos[i0, :2]
            rec.log("/world/path/measured", rr.LineStrips3D([pos[good]], colors=[[0, 200, 255]],
                                                            radii=0.08), static=True)
            t = fused.t_s.to_numpy(float)
            body("/world/body", t[good], pos[good], Rm[good[ok]], [0, 200, 255, 255])


def save(rec: rr.RecordingStream, path: str | Path, blueprint: rrb.Blueprint | None) -> None:
    """Start writing the stream to path (call before logging, so nothing is buffered twice).

    Complete or absent, as every output (docs/robustness.md): the stream goes to a temporary
    file beside `path`, renamed over it when `rec.flush()` has written everything; a failed
    run leaves no recording (and an earlier one whole). The recorder's errors are OSErrors
    naming `path` (one line from the commands)."""
    import errno
    import os
    import tempfile
    import weakref

    from annulus.footage.atomic import _umask

    path = Path(path)
    if path.exists() and not path.is_file():  # /dev/null and the like: written directly
        target, tmp = None, path
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.fchmod(fd, 0o666 & ~_umask())   # as open() would make it, not mkstemp's 0600
        os.close(fd)
        target, tmp = path, Path(name)

    def failed(e: Exception) -> OSError:
        if target is not None:
            tmp.unlink(missing_ok=True)
        why = str(e).splitlines()[0] if str(e) else type(e).__name__
        return OSError(errno.EIO, f"cannot write the recording ({why})", str(path))

    try:
        rec.save(str(tmp), default_blueprint=blueprint)
    except RuntimeError as e:
        raise failed(e) from None
    ref = weakref.ref(rec)  # no cycle: the stream is closed (its footer written) when freed

    def flush_then_rename(*a, **k):
        try:
            r = ref()
            type(r).flush(r, *a, **k)
            if target is not None and tmp.exists():
                os.replace(tmp, target)
        except (RuntimeError, OSError) as e:
            raise failed(e) from None

    rec.flush = flush_then_rename
