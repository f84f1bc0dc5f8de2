"""Residual analysis of the baseline fit: where, and at what frequency, it fails.

- The complex-yaw residual's spectrum with signed frequency (positive: turning counter-
  clockwise in B seen from above, negative: clockwise), so a prograde line at the roll rate
  is told from a retrograde one.
- The amplitude residual |ξ_obs| - |ξ_sim| (what the paper could see: alpha_t alone) and its
  strongest line, a whiteness test, trends against time and
  against alpha_t.
- The frequencies the body itself predicts (precession φ2, nutation φ1, roll p, 2p, their
  beat), to mark against the peaks.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from annulus.physics.closed_form import linear_modes

LB_LAGS = 10


def body_lines_hz(model, p_rps: float, V: float) -> dict[str, float]:
    """The body's own rates as signed frequencies in the B azimuth sense (Hz)."""
    slow, fast, _ = linear_modes(model, 2 * math.pi * p_rps, -0.1, V_fps=V)
    f2 = -slow.imag * V / (2 * math.pi)  # precession: counter-clockwise from above
    f1 = -fast.imag * V / (2 * math.pi)  # nutation: with the spin (clockwise)
    return {"phi2 (precession)": f2, "phi1 (nutation)": f1, "p": -p_rps, "2p": -2 * p_rps,
            "p - phi2": -p_rps - f2}


def uniform(t: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dt = float(np.median(np.diff(t)))
    tu = np.arange(t[0], t[-1] + dt / 2, dt)
    return tu, np.interp(tu, t, z.real) + 1j * np.interp(tu, t, np.imag(z))


def signed_spectrum(t: np.ndarray, resid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(frequency Hz ascending, amplitude deg) of the complex residual, Hann-windowed and
    scaled so that a line A·exp(i2πft) shows as A."""
    tu, z = uniform(t, resid)
    dt = tu[1] - tu[0]
    w = np.hanning(len(z))
    nfft = 8 * (1 << int(np.ceil(np.log2(len(z)))))
    spec = np.fft.fftshift(np.fft.fft((z - z.mean()) * w, nfft)) / w.sum()
    return np.fft.fftshift(np.fft.fftfreq(nfft, dt)), np.abs(spec)


def peaks(f: np.ndarray, amp: np.ndarray, n: int = 3, f_max: float = 5.0,
          sep_hz: float = 0.15) -> list[tuple[float, float]]:
    """The n largest separated local maxima within |f| <= f_max."""
    ok = np.abs(f) <= f_max
    ff, aa = f[ok], amp[ok]
    loc = np.flatnonzero((aa[1:-1] >= aa[:-2]) & (aa[1:-1] >= aa[2:])) + 1
    out: list[tuple[float, float]] = []
    for i in loc[np.argsort(aa[loc])[::-1]]:
        if all(abs(ff[i] - g) > sep_hz for g, _ in out):
            out.append((float(ff[i]), float(aa[i])))
        if len(out) == n:
            break
    return out


def nearest_line(f: float, lines: dict[str, float], tol_hz: float = 0.08) -> str | None:
    best = min(lines, key=lambda k: abs(lines[k] - f))
    return best if abs(lines[best] - f) <= tol_hz else None


def whiteness(resid: np.ndarray, tau: float) -> dict[str, float]:
    """Ljung-Box test on the residual's components taken one correlation time of the noise
    apart (so correlated measurement noise alone passes)."""
    step = max(int(math.ceil(tau)), 1)
    q = 0.0
    m = 0
    for x in (resid.real[::step], resid.imag[::step]):
        x = x - x.mean()
        n = len(x)
        if n <= LB_LAGS + 2:
            continue
        r = np.array([np.dot(x[:-k], x[k:]) for k in range(1, LB_LAGS + 1)]) / np.dot(x, x)
        q += n * (n + 2) * float(np.sum(r ** 2 / (n - np.arange(1, LB_LAGS + 1))))
        m += LB_LAGS
    p = float(stats.chi2.sf(q, m)) if m else math.nan
    return {"ljung_box_q": q, "dof": m, "p_value": p, "white": bool(p > 0.01)}


def trend(x: np.ndarray, y: np.ndarray, tau: float) -> dict[str, float]:
    """Least-squares slope of y on x with its t-statistic (standard error for n/τ
    independent samples)."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 10 or np.ptp(x) == 0:
        return {"slope": math.nan, "t_stat": math.nan}
    A = np.column_stack([np.ones_like(x), x - x.mean()])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ c
    n_eff = max(len(x) / max(tau, 1.0), 3.0)
    se = math.sqrt(float(r @ r) / (len(x) - 2) / float(np.sum((x - x.mean()) ** 2))
                   * len(x) / n_eff)
    return {"slope": float(c[1]), "t_stat": float(c[1] / se) if se > 0 else math.nan}


def analyse(t: np.ndarray, xi_obs: np.ndarray, xi_sim: np.ndarray, lines: dict[str, float],
            tau: float) -> dict:
    """The baseline residual's spectrum peaks (each with the body line it sits on, if any),
    whiteness, and the amplitude residual's trends against time and alpha_t."""
    resid = xi_obs - xi_sim
    f, a = signed_spectrum(t, resid)
    amp_res = np.abs(xi_obs) - np.abs(xi_sim)
    fa, aa = signed_spectrum(t, amp_res.astype(complex))
    pos = fa > 0.05
    k = int(np.argmax(aa[pos]))
    return {
        "peaks": [{"freq_hz": fr, "amplitude_deg": am, "body_line": nearest_line(fr, lines)}
                  for fr, am in peaks(f, a)],
        # the paper saw alpha_t alone: its oscillation about the fit (a real line of
        # amplitude A shows as A/2 at +-f in the complex spectrum)
        "amplitude_line": {"freq_hz": float(fa[pos][k]), "amplitude_deg": 2 * float(aa[pos][k])},
        "body_lines_hz": lines,
        "whiteness": whiteness(resid, tau),
        "amplitude_residual_rms_deg": float(np.sqrt(np.mean(amp_res ** 2))),
        "amplitude_trend_vs_time": trend(t, amp_res, tau),
        "amplitude_trend_vs_alpha": trend(np.abs(xi_obs), amp_res, tau),
    }
