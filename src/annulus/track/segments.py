"""A video scan's segments and film frame numbers, found from the pictures.

A clip folder names each frame by its film frame number, so the gap between the release
segment and the data segment (WORLD.md: "A clip on disk") is in the names. A video has no
such numbers: its frames are numbered 0, 1, 2, ... as decoded, and the gap is gone. Here the
gap is found again from what the frames show:

- the timing lamp: pulses start every `timing_period_s`, phase-locked to release, and the
  camera runs at a constant rate, so within a segment the pulse train keeps its phase. A scan
  gap shows as a jump in that phase: the clock (`track.clock.fit_clock`) fitted to the few
  pulses before a pair of pulses and the one fitted to the few after it disagree, modulo a
  period, about where the next frame falls. The jump gives the gap's length modulo a period;
- the release lamp: the segment in which it goes dark, with the model not yet in the
  picture, is the release segment (t = 0 from the lamp, as for a clip folder);
- the model: it is never in view in the release segment (WORLD.md: not seen at release).

What the pictures cannot give is how many whole timing periods the gap spans (which 0.1-s
pulse is which), nor, for a scan of the data segment alone, which pulse is t = 0. That
whole number is taken from the fall where the model is measured (`pulses_from_fall`: its
heights against a fall from rest at the release height with the model's table drag), else
the data segment is put at its usual start (`DATA_START_S` after release); the clip's notes
say which, in one line.
"""

from __future__ import annotations

import math

import numpy as np

from annulus.track.clock import _normalise, _pulse_groups, fit_clock
from annulus.world.registry import G_FT_S2, WORLD, Model

WINDOW_PULSES = 6      # pulses each side of a candidate gap fitted for the phase
MIN_PULSES = 3         # fewest pulses a side needs (fit_clock's own minimum)
JUMP_FRAMES = 0.08     # a jump between pulses of more than this (frames) is a candidate gap
N_TESTED = 3           # candidates tested on the frames about them
LOCAL_PULSES = 20      # pulses either side of a candidate that test it
MIN_CHI2 = 100.0       # a gap must lower the clock fit's chi-square this much
MIN_RATIO = 2.0        # and its cost this many times
DATA_START_S = 1.0     # WORLD.md: a top camera's data segment starts 1.0 s after release
FALL_SNAP = 0.3        # of a period: the fall's offset must lie this close to whole periods
MIN_FALL_FRAMES = 10


def _stamp(clock, k: float) -> float:
    return clock.tau_s + k / clock.fps


def _phase_jump(k, box, groups, i, nominal_fps, period, pulse):
    """(phase jump in s, in [-period/2, period/2), and the rate) between the clocks fitted
    to the few pulses up to group i and those from group i + 1 on, at group i + 1's first
    frame; None if either side has too few pulses or cannot be fitted."""
    lo = max(0, i + 1 - WINDOW_PULSES)
    hi = min(len(groups), i + 1 + WINDOW_PULSES)
    if i + 1 - lo < MIN_PULSES or hi - (i + 1) < MIN_PULSES:
        return None
    # each side: from half a period before its first pulse to half a period after its last
    half = 0.5 * period * nominal_fps
    kb = groups[i + 1][1]
    left = (k >= groups[lo][1] - half) & (k < kb)
    right = (k >= kb) & (k <= groups[hi - 1][0] + half)
    zero = np.zeros(len(k))
    cl = fit_clock(k[left], box[left], zero[left], nominal_fps, period, pulse)
    cr = fit_clock(k[right], box[right], zero[right], nominal_fps, period, pulse)
    if cl is None or cr is None:
        return None
    d = _stamp(cr, kb) - _stamp(cl, kb)
    return float((d + period / 2) % period - period / 2), 0.5 * (cl.fps + cr.fps)


def _joint_cost(k, n, kb, cl, cr, cw, period, pulse) -> tuple[float, float, int, float]:
    """Least-squares costs of the clock model over the frames `k` (levels `n`, normalised)
    with one phase throughout (from the clocks of the whole run `cw`, of the frames before
    kb `cl` and of those after `cr`) and with a second phase from frame kb on, the rate and
    the box's levels shared; the number of frames; the second phase less the first (s)."""
    from scipy.optimize import least_squares

    from annulus.track.clock import _overlap

    km = float(np.mean(k))
    after = k >= kb

    def model(x, split):
        tm, fps, D, G, osat = x[:5]
        tms = np.where(after, x[5], tm) if split else tm
        ov = _overlap(tms + (k - km) / fps, 0.5 / fps, period, pulse)
        return D + G * np.minimum(1.0, ov / osat)

    clocks = [c for c in (cw, cl, cr) if c is not None]
    out = []
    for split in (False, True):
        best = None
        for c0 in clocks:
            fps = c0.fps
            tm0 = _stamp(cl if split else c0, km)
            x0 = [tm0, fps, 0.0, 1.0, min(0.5 / fps, pulse)]
            lo = [tm0 - 0.5 / fps, fps * 0.995, -0.5, 0.1, 1e-6]
            hi = [tm0 + 0.5 / fps, fps * 1.005, 0.5, 3.0, max(0.5 / fps, pulse)]
            if split:
                t2 = _stamp(cr, km)
                x0, lo, hi = x0 + [t2], lo + [t2 - 0.5 / fps], hi + [t2 + 0.5 / fps]
            r = least_squares(lambda x, sp=split: model(x, sp) - n, x0, bounds=(lo, hi),
                              loss="soft_l1", f_scale=0.05,
                              x_scale=[1e-4, 1e-3, 0.01, 0.01, 1e-4] + [1e-4] * split)
            if best is None or r.cost < best[0]:
                best = (r.cost, (r.x[5] - r.x[0]) if split else 0.0)
        out.append(best)
    return out[0][0], out[1][0], len(k), out[1][1]


def find_breaks(k: np.ndarray, box: np.ndarray, nominal_fps: float, period: float = 0.1,
                pulse: float = 0.010) -> list[tuple[int, float]]:
    """Scan gaps in a run of frames (indices `k`, in order, damaged ones left out) from the
    timing box's levels: (index into k of the first frame after the gap, the gap's length
    modulo a period in s), in order.

    Each pair of neighbouring pulses is a candidate: the clocks fitted to the few pulses
    either side give the phase jump between them (cheap, and loose where a pulse's lit frame
    lies wholly inside it). The few largest jumps are then tested on the frames of
    `LOCAL_PULSES` pulses either side: one clock against two phases with the rate shared; a gap must lower the fit's chi-square
    by `MIN_CHI2` and its cost `MIN_RATIO` times. Each side is then searched again on its own."""
    k = np.asarray(k, float)
    box = np.asarray(box, float)
    if len(k) < 6:
        return []
    groups = _pulse_groups(k, _normalise(box))
    half = 0.5 * period * nominal_fps
    # the cheap phase jumps, once: in a side searched again, those near its ends are only
    # looser (the joint test below sees the side's frames alone)
    jumps = {}
    for i in range(len(groups) - 1):
        r = _phase_jump(k, box, groups, i, nominal_fps, period, pulse)
        if r is not None and abs(r[0]) * r[1] > JUMP_FRAMES:
            jumps[i] = abs(r[0])
    out: list[tuple[int, float]] = []

    def test(i: int, g0: int, g1: int):
        """The gap before group i + 1 tested on the frames of the LOCAL_PULSES pulses either
        side of it within groups g0 .. g1 - 1: (chi-square drop, i, jump) or None."""
        if not (g0 + MIN_PULSES <= i + 1 <= g1 - MIN_PULSES):
            return None
        a0, a1 = max(g0, i + 1 - LOCAL_PULSES), min(g1, i + 1 + LOCAL_PULSES)
        f0 = groups[a0][1] - half if a0 > 0 else -np.inf
        f1 = groups[a1][1] if a1 < len(groups) else np.inf
        sel = (k >= f0) & (k < f1)
        kk, bb = k[sel], box[sel]
        zero = np.zeros(len(kk))
        kb = groups[i + 1][1]
        left, right = kk < kb, kk >= kb
        cw = fit_clock(kk, bb, zero, nominal_fps, period, pulse)
        cl = fit_clock(kk[left], bb[left], zero[left], nominal_fps, period, pulse)
        cr = fit_clock(kk[right], bb[right], zero[right], nominal_fps, period, pulse)
        if cl is None or cr is None:
            return None
        c1, c2, m, d = _joint_cost(kk, _normalise(bb), kb, cl, cr, cw, period, pulse)
        chi2 = 2 * (c1 - c2) / max(2 * c2 / max(m - 6, 1), 1e-12)
        if chi2 > MIN_CHI2 and c1 > MIN_RATIO * c2:
            return chi2, i, d % period
        return None

    def search(g0: int, g1: int) -> None:   # groups g0 .. g1 - 1, frames between them
        if g1 - g0 < 2 * MIN_PULSES:
            return
        cands = sorted(((j, i) for i, j in jumps.items() if g0 <= i < g1 - 1), reverse=True)
        tested: dict[int, tuple | None] = {}

        def tried(i: int):
            if i not in tested:
                tested[i] = test(i, g0, g1)
            return tested[i]

        best = None
        for _, i in cands[:N_TESTED]:
            r = tried(i)
            if r is not None and (best is None or r[0] > best[0]):
                best = r
        while best is not None:   # the gap next to the best may fit better still
            nb = [r for r in (tried(best[1] - 1), tried(best[1] + 1)) if r is not None]
            if not nb or max(nb)[0] <= best[0]:
                break
            best = max(nb)
        if best is None:
            return
        _, i, d = best
        out.append((int(np.searchsorted(k, groups[i + 1][1])), float(d)))
        search(g0, i + 1)
        search(i + 1, g1)

    search(0, len(groups))
    return sorted(out)


def height_offsets(t: np.ndarray, z_cg: np.ndarray, model: Model,
                   release_height_ft: float | None = None,
                   density: float = WORLD.density_slug_ft3) -> np.ndarray:
    """How late each frame's time reads against a fall from rest at the release height with
    the model's table drag (dV/dt = g - k V², `fuse.trajectory`): t_fall(z) - t."""
    z_rel = WORLD.release_point_ft[2] if release_height_ft is None else release_height_ft
    vt = model.terminal_speed_fps(density)
    x = np.clip(z_rel - np.asarray(z_cg, float), 1e-9, None)
    y = x * G_FT_S2 / vt**2
    u = y + np.log1p(np.sqrt(np.clip(-np.expm1(-2 * y), 0.0, None)))  # arccosh(e^y)
    return u * vt / G_FT_S2 - np.asarray(t, float)


def pulses_from_fall(t: np.ndarray, z_cg: np.ndarray, model: Model, period: float
                     ) -> tuple[int, float] | None:
    """Whole timing periods to add to the times so that the heights match the fall, and the
    offset left (s); None with too few heights or an offset far from whole periods."""
    ok = np.isfinite(t) & np.isfinite(z_cg)
    if ok.sum() < MIN_FALL_FRAMES:
        return None
    s = float(np.median(height_offsets(t[ok], z_cg[ok], model)))
    n = round(s / period)
    left = s - n * period
    if not math.isfinite(s) or abs(left) > FALL_SNAP * period:
        return None
    return int(n), left
