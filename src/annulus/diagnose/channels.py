"""The side channels' own fits, and the information criterion that weighs them.

Each channel is fitted twice, baseline and extended, by linear least squares:

- roll rate: baseline p = p0; ``roll_decay`` ln p = ln p0 + b·s, s the distance fallen
  (dp/ds = ½ρAd²C_lp p / I_x, physics/effects.py), so b gives C_lp;
- light minus ellipse: baseline a constant per camera (each camera's static difference);
  ``light_offset`` adds one body-fixed vector δ·exp(-i·roll) common to all cameras; the light
  sits L behind the base, so an offset e off the axis turns its tilt by atan(e/L);
- cameras: fusion's consensus offset of each camera against the others' median; baseline
  none, ``camera_pose_error`` one camera's constant offset (its significance² is the chi-square
  it removes).

BIC with the noise level profiled out: for N residuals with correlation time τ (so
N/τ independent ones) and residual sums S0, S1, the gain of k extra parameters is
ΔBIC = (N/τ) ln(S0/S1) - k ln(N/τ). Positive favours the extension; above 10 is "very strong"
(Kass & Raftery 1995).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from annulus.diagnose.inputs import DiagnosisInput
from annulus.fuse.consensus import BLOCK_S
from annulus.fuse.overhead import GRID_DT_S
from annulus.match.uncertainty import ar_time, integrated_time
from annulus.physics.effects import _RUN_FT
from annulus.world.registry import WORLD


def noise_time(series: np.ndarray) -> float:
    """Correlation time (samples) of residual series, as the fit's covariance uses it."""
    x = np.atleast_2d(series)
    return max(integrated_time(x), ar_time(x))


def delta_bic(s0: float, s1: float, n: int, tau: float, dk: int) -> float:
    n_eff = max(n / max(tau, 1.0), dk + 2.0)
    return n_eff * math.log(max(s0, 1e-300) / max(s1, 1e-300)) - dk * math.log(n_eff)


@dataclass(frozen=True)
class ChannelFit:
    """A side channel, baseline against extended: residual sums, their count and correlation
    time, the extension's parameters in the effect's units, and the held-out check (late
    RMS predicted from the early fit, extended over baseline)."""

    channel: str
    s0: float
    s1: float
    n: int
    tau: float
    k: int
    size: dict
    held_out_ratio: float
    chi2: bool = False   # s0, s1 are chi-squares (known noise), not residual sums

    @property
    def delta_bic(self) -> float:
        if self.chi2:
            return (self.s0 - self.s1) - self.k * math.log(self.n)
        return delta_bic(self.s0, self.s1, self.n, self.tau, self.k)


def _split(t: np.ndarray, frac: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    cut = t.min() + frac * (t.max() - t.min())
    return t < cut, t >= cut


def _lstsq(A: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    c, *_ = np.linalg.lstsq(A * w[:, None], y * w, rcond=None)
    return c


def roll_fit(inp: DiagnosisInput, distance_ft) -> ChannelFit | None:
    """Roll decay from the fused roll rate; `distance_ft(t)` is the distance fallen."""
    t, p = inp.p_t_s, inp.p_rps
    ok = np.isfinite(p) & (p > 0)
    t, p = t[ok], p[ok]
    if len(t) < 20:
        return None
    s = distance_ft(t)

    def fit(m):
        A = np.column_stack([np.ones(int(m.sum())), s[m]])
        a, b = _lstsq(A, np.log(p[m]), np.ones(int(m.sum())))
        return a, b

    a, b = fit(np.ones(len(t), bool))
    p1 = np.exp(a + b * s)
    r0, r1 = p - p.mean(), p - p1
    early, late = _split(t)
    a_e, b_e = fit(early)
    held = math.sqrt(np.mean((p[late] - np.exp(a_e + b_e * s[late])) ** 2)
                     / max(np.mean((p[late] - p[early].mean()) ** 2), 1e-30))
    m = inp.model
    k = 0.5 * WORLD.density_slug_ft3 * m.area_ft2 * m.d_ft ** 2 / m.Ix_slug_ft2
    clp = b / k
    size = {"fraction": 1.0 - math.exp(b * _RUN_FT), "Clp": clp, "p0_rps": math.exp(a)}
    return ChannelFit("p", float(r0 @ r0), float(r1 @ r1), len(t), noise_time(r1), 1, size,
                      held)


def optics_fit(inp: DiagnosisInput) -> ChannelFit | None:
    """A body-fixed light offset common to the top cameras, from light minus ellipse."""
    o = inp.optics
    if o is None or o.n < 40:
        return None
    cams = np.unique(o.camera)
    ind = (o.camera[:, None] == cams[None, :]).astype(complex)
    line = np.exp(-1j * o.roll_rad)[:, None]

    def solve(m, with_line, w):
        A = np.hstack([ind, line]) if with_line else ind
        c, *_ = np.linalg.lstsq(A[m] * w[m, None], o.delta_deg[m] * w[m], rcond=None)
        return A @ c, c

    w = np.ones(o.n)
    allm = np.ones(o.n, bool)
    fit1, _ = solve(allm, True, w)
    # weight each camera by the scatter it shows about the extended model
    for c in cams:
        sc = o.camera == c
        w[sc] = 1.0 / max(float(np.sqrt(np.mean(np.abs(o.delta_deg[sc] - fit1[sc]) ** 2))),
                          1e-6)
    fit0, _ = solve(allm, False, w)
    fit1, c1 = solve(allm, True, w)
    r0 = (o.delta_deg - fit0) * w
    r1 = (o.delta_deg - fit1) * w
    s0 = float(np.sum(np.abs(r0) ** 2))
    s1 = float(np.sum(np.abs(r1) ** 2))
    taus = [noise_time(np.stack([r1[o.camera == c].real, r1[o.camera == c].imag]))
            for c in cams if np.sum(o.camera == c) > 10]
    early, late = _split(o.t_s)
    ok_e = all(np.any(early & (o.camera == c)) for c in cams)
    if ok_e:
        p1, _ = solve(early, True, w)
        p0, _ = solve(early, False, w)
        held = math.sqrt(np.sum(np.abs((o.delta_deg - p1)[late] * w[late]) ** 2)
                         / max(np.sum(np.abs((o.delta_deg - p0)[late] * w[late]) ** 2), 1e-30))
    else:
        held = math.nan
    delta = complex(c1[-1])
    L = inp.model.light_depth_in
    size = {"offset_in": L * math.tan(math.radians(abs(delta))),
            "az_deg": math.degrees(math.atan2(delta.imag, delta.real)) % 360,
            "tilt_deg": abs(delta)}
    return ChannelFit("optics", s0, s1, 2 * o.n, float(np.mean(taus)) if taus else 1.0, 2,
                      size, held)


def camera_check(inp: DiagnosisInput) -> ChannelFit | None:
    """The camera whose tilt disagrees most with the others' (fusion's consensus)."""
    cams = {p: c for p, c in inp.cameras.items()
            if np.isfinite(c.get("significance", np.nan))}
    if len(cams) < 3:
        return None
    z2 = {p: float(c["significance"]) ** 2 for p, c in cams.items()}
    worst = max(z2, key=z2.get)
    s0 = sum(z2.values())
    s1 = s0 - z2[worst]
    c = cams[worst]
    n_blocks = max(int(c.get("n_grid", 0) * GRID_DT_S / BLOCK_S), 4)
    size = {"deg": float(c["offset_deg"]), "az_deg": float(c.get("offset_az_deg", 0.0)),
            "camera": worst, "significance": float(c["significance"]),
            "excluded_by_fusion": bool(c.get("excluded", False))}
    return ChannelFit("camera", s0, s1, n_blocks, 1.0, 2, size, camera_held_out(inp, worst),
                      chi2=True)


def camera_held_out(inp: DiagnosisInput, cam: str, frac: float = 0.6) -> float:
    """The camera's offset against the median of the others, fitted on the first 60% of the
    frames they share, predicting the last 40%, and the other way round: geometric mean of
    the RMS ratios of the prediction error against no offset (NaN without the cameras' own
    tilts or with fewer than three of them)."""
    tilts = inp.camera_tilts
    if cam not in tilts or len(tilts) < 3:
        return math.nan
    t = tilts[cam][0]

    def at(c):
        tc, x = tilts[c]
        inside = (t >= tc[0]) & (t <= tc[-1])
        v = np.interp(t, tc, x.real) + 1j * np.interp(t, tc, x.imag)
        return np.where(inside, v, complex(np.nan, np.nan))

    others = np.stack([at(c) for c in tilts if c != cam])
    seen = np.isfinite(others.real).any(axis=0)
    ref = np.full(len(t), complex(np.nan, np.nan))
    if seen.any():
        o = others[:, seen]
        ref[seen] = np.nanmedian(o.real, axis=0) + 1j * np.nanmedian(o.imag, axis=0)
    d = tilts[cam][1] - ref
    ok = np.isfinite(d)
    if ok.sum() < 40:
        return math.nan
    tt, d = t[ok], d[ok]
    first, last = _split(tt, frac)
    early, late = _split(tt, 1.0 - frac)   # the first 40% and the last 60%
    ratios = []
    for fit_sel, test_sel in ((first, last), (late, early)):
        if not (fit_sel.any() and test_sel.any()):
            return math.nan
        m = d[fit_sel].mean()
        ratios.append(math.sqrt(np.mean(np.abs(d[test_sel] - m) ** 2)
                                / max(np.mean(np.abs(d[test_sel]) ** 2), 1e-30)))
    return float(math.sqrt(ratios[0] * ratios[1]))
