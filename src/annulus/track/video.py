"""A video scan's timeline: segments and film frame numbers from the pictures, then the
clip's clock, statuses and geometry as for a clip folder (`track.run.analyse_clip`).

A video's frames are numbered 0, 1, 2, ... as decoded (the `frame` column keeps that
number, so a frame can be found in the file; the clip's `Clock` counts film frames, the
decoded numbers with the gaps put back). The scan gaps are found from the timing
lamp's phase (`track.segments.find_breaks`); each gap is put back into the numbering the
clock is fitted on: its length modulo a timing period from the phase jump, plus a whole
number of periods that the film does not show (from the fall where the model is measured,
else the data segment's usual start). The release segment is the one in which the release
lamp goes dark with the model not in view (else, with several segments, the first one if the
model is not in it); with none, t = 0 is not in the scan, and the pulse taken for it is
chosen the same way as a gap's whole periods. The notes say what was found and what was
taken, one line each.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from annulus.track import segments
from annulus.track.clock import fit_clock, release_from_lamp
from annulus.track.run import ClipTrack, analyse_clip
from annulus.world.registry import CameraSpec, Model

MIN_MODEL_FRAMES = 3   # frames with the model measured that make a segment a data segment
RELEASE_END_S = 0.75   # frames of the release segment later than this are data (the rule
#                        `track.run.timeline` applies to a clip folder's segments)


def _model_seen(status2d: np.ndarray) -> np.ndarray:
    return np.isin(status2d, ["ok", "partial", "no_light"])


def _release_segment(raw: pd.DataFrame, seg: np.ndarray, n_seg: int) -> tuple[int | None, str]:
    """Which segment is the release segment, and how it was told."""
    st = raw.status2d.to_numpy()
    good = st != "damaged"
    lamp = raw.lamp_level.to_numpy()
    seen = _model_seen(st)
    for s in range(n_seg):
        m = (seg == s) & good & np.isfinite(lamp)
        if m.sum() < 6:
            continue
        k = raw.frame.to_numpy()[m]
        kr = release_from_lamp(k, lamp[m])
        if math.isfinite(kr) and seen[(seg == s) & (raw.frame.to_numpy() <= kr)].sum() \
                < MIN_MODEL_FRAMES:
            return s, "the release lamp goes dark in it"
    if n_seg >= 2 and seen[seg == 0].sum() < MIN_MODEL_FRAMES:
        return 0, "the first of the scan's segments, the model not in it (release lamp not seen)"
    return None, ""


def _splice(raw: pd.DataFrame, rows: np.ndarray, b: int) -> int:
    """The first row after a scan gap found at usable frame b (the first frame of the first
    pulse after it): the gap lies somewhere in the dark frames since the pulse before, and
    the gate weave, smooth within a segment, jumps across it (the largest step of the
    measured weave there; b itself when the weave is not measured), and no later than the
    frame in which the model comes into view."""
    box = raw.box_level.to_numpy()
    dark, lit = np.percentile(box[rows], [5, 99.5])
    lo = int(rows[b])
    while lo >= 2 and not box[lo - 1] > dark + 0.08 * (lit - dark):
        lo -= 1
    hi = int(rows[b])
    # the model comes into view in one of these frames: it is never in view at release, so
    # the gap is no later than that
    seen = _model_seen(raw.status2d.to_numpy())
    enter = [i for i in range(max(lo, 1), hi) if seen[i] and not seen[i - 1]]
    if enter:
        hi = enter[0]
    cols = [c for c in ("weave_dx_px", "weave_dy_px") if c in raw]
    if not cols or hi - lo < 1:
        return hi
    w = raw[cols].to_numpy(float)[lo - 1:hi + 1]
    step = np.sqrt(np.nansum(np.diff(w, axis=0) ** 2, axis=1))
    if not np.isfinite(w).all() or not step.size:
        return hi
    return lo + int(np.argmax(step))


def _heights(table: pd.DataFrame, spec: CameraSpec, model: Model, rows: np.ndarray):
    d = table[rows & (table.status == "ok").to_numpy()]
    if spec.kind == "side":
        z = d.z_ft.to_numpy() if "z_ft" in d else np.full(len(d), np.nan)
    else:
        z = d.base_z_ft.to_numpy() - model.cg_to_base_ft if "base_z_ft" in d else \
            np.full(len(d), np.nan)
    return d.t_s.to_numpy(float), np.asarray(z, float)


def analyse_video(raw: pd.DataFrame, spec: CameraSpec, model: Model) -> ClipTrack:
    """`analyse_clip` for a video's raw measurements (frames numbered as decoded)."""
    raw = raw.sort_values("frame").reset_index(drop=True)
    for col in ("box_level", "lamp_level"):
        if col not in raw:
            raw[col] = np.nan
    idx = raw.frame.to_numpy()
    marks = spec.marks
    period, pulse = marks.timing_period_s, marks.timing_pulse_s
    nominal = spec.intrinsics.nominal_fps
    good = (raw.status2d.to_numpy() != "damaged") & np.isfinite(raw.box_level.to_numpy())
    rows = np.flatnonzero(good)
    breaks = segments.find_breaks(idx[good], raw.box_level.to_numpy()[good], nominal, period,
                                  pulse)
    starts = [0] + [_splice(raw, rows, b) for b, _ in breaks]
    jumps = [d for _, d in breaks]
    seg = np.zeros(len(raw), int)
    for s in starts[1:]:
        seg[s:] += 1
    n_seg = len(starts)
    rel, why = _release_segment(raw, seg, n_seg)
    # each segment's own clock (on the decoded numbers): the rate, and where its frames fall
    clocks = []
    zero = np.zeros(len(raw))
    for s in range(n_seg):
        m = (seg == s) & good
        lamp = np.nan_to_num(raw.lamp_level.to_numpy()) if s == rel else zero
        clocks.append(fit_clock(idx[m], raw.box_level.to_numpy()[m], lamp[m], nominal, period,
                                pulse) if m.sum() >= 6 else None)
    fps = next((c.fps for c in sorted((c for c in clocks if c is not None),
                                      key=lambda c: -c.n_pulses)), nominal)
    notes = []
    desc = _describe(idx, starts, rel, why)
    # The release segment ends about 0.5 s after release (WORLD.md); frames of it later than
    # RELEASE_END_S or from the model's entry on (a scan gap not seen) are measured as data
    # frames, their times as if the film ran on, and a note says so.
    release = seg == rel if rel is not None else np.zeros(len(raw), bool)
    c_rel = clocks[rel] if rel is not None else None
    if c_rel is not None and math.isfinite(c_rel.release_lamp_t_s):
        late = release & (c_rel.t(idx) > RELEASE_END_S)
        # the model in view (never at release): its entry ends the release segment too
        seen = _model_seen(raw.status2d.to_numpy()) & release
        run = np.convolve(seen, np.ones(MIN_MODEL_FRAMES), "valid") >= MIN_MODEL_FRAMES
        if run.any():
            late |= release & (np.arange(len(raw)) >= int(np.argmax(run)))
        if late.any():
            release = release & ~late
            notes.append(f"frames {int(idx[late][0])}-{int(idx[late][-1])} run on past "
                         f"{RELEASE_END_S:g} s after release or show the model, with no scan "
                         "gap seen: measured "
                         "as data, timed as if the film ran on (a gap of nearly whole "
                         "timing periods would not show)")

    def periods_before(s: int) -> int:
        """The default whole periods of the gap before segment s (s >= 1), or, for s = 0
        without a release segment, of the pulse taken for t = 0: the data segment at its
        usual start, the gap at least one frame long."""
        c = clocks[s - 1] if s >= 1 else None
        if s >= 1 and s - 1 == rel and c is not None and math.isfinite(c.release_lamp_t_s):
            t_next = c.t(idx[starts[s]]) + jumps[s - 1]  # c: since release
            return max(0, math.ceil((segments.DATA_START_S - 0.5 / fps - t_next) / period))
        if s >= 1:
            return 0 if round(jumps[s - 1] * fps) >= 1 else 1
        return 0

    def run(n_gap: list[int], t_shift: float) -> ClipTrack:
        film = idx.astype(np.int64).copy()
        off = 0
        for s in range(1, n_seg):
            miss = round((jumps[s - 1] + n_gap[s - 1] * period) * fps)
            off += max(miss, 1)
            film[seg == s] = idx[seg == s] + off
        r = raw.assign(frame=film)
        if rel is None:
            r = r.assign(lamp_level=0.0)
        else:
            r = r.assign(lamp_level=np.where(seg == rel, r.lamp_level, 0.0))
        ct = analyse_clip(r, spec, model, release=release)
        table = ct.table.assign(frame=idx)
        clock = ct.clock
        if t_shift and clock is not None:
            from dataclasses import replace
            table = table.assign(t_s=table.t_s + t_shift)
            clock = replace(clock, tau_s=clock.tau_s + t_shift)
        kept = [n for n in ct.notes if not n.startswith("release lamp not seen")]
        return ClipTrack(table, clock, ct.spec, tuple(kept))

    n_gap = [periods_before(s) for s in range(1, n_seg)]
    # no t = 0 in the scan: the first pulse after the start is t = 0 on the fitted clock
    # (track.clock); put the first data frame at the data segment's usual start
    t0_shift = 0.0
    ct = run(n_gap, 0.0)
    if rel is None and ct.clock is not None:
        t_first = float(ct.table.t_s.iloc[0])
        t0_shift = period * max(0, math.ceil((segments.DATA_START_S - 0.5 / fps - t_first)
                                             / period))
        ct = run(n_gap, t0_shift)
    # which whole periods: the fall, from the heights of the frames after the release
    after = (seg != rel) if rel is not None else np.ones(len(raw), bool)
    what = _what_is_unknown(rel, n_seg)
    if what and ct.clock is not None:
        t, z = _heights(ct.table, spec, model, after)
        fall = segments.pulses_from_fall(t, z, model, period)
        if fall is not None:
            k = fall[0]
            if k and rel is not None:
                first = min(s for s in range(n_seg) if s > rel)
                trial = list(n_gap)
                trial[first - 1] += k
                if trial[first - 1] >= 0 and round((jumps[first - 1] + trial[first - 1]
                                                    * period) * fps) >= 1:
                    n_gap = trial
                    ct = run(n_gap, t0_shift)
                else:
                    fall = None
            elif k:
                t0_shift += k * period
                ct = run(n_gap, t0_shift)
        t_first = float(ct.table.t_s.to_numpy()[after][0]) if after.any() else math.nan
        if fall is not None:
            notes.append(f"{what} not on the film: taken from the fall ({model.id} from rest "
                         f"at the release height, its table drag; heights agree to "
                         f"{1e3 * abs(fall[1]):.0f} ms): first data frame at t = "
                         f"{t_first:.3f} s")
        else:
            notes.append(f"{what} not on the film, and not found from the fall: first data "
                         f"frame put at t = {t_first:.3f} s (a data segment's usual start, "
                         f"{segments.DATA_START_S:g} s); times within the scan hold, t = 0 "
                         "may be off by whole timing periods")
    return ClipTrack(ct.table, ct.clock, ct.spec, (desc, *notes, *ct.notes))


def _what_is_unknown(rel: int | None, n_seg: int) -> str:
    if rel is None:
        return "no release in this scan: which timing pulse is t = 0 is"
    if n_seg > rel + 1:
        return "how many whole timing periods the scan gap spans is"
    return ""


def _describe(idx: np.ndarray, starts: list[int], rel: int | None, why: str) -> str:
    ends = [*starts[1:], len(idx)]
    parts = []
    for s, (a, b) in enumerate(zip(starts, ends)):
        name = "release" if s == rel else "data"
        parts.append(f"{name} {int(idx[a])}-{int(idx[b - 1])}")
    how = ("segments found from the pictures (the timing pulses' phase)"
           + (f"; release segment: {why}" if rel is not None else
              "; no release segment (the release lamp never goes dark)"))
    return f"video: frames {', '.join(parts)}: {how}"
