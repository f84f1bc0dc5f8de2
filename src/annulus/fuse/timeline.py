"""One clock for all cameras: release = 0 from each clip's own lamps, checked across cameras.

Each clip's clock comes from its own marks (`annulus.track.clock`): the timing lamp's pulses
give the rate and the phase of frame 0, the release lamp says which pulse is t = 0. A camera
that did not see its release lamp (outside the picture, a camera turned off its sidecar's
pose) has t = 0 at the wrong pulse, a whole number of timing periods away; a misread lamp can
do the same. The cameras see one fall, so their c.g. heights must agree in time: each top
camera's height track is compared with the median of the others' (interpolated to its
frames), and the difference fitted as r = V delta - range eps (a clock reading late by delta
sees the body higher by V delta; eps is its range scale). An offset that is significant and
lies within `SNAP_FRACTION` of a period of a whole number of timing periods is taken out by
shifting that camera's times by the whole periods (the pulses are phase-locked to release,
so the shift is exact; the heights only pick the whole number: a camera turned off its
sidecar's pose also sees the heights slightly wrong); any other offset is reported. Side cameras are checked against
the top cameras' heights at their pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from annulus.fuse.axes import local_fit
from annulus.track.run import ClipTrack

MIN_OFFSET_MS = 3.0
SNAP_FRACTION = 0.3   # of a timing period: heights pin an offset to ~20 ms, pulses do the rest


@dataclass(frozen=True)
class ClockCheck:
    """A camera's clock against the others' heights."""

    profile: str
    offset_ms: float          # how late its clock reads (0: agrees)
    sigma_ms: float
    range_scale_pct: float
    n: int
    lamp_seen: bool
    shift_s: float            # applied to its times (0: none)
    note: str

    def as_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def _heights(ct: ClipTrack, model) -> pd.DataFrame:
    d = ct.table[ct.table.status == "ok"]
    if ct.spec.kind == "side":
        return pd.DataFrame({"t_s": d.t_s, "z": d.z_ft}).dropna()
    z = d.base_z_ft - model.cg_to_base_ft  # the axis is near vertical: c.g. below the base
    return pd.DataFrame({"t_s": d.t_s, "z": z}).dropna()


def _fit_offset(t, z, ref_z, ref_v, cam_z) -> tuple[float, float, float] | None:
    ok = np.isfinite(ref_z) & np.isfinite(ref_v)
    if ok.sum() < 10:
        return None
    r = z[ok] - ref_z[ok]
    A = np.column_stack([-ref_v[ok], -(cam_z - ref_z[ok])]) if cam_z is not None else \
        -ref_v[ok][:, None]
    c, *_ = np.linalg.lstsq(A, r, rcond=None)
    res = r - A @ c
    # errors are correlated frame to frame: count one sample per 0.25 s
    span = float(t[ok].max() - t[ok].min())
    n_eff = max(2.0, span / 0.25)
    s2 = float(np.mean(res ** 2))
    cov = np.linalg.pinv(A.T @ A) * s2 * len(r) / n_eff
    eps = float(c[1]) if len(c) > 1 else 0.0
    return float(c[0]), math.sqrt(max(cov[0, 0], 0.0)), eps


def _measure(tracks, h, top, grid, model) -> dict:
    """Each camera's offset against the median of the other top cameras' heights."""
    fits = {}
    for p in top:
        zz, _, vv, _ = local_fit(h[p].t_s.to_numpy(), h[p].z.to_numpy(), np.ones(len(h[p])),
                                 grid, 0.1, deg=2, min_pts=6)
        fits[p] = (zz, vv)
    out = {}
    for p, ct in tracks.items():
        others = [o for o in top if o != p]
        if not others or len(h[p]) < 5 or ct.clock is None:
            out[p] = None
            continue
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            rz = np.nanmedian(np.stack([fits[o][0] for o in others]), axis=0)
            rv = np.nanmedian(np.stack([fits[o][1] for o in others]), axis=0)
        t = h[p].t_s.to_numpy()
        inside = (t >= grid[0]) & (t <= grid[-1])
        ref_z = np.where(inside, np.interp(t, grid, rz), np.nan)
        ref_v = np.where(inside, np.interp(t, grid, rv), np.nan)
        cam_z = float(ct.spec.pose.position_ft[2]) if ct.spec.kind == "top" else None
        f = _fit_offset(t, h[p].z.to_numpy(), ref_z, ref_v, cam_z)
        out[p] = None if f is None else (*f, int(np.isfinite(ref_z).sum()))
    return out


def _lamp_seen(ct: ClipTrack) -> bool:
    return ct.clock is not None and math.isfinite(ct.clock.release_lamp_t_s)


def check_clocks(tracks: dict[str, ClipTrack], model) -> tuple[dict[str, ClipTrack],
                                                              dict[str, ClockCheck]]:
    """Check each camera's clock against the top cameras' heights; shift whole periods out.

    One camera at a time: the one with the most significant offset (a camera that did not see
    its release lamp first) is moved, and all are measured again, so that a wrong camera
    never drags the others' reference. With two top cameras only a camera that missed its
    lamp is moved. Returns the tracks (times shifted where a whole-period offset was found)
    and the checks."""
    h = {p: _heights(ct, model) for p, ct in tracks.items()}
    top = [p for p, ct in tracks.items() if ct.spec.kind == "top" and len(h[p]) >= 20]
    out_tracks, shifts, notes = dict(tracks), {p: 0.0 for p in tracks}, {}
    meas: dict = {p: None for p in tracks}
    if top:
        lo = min(h[p].t_s.min() for p in top)
        hi = max(h[p].t_s.max() for p in top)
        grid = np.arange(lo, hi, 0.02)
        for _ in range(len(tracks)):
            meas = _measure(out_tracks, h, top, grid, model)
            cand = []
            for p, m in meas.items():
                if m is None or shifts[p] != 0.0:
                    continue
                delta, sd = m[0], m[1]
                period = tracks[p].spec.marks.timing_period_s
                k = round(delta / period)
                whole = k != 0 and abs(delta - k * period) < SNAP_FRACTION * period
                big = abs(delta) * 1e3 > max(MIN_OFFSET_MS, 4 * sd * 1e3)
                # with two top cameras only one that missed its lamp can be the wrong one
                which = len(top) >= 3 or not _lamp_seen(tracks[p]) or p not in top
                if whole and big and which:
                    cand.append((not _lamp_seen(tracks[p]), abs(delta) / max(sd, 1e-9), p, k))
            if not cand:
                break
            _, _, p, k = max(cand)
            ct = out_tracks[p]
            shift = -k * ct.spec.marks.timing_period_s
            shifts[p] = shift
            notes[p] = (f"clock {1e3 * meas[p][0]:.0f} ms late against the others "
                        f"({'release lamp not seen' if not _lamp_seen(ct) else 'release lamp misread'}):"
                        f" times moved by {shift:+.3f} s ({abs(k)} timing periods)")
            out_tracks[p] = ClipTrack(ct.table.assign(t_s=ct.table.t_s + shift),
                                      replace(ct.clock, tau_s=ct.clock.tau_s + shift),
                                      ct.spec, ct.notes)
            h[p] = h[p].assign(t_s=h[p].t_s + shift)
    checks = {}
    for p, ct in tracks.items():
        m = meas.get(p)
        if m is None:
            checks[p] = ClockCheck(p, math.nan, math.nan, math.nan, len(h[p]), _lamp_seen(ct),
                                   0.0, "not checked (no other camera's heights overlap)")
            continue
        delta, sd, eps, n = m
        note = notes.get(p, "agrees")
        if p not in notes and abs(delta) * 1e3 > max(MIN_OFFSET_MS, 4 * sd * 1e3):
            note = f"clock {1e3 * delta:.1f} ms off the others: kept"
        checks[p] = ClockCheck(p, 1e3 * delta - 1e3 * shifts[p] if p in notes else 1e3 * delta,
                               1e3 * sd, 100 * eps, n, _lamp_seen(ct), shifts[p], note)
    return out_tracks, checks
