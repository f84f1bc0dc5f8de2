"""Starting values for the output-error fit of one drop.

C_mα comes from the measured precession rate through Eq. (2) of Jaffe (1971): the slow mode
turns at φ2' = ½[P - (P² - 4M)^½] rad/ft, so M = φ2'(P - φ2') (`cmalpha_from_precession`).
C_dyn comes from a coarse grid, and the release conditions for every trial from the
superposition of the two modes (`forward.solve_ics`), which needs no search at all.
"""

from __future__ import annotations

import numpy as np

from annulus.match.forward import DropData, solve_ics
from annulus.physics.closed_form import cmalpha_from_precession

CDYN_GRID = (-0.30, -0.20, -0.14, -0.09, -0.05, -0.02, 0.02)
CMA_FACTORS = (0.95, 0.975, 1.0, 1.025, 1.05)


def precession_rate(data: DropData, t_from_s: float = 3.5) -> float:
    """Slow-mode precession rate in the building frame (rad/s), from the peak of the complex
    spectrum of ξ over the near-terminal part of the data.

    Only the slow mode's sense of rotation is searched (the fast K1 mode turns the other way),
    so a visible nutation does not capture the estimate.
    """
    sel = data.t_s >= min(t_from_s, data.t_s[len(data.t_s) // 2])
    t, xi = data.t_s[sel], data.xi_deg[sel]
    dt = float(np.median(np.diff(t)))
    tu = np.arange(t[0], t[-1], dt)
    z = np.interp(tu, t, xi.real) + 1j * np.interp(tu, t, xi.imag)
    z = (z - z.mean()) * np.hanning(len(z))
    nfft = 16 * (1 << int(np.ceil(np.log2(len(z)))))
    spec = np.abs(np.fft.fft(z, nfft)) ** 2
    f = np.fft.fftfreq(nfft, dt)
    # B-frame sense of the slow mode: with z up and the nose down, it turns counter-clockwise
    # seen from above for p > 0 (retrograde to the spin).
    sense = np.sign(data.p_rps) if data.p_rps != 0 else 0.0
    ok = (np.abs(f) < 3.0) & (np.abs(f) > 0.02)
    if sense:
        ok &= np.sign(f) == sense
    i = np.flatnonzero(ok)[np.argmax(spec[ok])]
    return float(2 * np.pi * f[i])


def _vertex(x: np.ndarray, y: np.ndarray) -> float:
    """Abscissa of the minimum of a parabola through the best point and its neighbours."""
    i = int(np.clip(np.argmin(y), 1, len(x) - 2))
    a, b, _ = np.polyfit(x[i - 1:i + 2], y[i - 1:i + 2], 2)
    if a <= 0:
        return float(x[np.argmin(y)])
    lo, hi = sorted((x[i - 1], x[i + 1]))
    return float(np.clip(-b / (2 * a), lo, hi))


def start_values(data: DropData, clalpha: float, nutation: bool = True,
                 refine_cmalpha: bool = False) -> dict[str, float]:
    """Starting values of all internal parameters (see `forward.NAMES`).

    Parameters
    ----------
    data : DropData
    clalpha : float
        C_Lα to hold during the search (the prior mean).
    nutation : bool
        Whether the fast-mode (coning) release condition is part of the model.
    refine_cmalpha : bool
        Also search C_mα over ±5% of the precession value (10 more runs; rarely needed, the
        spectral estimate is within about 1%).
    """
    m = data.model
    rate = precession_rate(data)
    sel = data.t_s >= 3.5
    if data.speed_fps is not None and np.isfinite(data.speed_fps[sel]).sum() > 10:
        V = float(np.nanmean(data.speed_fps[sel]))
    else:
        V = m.terminal_speed_fps()
    # φ2' in the paper's convention (rad/ft, negative for p > 0) is -rate/V.
    cma = cmalpha_from_precession(m, 2 * np.pi * data.p_rps, -rate / V, V)
    if not (-2.0 < cma < -0.005):
        cma = m.Cmalpha
    coeffs = {"Cmalpha": cma, "CLalpha": clalpha,
              "CD": data.cd_fall[0] if data.cd_fall is not None else m.CD}
    grid = np.array(CDYN_GRID)
    chi = np.array([solve_ics(data, dict(coeffs, Cdyn=c), nutation)[1] for c in grid])
    coeffs["Cdyn"] = _vertex(grid, chi)
    if refine_cmalpha:
        cg = cma * np.array(CMA_FACTORS)
        chi = np.array([solve_ics(data, dict(coeffs, Cmalpha=c), nutation)[1] for c in cg])
        coeffs["Cmalpha"] = _vertex(cg, chi)
    ics, _ = solve_ics(data, coeffs, nutation)
    return {**coeffs, **ics}
