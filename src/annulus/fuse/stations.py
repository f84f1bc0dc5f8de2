"""Side cameras' stations once the overhead cameras are fused: each side frame's c.g. is
placed again in the vertical plane through the fused lateral position, with the fused axis
(`annulus.track.side.silhouette.side_geometry`), and the pass gives the station's height and speed
(`annulus.track.side.silhouette.station`). Without overhead data at the pass the reader's own placement
(the drop line's plane, axis vertical) stands, with its speed sigma widened to
`SIDE_SPEED_FLOOR` (the c.g. is up to about a foot off the drop line: 1-3 % in speed).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from annulus.fuse.axes import axis_of
from annulus.geometry.camera import Camera
from annulus.track.run import ClipTrack
from annulus.track.side.silhouette import Station, side_geometry, station
from annulus.world.registry import WORLD, Model

SIDE_SPEED_FLOOR = 0.02
# What the pass's own fit cannot see, every frame sharing it: the camera's surveyed pose and
# the silhouette's centroid against the c.g. (an outline off by a machinist's 0.02 in, a
# lateral position 0.003 ft off along the line of sight). A careful experimentalist's bounds,
# about twice what the rendered drops and the perturbed side footage show (0.006-0.011 ft in
# height, 0.004-0.025 % in speed): they keep the fall from claiming C_D to parts per million.
SIDE_Z_SYSTEMATIC_FT = 0.01
SIDE_SPEED_SYSTEMATIC = 2e-4


def _interp(grid: np.ndarray, y: np.ndarray):
    """Linear interpolation on the grid's finite values; None outside them."""
    ok = np.all(np.isfinite(y), axis=1) if y.ndim == 2 else np.isfinite(y)
    g, v = grid[ok], y[ok]

    def f(t):
        if len(g) < 2 or not g[0] <= t <= g[-1]:
            return None
        if v.ndim == 2:
            return np.array([np.interp(t, g, v[:, j]) for j in range(v.shape[1])])
        return float(np.interp(t, g, v))
    return f


def side_stations(side: dict[str, ClipTrack], model: Model, top, notes: list):
    """Side clips re-placed with the fused lateral position and axis; their stations."""
    stations, tracks = {}, {}
    lateral = axis = None
    if top is not None:
        lat_f = _interp(top["grid"], top["lateral"])
        tilt_f = _interp(top["grid"], top["tilt"])

        def lateral(t):
            v = lat_f(t)
            return (WORLD.release_point_ft[0], WORLD.release_point_ft[1]) if v is None else v

        def axis(t):
            v = tilt_f(t)
            return np.array([0.0, 0.0, -1.0]) if v is None else axis_of(v[None])[0]
    for p, ct in side.items():
        cam = Camera.from_spec(ct.spec)
        d = ct.table
        used_top = False
        if top is not None:
            live = d[d.status == "ok"].t_s
            used_top = len(live) > 0 and _interp(top["grid"], top["lateral"])(
                float(live.median())) is not None
        if used_top:
            d = side_geometry(d.drop(columns=[c for c in ("x_ft", "y_ft", "z_ft") if c in d]),
                              cam, model, ct.spec.intrinsics.picture_columns, lateral, axis)
        else:
            notes.append(f"{p}: no top camera saw the model during the pass; c.g. placed in "
                         "the plane of the drop line with the axis vertical (speed good to "
                         f"about {100 * SIDE_SPEED_FLOOR:.0f} %)")
        tracks[p] = ClipTrack(d, ct.clock, ct.spec, ct.notes)
        st = station(d, p)
        if st is None:
            notes.append(f"{p}: too few frames with the whole silhouette for a station")
            continue
        if not used_top:
            st = replace(st, sigma_speed_fps=max(st.sigma_speed_fps,
                                                 SIDE_SPEED_FLOOR * st.speed_fps),
                         sigma_z_ft=max(st.sigma_z_ft, 0.5))
        stations[p] = with_clock(st, ct.clock)
    return stations, tracks


def with_clock(st: Station, clock) -> Station:
    """The station's sigmas with its systematic bounds and its camera's clock in them: a phase error delta_t places the
    pass V delta_t off in height, a rate error scales the speed. The pass's own fit knows
    neither (every frame shares them), yet at 60 ft/s a tenth of a millisecond is 0.07 in,
    tens of times the fit's height sigma."""
    st = replace(st, sigma_z_ft=math.hypot(st.sigma_z_ft, SIDE_Z_SYSTEMATIC_FT),
                 sigma_speed_fps=math.hypot(st.sigma_speed_fps,
                                            SIDE_SPEED_SYSTEMATIC * st.speed_fps))
    if clock is None:
        return st
    s_tau = clock.sigma_tau_s if math.isfinite(clock.sigma_tau_s) else 0.0
    s_rate = clock.sigma_fps / clock.fps if math.isfinite(clock.sigma_fps) else 0.0
    # the pass's time is read on this clock at frame (t - tau) fps: its error, tau's and the rate's
    n = (st.t_s - clock.tau_s) * clock.fps
    s_t = math.hypot(s_tau, n * clock.sigma_fps / clock.fps ** 2 if s_rate else 0.0)
    return replace(st, sigma_z_ft=math.hypot(st.sigma_z_ft, abs(st.vz_fps) * s_t),
                   sigma_speed_fps=math.hypot(st.sigma_speed_fps, st.speed_fps * s_rate))
