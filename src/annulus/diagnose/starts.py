"""Starting values for the extensions whose fit from zero would not find the optimum.

- nutation: the release coning by superposition of the two modes (`match.forward.solve_ics`);
- periodic_forcing: a scan over the forcing frequency near the baseline residual's largest
  spectral lines (a moment fixed in B and oscillating at f drives the yaw at +-f). For small angles the response is
  linear in the moment, so at each trial frequency four unit responses (cos and sin in time,
  along x and y in B) and the release tilt's two enter a linear least squares; the best
  frequency's 2x2 coefficient matrix is (cos az, sin az)ᵀ(C cos φ, C sin φ), whose leading
  singular pair gives the moment's axis, amplitude and phase. The response is linearised
  about the model it extends and, where that model's C_malpha is beyond WORLD.md's 10 % of
  the table's (a forcing near the precession drags the unforced fit's C_malpha there, and its
  own precession then sits on the wrong line), also about the table's C_malpha. Each line's
  best start (of both scans) is fitted, not only the scan's best line (`forcing_starts`).
"""

from __future__ import annotations

import math

import numpy as np

from annulus.diagnose.extensions import EXTENSIONS, NEUTRAL
from annulus.diagnose.inputs import DiagnosisInput
from annulus.diagnose.residuals import peaks, signed_spectrum
from annulus.diagnose.xifit import model_xi
from annulus.match.forward import solve_ics

F_RANGE_HZ = (0.1, 1.6)      # beyond WORLD.md's 0.2-1.0 Hz on both sides
SCAN_HZ = np.arange(-0.04, 0.0401, 0.01)
UNIT_CM = 0.002
CMALPHA_RANGE = 0.10     # WORLD.md: a body's C_malpha within 10 % of the table's


def nutation_start(inp: DiagnosisInput, theta: dict[str, float]) -> dict[str, float]:
    coeffs = {k: theta[k] for k in ("Cdyn", "Cmalpha", "CLalpha", "CD") if k in theta}
    try:
        ics, _ = solve_ics(inp.data, coeffs, nutation=True)
    except np.linalg.LinAlgError:   # a diverged model's responses (not finite): no start
        return dict(theta)
    return dict(theta, **ics)


def forcing_freqs(inp: DiagnosisInput, resid: np.ndarray, n: int = 3) -> list[np.ndarray]:
    """Trial frequencies around each of the residual's n largest lines within F_RANGE_HZ,
    one array a line."""
    f, a = signed_spectrum(inp.data.t_s, resid)
    ok = (np.abs(f) >= F_RANGE_HZ[0]) & (np.abs(f) <= F_RANGE_HZ[1])
    pk = peaks(np.abs(f[ok]) * np.sign(f[ok]), a[ok], n=n, f_max=F_RANGE_HZ[1], sep_hz=0.05)
    out = []
    for fp, _ in pk:
        fs = np.array(sorted({round(abs(fp) + s, 3) for s in SCAN_HZ}))
        fs = fs[(fs >= F_RANGE_HZ[0]) & (fs <= F_RANGE_HZ[1])]
        if fs.size:
            out.append(fs)
    return out


def forcing_starts(inp: DiagnosisInput, theta: dict[str, float], resid: np.ndarray,
                   ext=None) -> list[dict[str, float]]:
    """The forcing's starts on top of the model `theta` (`ext`: periodic_forcing, alone or
    with another extension), one a residual line, the best scan's first; empty when the
    residual has no line in F_RANGE_HZ to try (a short drop, or one seen by one camera only).
    Each line's start is fitted: the scan is linear about a model that lacks the forcing,
    and a strong forcing (0.01 at 0.25 Hz) drags that model so far that the best line of
    the scan is not the one whose fit reaches the noise floor."""
    ext = ext or EXTENSIONS["periodic_forcing"]
    th = dict(NEUTRAL)
    th.update(theta)
    th.update(force_c=0.0, force_s=0.0, force_az_deg=0.0)
    scans = _scan(inp, th, resid, ext)
    table = inp.model.Cmalpha
    if abs(th["Cmalpha"] / table - 1) > CMALPHA_RANGE:
        t2 = dict(th, Cmalpha=table)
        scans += _scan(inp, t2, inp.data.xi_deg - model_xi(inp, t2, ext), ext)
    starts: list[dict[str, float]] = []
    for _, st in sorted(scans, key=lambda s: s[0]):
        if all(abs(st["force_hz"] - o["force_hz"]) > 0.05 for o in starts):
            starts.append(st)
    return starts


def _scan(inp: DiagnosisInput, th: dict[str, float], resid: np.ndarray, ext
          ) -> list[tuple[float, dict[str, float]]]:
    """The scan about `th` (the forcing's parameters at zero) over each residual line's
    trial frequencies: each line's best chi2 and start."""
    return [s for fs in forcing_freqs(inp, resid) if (s := _scan_line(inp, th, fs, ext))]


def _scan_line(inp: DiagnosisInput, th: dict[str, float], freqs: np.ndarray, ext
               ) -> tuple[float, dict[str, float]] | None:
    d = inp.data
    x0 = model_xi(inp, th, ext)
    ic = []
    for k in ("alpha0_x_deg", "alpha0_y_deg"):
        t1 = dict(th)
        t1[k] += 0.1
        ic.append((model_xi(inp, t1, ext) - x0) / 0.1)
    best = (math.inf, None, None)
    for f in freqs:
        cols = []
        for az in (0.0, 90.0):
            for part in ("force_c", "force_s"):
                t1 = dict(th, force_hz=float(f), force_az_deg=az)
                t1[part] = UNIT_CM
                cols.append((model_xi(inp, t1, ext) - x0) / UNIT_CM)
        G = np.stack(cols + ic, axis=1) / d.sigma_deg[:, None]
        A = np.vstack([G.real, G.imag])
        b = (d.xi_deg - x0) / d.sigma_deg
        y = np.concatenate([b.real, b.imag])
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(y))):
            continue   # a diverged response: LAPACK would only complain of it
        c, *_ = np.linalg.lstsq(A, y, rcond=None)
        chi2 = float(np.sum((y - A @ c) ** 2))
        if np.isfinite(chi2) and chi2 < best[0]:
            best = (chi2, float(f), c)
    chi2, f, c = best
    if c is None:
        return None
    C = np.array([[c[0], c[1]], [c[2], c[3]]])
    U, S, Vt = np.linalg.svd(C)
    u, v = U[:, 0], Vt[0] * S[0]
    if u[0] < 0:
        u, v = -u, -v
    return chi2, dict(th, force_hz=f, force_az_deg=math.degrees(math.atan2(u[1], u[0])),
                      force_c=float(v[0]), force_s=float(v[1]),
                      alpha0_x_deg=th["alpha0_x_deg"] + float(c[4]),
                      alpha0_y_deg=th["alpha0_y_deg"] + float(c[5]))
