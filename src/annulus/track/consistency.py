"""Checks of a clip's track against what the drop can be (issue 17): footage that reads but
does not fit the model it was given, or a numbering that makes times doubtful, gets a note
rather than silently wrong numbers.

* Frame numbering: a scan holds two segments (release, data; WORLD.md), so more than one gap
  in the numbers, or frames stamped later than the model can still be falling, are noted.
* A median tilt beyond any drop (45 deg): optics or a pose that cannot be the camera's.
* The manifest's model against the footage: the base's measured height against the fall the
  model makes (its weight and drag; a wrong annulus size shows here too, through the range),
  and the light's tilt against the ellipses' (a wrong light depth scales the one and not the
  other).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from annulus.world.registry import G_FT_S2, WORLD, CameraSpec, Model

MIN_FRAMES = 5
LIGHT_RATIO = (0.8, 1.25)    # alpha_light / alpha_ellipse beyond this: light depth wrong
FALL_TOL = (15.0, 0.10)      # ft, and share of the fall: base height off the model's fall
MAX_TILT_DEG = 45.0          # a median tilt beyond this is no drop of WORLD.md's


def fall_ft(model: Model, t: np.ndarray) -> np.ndarray:
    """Distance fallen from rest with quadratic drag at the model's terminal speed."""
    V = model.terminal_speed_fps()
    x = np.clip(G_FT_S2 * np.asarray(t, float) / V, 0.0, 700.0)
    return V * V / G_FT_S2 * (x + np.log1p(np.exp(-2.0 * x)) - math.log(2.0))


def net_time_s(model: Model) -> float:
    """When the model reaches the net (release to net, WORLD.md's heights)."""
    V = model.terminal_speed_fps()
    h = WORLD.release_point_ft[2] - WORLD.net_height_ft
    y = h * G_FT_S2 / (V * V)
    return V / G_FT_S2 * (y + math.log1p(math.sqrt(max(1.0 - math.exp(-2.0 * y), 0.0))))


def numbering_notes(frames: np.ndarray, t: np.ndarray, model: Model, fps: float,
                    clocked: bool) -> list[str]:
    notes = []
    frames = np.asarray(frames, int)
    steps = np.diff(frames)
    gaps = np.flatnonzero(steps > max(3, int(0.3 * fps)))  # scan gaps, not damaged frames
    if len(gaps) > 1:
        where = ", ".join(f"{frames[i]}->{frames[i + 1]}" for i in gaps[:3])
        notes.append(f"frame numbers jump {len(gaps)} times ({where}); a scan has one gap "
                     "(release and data segments): times across the others rest on the "
                     "timing lamp alone")
    tt = np.asarray(t, float)
    end = net_time_s(model) + 1.0
    late = np.isfinite(tt) & (tt > end)
    if late.any():
        k = int(frames[np.argmax(late)])
        how = "" if clocked else " at the nominal rate"
        notes.append(f"frames from {k} on are stamped after t = {end:.1f} s{how}, later than "
                     f"{model.id} can still be falling: check the frame numbering (a gap of "
                     f"{int(steps.max()) if len(steps) else 0} frames)")
    return notes


def model_notes(table: pd.DataFrame, spec: CameraSpec, model: Model, timed: bool = True
                ) -> list[str]:
    """Notes where the top camera's measurements disagree with `model`. `timed`: the times
    are since release (a clock and the release lamp); else the fall is not compared."""
    if spec.kind != "top" or "base_z_ft" not in table:
        return []
    notes = []
    ok = table[table.status.isin(["ok", "partial"])]
    z = ok.base_z_ft.to_numpy(float)
    t = ok.t_s.to_numpy(float)
    use = np.isfinite(z) & np.isfinite(t) & (t > 0.5) & timed
    if use.sum() >= MIN_FRAMES:
        fall = fall_ft(model, t[use])
        off = float(np.median(z[use] - (WORLD.release_point_ft[2] - fall)))
        tol = max(FALL_TOL[0], FALL_TOL[1] * float(np.median(fall)))
        if abs(off) > tol:
            notes.append(f"the base is measured {abs(off):.0f} ft {'above' if off > 0 else 'below'}"
                         f" where {model.id} would have fallen to: the model (its weight, "
                         "drag or the annulus's size) may not be the one filmed")
    a = ok.alpha_t_deg.to_numpy(float) if "alpha_t_deg" in ok else np.array([])
    a = a[np.isfinite(a)]
    if len(a) >= MIN_FRAMES and float(np.median(a)) > MAX_TILT_DEG:
        notes.append(f"the measured tilt is {float(np.median(a)):.0f} deg (median of "
                     f"{len(a)} frames), beyond any drop: check the camera's sidecar "
                     "(optics, pose) and the model")
    if "alpha_light_deg" in ok:
        al = ok.alpha_light_deg.to_numpy(float)
        ae = ok.alpha_ellipse_deg.to_numpy(float)
        use = np.isfinite(al) & np.isfinite(ae) & (ae > 2.0)
        if use.sum() >= MIN_FRAMES:
            r = float(np.median(al[use] / ae[use]))
            if not LIGHT_RATIO[0] <= r <= LIGHT_RATIO[1]:
                notes.append(f"the light's tilt is {r:.2f} times the ellipses' over "
                             f"{int(use.sum())} frames: {model.id}'s light depth "
                             f"({model.light_depth_in:g} in) may not be the filmed model's")
    return notes
