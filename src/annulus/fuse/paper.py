"""The paper's own numbers from a fused track: precession rate, roll rate and Eq. (2)'s C_mα.

Jaffe (1971) measured drop 16's precession "by measuring the rotational motion of the center
light with respect to the apparent model center" (0.534 rps), turned it into a spatial rate
with the mean speed from the side cameras (-0.0520 rad/ft), and solved Eq. (2)'s
φ2' = ½[P - (P² - 4M)^½] for C_mα (M = ρ A d C_mα / 2I, P = I_x p / I V): -0.14.

Here the precession rate is the slope of the fused, unwrapped phase against time (rps) and
against the fitted distance flown (rad/ft) over a window near terminal speed, where alpha_t is
large enough for the phase to mean something. Signs follow docs/physics.md: with p > 0 the
slow mode turns counter-clockwise seen from above and the B-frame phase grows at -φ2' V, so
φ2' = -dphase/dx. Uncertainties come from 0.5-s block means of the fit residuals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from annulus.physics.closed_form import cmalpha_from_precession
from annulus.world.registry import Model

MIN_ALPHA_DEG = 1.5
BLOCK_S = 0.5


@dataclass(frozen=True)
class PaperQuantities:
    """Rates over [t_from_s, t_to_s]."""

    t_from_s: float
    t_to_s: float
    n_samples: int
    precession_rps: float          # dphase/dt / 2 pi (positive: counter-clockwise from above)
    sigma_precession_rps: float
    phi2_rad_ft: float             # Eq. (2)'s phi2' = -dphase/dx
    sigma_phi2_rad_ft: float
    mean_speed_fps: float
    roll_rps: float                # mean p = omega . x_b over the window
    sigma_roll_rps: float
    cmalpha_eq2: float             # from phi2' (phase against distance)
    sigma_cmalpha: float
    cmalpha_eq2_paper: float       # the paper's way: -2 pi rps / mean speed

    @property
    def roll_rad_s(self) -> float:
        return 2 * math.pi * self.roll_rps

    def as_dict(self) -> dict:
        d = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in self.__dict__.items()}
        d["roll_rad_s"] = round(self.roll_rad_s, 5)
        return d


def block_slope(x: np.ndarray, y: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of y on x and its error from block means of the residuals."""
    A = np.column_stack([np.ones_like(x), x - x.mean()])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ c
    blk = np.floor((t - t[0]) / BLOCK_S).astype(int)
    nb = len(np.unique(blk))
    # residual variance of a block mean, spread back over the points it covers
    bm = np.array([r[blk == k].mean() for k in np.unique(blk)])
    s2 = float(np.mean(bm ** 2)) * len(r) / max(nb, 1)
    var = s2 / float(((x - x.mean()) ** 2).sum())
    return float(c[1]), math.sqrt(max(var, 0.0))


def paper_quantities(fused: pd.DataFrame, model: Model, density: float, t_from: float = 3.0,
                     t_to: float | None = None) -> PaperQuantities | None:
    """Precession and roll rates and Eq. (2)'s C_mα from the fused table (t_s, x_ft,
    speed_fps, alpha_t_deg, phase_deg, p_rps) over [t_from, t_to]."""
    t_to = float(fused.t_s.max()) if t_to is None else t_to
    d = fused[(fused.t_s >= t_from) & (fused.t_s <= t_to)]
    ok = (np.isfinite(d.phase_deg) & np.isfinite(d.x_ft) & (d.alpha_t_deg >= MIN_ALPHA_DEG)
          ).to_numpy()
    if ok.sum() < 50:
        return None
    t = d.t_s.to_numpy()[ok]
    ph = np.unwrap(np.radians(d.phase_deg.to_numpy()[ok]))
    x = d.x_ft.to_numpy()[ok]
    w_t, s_t = block_slope(t, ph, t)
    w_x, s_x = block_slope(x, ph, t)
    V = float(np.mean(d.speed_fps.to_numpy()[ok]))
    pr = d.p_rps.to_numpy()
    pok = np.isfinite(pr)
    if pok.sum() > 20:
        tp = d.t_s.to_numpy()[pok]
        blk = np.floor((tp - tp[0]) / BLOCK_S).astype(int)
        bm = np.array([pr[pok][blk == k].mean() for k in np.unique(blk)])
        p_rps = float(pr[pok].mean())
        sp_rps = float(np.std(bm, ddof=1) / math.sqrt(len(bm))) if len(bm) > 2 else math.nan
    else:
        p_rps, sp_rps = math.nan, math.nan
    phi2 = -w_x
    p_rad = 2 * math.pi * p_rps
    cma = cmalpha_from_precession(model, p_rad, phi2, V, density)
    h = max(s_x, 1e-6)
    dc_dphi = (cmalpha_from_precession(model, p_rad, phi2 + h, V, density) - cma) / h
    hp = max(2 * math.pi * sp_rps, 1e-6) if math.isfinite(sp_rps) else 1e-6
    dc_dp = (cmalpha_from_precession(model, p_rad + hp, phi2, V, density) - cma) / hp
    sig_c = math.hypot(dc_dphi * s_x, dc_dp * 2 * math.pi * (sp_rps if math.isfinite(sp_rps)
                                                              else 0.0))
    paper_way = cmalpha_from_precession(model, p_rad, -w_t / V, V, density)
    return PaperQuantities(t_from, t_to, int(ok.sum()), w_t / (2 * math.pi),
                           s_t / (2 * math.pi), phi2, s_x, V, p_rps, sp_rps, cma, sig_c,
                           paper_way)
