"""Each camera's clock from its marks: the timing lamp's pulses give the true frame rate and
the phase of frame 0; the release lamp says which pulse is t = 0.

Model (WORLD.md): frame k's time stamp is s_k = tau + k / f, the middle of its exposure
[s_k - e/2, s_k + e/2] with e = 1 / (2 f) (180-deg shutter). Pulses are lit over
[0.1 j, 0.1 j + 0.010] s, phase-locked to release. The timing box's brightness is taken as
D + G min(1, overlap / o_sat): proportional to the light the frame collected, up to a
saturation level o_sat that is fitted too, so a box drawn simply lit-or-dark also reads.

The frames come without the damaged ones (up to 2 a clip, WORLD.md), so their numbers have
holes of up to `DAMAGED_GAP` frames that are not the gaps between scanned segments (those
are 0.4 s or more, WORLD.md's segments: release +-0.5 s, data from 1 s). A hole inside a
lit pulse must not split it in two (two pulses a frame or two apart halve the fitted
rate), and one inside the release segment must not end that segment before the lamp goes
dark (the release lamp would be lost).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.optimize import least_squares

DAMAGED_GAP = 3  # frame-number steps up to this are damaged frames left out, not a scan gap


@dataclass(frozen=True)
class Clock:
    tau_s: float          # stamp of frame number 0, s since release
    fps: float
    sigma_tau_s: float
    sigma_fps: float
    release_lamp_t_s: float  # release instant from the release lamp alone, on this clock
    n_pulses: int

    def t(self, frame: np.ndarray) -> np.ndarray:
        """Mid-exposure time since release of film frame numbers."""
        return self.tau_s + np.asarray(frame, float) / self.fps


@nb.njit(cache=True)
def _overlap(stamps: np.ndarray, e: float, period: float, pulse: float) -> np.ndarray:
    """Seconds of each exposure [s - e/2, s + e/2] that fall in a lit pulse (compiled: the
    clock's fits evaluate it a thousand times a clip)."""
    ov = np.zeros_like(stamps)
    for i in range(stamps.size):
        a, b = stamps[i] - e / 2, stamps[i] + e / 2
        j0 = math.floor(a / period)
        for dj in (-1.0, 0.0, 1.0):  # exposures are shorter than the period
            p0 = (j0 + dj) * period
            v = min(b, p0 + pulse) - max(a, p0)
            ov[i] += 0.0 if v < 0.0 else v   # noqa: FURB136 - NaN stays NaN
    return ov


def _normalise(x: np.ndarray) -> np.ndarray:
    lo, hi = np.percentile(x, 5), np.percentile(x, 99.5)
    return (x - lo) / max(hi - lo, 1e-9)


def _pulse_groups(k: np.ndarray, n: np.ndarray, thr: float = 0.08) -> list[tuple[float, int]]:
    """(brightness-weighted frame, first frame) of each run of lit frames (a run goes on
    across damaged frames left out: a step of up to DAMAGED_GAP frame numbers)."""
    lit = n > thr
    out, run = [], []
    for kk, nn, ll in zip(k, n, lit):
        if ll and (not run or kk - run[-1][0] <= DAMAGED_GAP):
            run.append((kk, nn))
            continue
        if run:
            w = np.array([r[1] for r in run])
            out.append((float(np.sum(w * [r[0] for r in run]) / w.sum()), run[0][0]))
            run = []
        if ll:
            run = [(kk, nn)]
    if run:
        w = np.array([r[1] for r in run])
        out.append((float(np.sum(w * [r[0] for r in run]) / w.sum()), run[0][0]))
    return out


def release_from_lamp(k: np.ndarray, level: np.ndarray) -> float:
    """Release as a fractional frame number (stamp units) from the release lamp: the lamp's
    light in the frame spanning release is the fraction of that exposure before t = 0.

    Only the first scanned segment is read (the release segment: the lamp lit at its start,
    dark at its end), so a bright model passing the lamp's pixel later cannot fool it; it
    ends at the first step in frame numbers longer than DAMAGED_GAP."""
    k = np.asarray(k, float)
    level = np.asarray(level, float)
    cut = np.flatnonzero(np.diff(k) > DAMAGED_GAP)
    end = cut[0] + 1 if len(cut) else len(k)
    k, level = k[:end], level[:end]
    if len(k) < 6:
        return float("nan")
    hi, lo = np.median(level[:3]), np.median(level[-3:])
    if not hi - lo > 5.0:  # lamp never seen lit, or never dark
        return float("nan")
    n = (level - lo) / (hi - lo)
    on = n > 0.5
    # first turn-off that lasts
    off = np.flatnonzero(on[:-1] & ~on[1:]) + 1
    off = [i for i in off if not on[i:i + 5].any()]
    if not off:
        return float("nan")
    d = off[0]
    kl, kd = k[d - 1], k[d]
    for i in (d, d - 1):  # the frame whose exposure spans release is partly lit
        if 0.03 < n[i] < 0.97:
            return float(k[i] - 0.25 + 0.5 * np.clip(n[i], 0, 1))
    return float(0.5 * (kl + 0.25 + kd - 0.25))  # fell in the closed half of the shutter


def _fit_numbered(k, n, cents, j, kr, period, pulse):
    """(least-squares result, mean frame) of the clock model fitted to every frame's level,
    starting from the pulse numbering j of the lit runs' centres."""
    b, a = np.polyfit(j, cents, 1)  # cents = a + b j  -> frame of pulse j
    f = b / period
    if not (np.isfinite(f) and f > 0):
        return None
    # A pulse centre is at stamp time period*j + pulse/2 (exposure-trapezoid centre).
    if np.isfinite(kr):
        j_rel = np.round((kr - a) / b - pulse / 2 / period)  # pulse index of release
    else:
        j_rel = 0.0
    tau0 = -(a + b * j_rel) / f + pulse / 2  # stamp of frame 0 relative to release
    tau0 = tau0 if np.isfinite(tau0) else 0.0

    # Fit about the middle frame so that the two timing parameters are nearly uncorrelated.
    km = float(np.mean(k))
    tm0 = tau0 + km / f

    def model(x):
        tm, fps, D, G, osat = x
        ov = _overlap(tm + (k - km) / fps, 0.5 / fps, period, pulse)
        return D + G * np.minimum(1.0, ov / osat)

    e0 = 0.5 / f
    best = None
    for dt in (0.0, -0.25 / f, 0.25 / f):  # the cost has kinks: start from a few phases
        x0 = [tm0 + dt, f, 0.0, 1.0, min(e0, pulse)]
        lo = [tm0 - 0.5 / f, f * 0.995, -0.5, 0.1, 1e-6]
        hi = [tm0 + 0.5 / f, f * 1.005, 0.5, 3.0, max(e0, pulse)]
        x0[4] = min(max(x0[4], lo[4]), hi[4])
        try:
            r = least_squares(lambda x: model(x) - n, x0, bounds=(lo, hi), loss="soft_l1",
                              f_scale=0.05, x_scale=[1e-4, 1e-3, 0.01, 0.01, 1e-4])
        except ValueError:  # marks beyond what the model can fit: no clock from them
            continue
        if not np.isfinite(r.cost):
            continue
        if best is None or r.cost < best.cost:
            best = r
    return (best, km) if best is not None else None


MIN_EXPLAINED = 0.5  # share of the box's variance the fitted pulse train must explain


def _explains(resid: np.ndarray, n: np.ndarray) -> bool:
    """Whether the fitted pulse train explains the box's levels: a lamp's pulses leave
    residuals far below the levels' spread (R^2 near 1); a box of noise, whose "lit runs"
    fall anywhere, leaves most of it (R^2 near 0). A non-finite fit explains nothing."""
    var = float(np.var(n))
    if not (np.all(np.isfinite(resid)) and np.isfinite(var) and var > 0):
        return False
    return float(np.mean(np.square(resid))) <= (1.0 - MIN_EXPLAINED) * var


def fit_clock(k: np.ndarray, box: np.ndarray, release_level: np.ndarray, nominal_fps: float,
              period: float = 0.1, pulse: float = 0.010) -> Clock | None:
    """Fit tau and f to one clip's timing-box levels (frames in order, damaged ones left out)."""
    k = np.asarray(k, float)
    n = _normalise(np.asarray(box, float))
    groups = _pulse_groups(k, n)
    if len(groups) < 3:
        return None
    kr = release_from_lamp(k, np.asarray(release_level, float))
    # Pulse numbering: spacing is period * f frames. Number the runs in order, refitting the
    # spacing as the span grows, so a 3% rate error never skips a pulse across the scan gap.
    cents = np.array([g[0] for g in groups])
    j = np.zeros(len(cents))
    b = period * nominal_fps
    for i in range(1, len(cents)):
        j[i] = j[i - 1] + max(1.0, np.round((cents[i] - cents[i - 1]) / b))
        if i >= 2:
            b = np.polyfit(j[: i + 1], cents[: i + 1], 1)[0]
    # A single lit frame a pulse reads to the whole frame, so across a long gap (a short
    # data segment) the count of pulses can still be one off: the numbering whose fit of
    # every frame's level is best decides.
    gap = int(np.argmax(np.diff(cents))) + 1 if len(cents) > 1 else len(cents)
    best = None
    for dj in (0.0, -1.0, 1.0):
        jj = j + dj * (np.arange(len(j)) >= gap)
        if np.any(np.diff(jj) < 1):
            continue
        r = _fit_numbered(k, n, cents, jj, kr, period, pulse)
        if r is not None and (best is None or r[0].cost < best[0].cost):
            best = r
    if best is None:
        return None
    res, km = best
    if not _explains(res.fun, n):
        return None  # lit runs, but not the lamp's regular pulses: pure noise, no lamp
    J = res.jac
    dof = max(len(n) - 5, 1)
    s2 = 2 * res.cost / dof
    # pinv: a lit-or-dark box leaves o_sat at its bound with no information
    cov = np.linalg.pinv(J.T @ J) * s2
    sig = np.sqrt(np.clip(np.diag(cov), 0, None))
    tm, fps = res.x[0], res.x[1]
    tau = tm - km / fps
    # propagate to tau = tm - km/f
    g = np.array([1.0, km / fps**2])
    sig_tau = float(np.sqrt(max(g @ cov[:2, :2] @ g, 0.0)))
    rel_t = tau + kr / fps if np.isfinite(kr) else float("nan")
    return Clock(float(tau), float(fps), sig_tau, float(sig[1]), float(rel_t), len(groups))
