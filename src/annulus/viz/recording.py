"""Rerun recordings: one stream per run, written to an .rrd file, with entity paths that mirror
the system (/camera/<profile>/image, /camera/<profile>/annulus, /track/alpha_t/<source>).

Time is on the `film_time` timeline (s since release).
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


def log_frame(rec: rr.RecordingStream, profile: str, t_s: float, jpeg: bytes,
              row: dict | None = None) -> None:
    """One camera frame with overlays of the fitted ellipses, the light and the fiducial."""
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
            strips.append(np.vstack([p, p[:1]]))
    if strips:
        rec.log(f"{base}/annulus", rr.LineStrips2D(strips, colors=[[0, 200, 255]], radii=0.6))
    lx, ly = row.get("light_x_px", np.nan), row.get("light_y_px", np.nan)
    if np.isfinite(lx) and np.isfinite(ly):
        rec.log(f"{base}/light", rr.Points2D([[lx, ly]], colors=[[255, 80, 0]], radii=2.5))
    fid = row.get("fid_deg", np.nan)
    cx, cy, a = row.get("cx_px", np.nan), row.get("cy_px", np.nan), row.get("a_px", np.nan)
    if np.isfinite(fid) and np.isfinite(cx) and np.isfinite(a):
        v = a * np.array([np.cos(np.radians(fid)), np.sin(np.radians(fid))])
        rec.log(f"{base}/fiducial", rr.Arrows2D(vectors=[v], origins=[[cx, cy]],
                                                colors=[[255, 255, 0]]))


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


def track_blueprint(profiles: list[str]) -> rrb.Blueprint:
    cams = [rrb.Spatial2DView(origin=f"/camera/{p}", name=p) for p in profiles]
    series = rrb.Vertical(
        rrb.TimeSeriesView(origin="/track/alpha_t", name="alpha_t (deg)"),
        rrb.TimeSeriesView(origin="/track/phase", name="phase (deg)"),
        rrb.TimeSeriesView(origin="/track/roll", name="roll (deg)"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Grid(*cams) if len(cams) > 1 else cams[0], series),
                         collapse_panels=True)


def save(rec: rr.RecordingStream, path: str | Path, blueprint: rrb.Blueprint | None) -> None:
    """Start writing the stream to path (call before logging, so nothing is buffered twice)."""
    rec.save(str(path), default_blueprint=blueprint)
