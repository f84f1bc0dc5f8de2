"""Figures of one drop, as PNG, each with a sentence saying what it shows.

- alpha_t against time to impact, measured points with simulated curves (Jaffe 1971 Figs. 5-7);
- the alpha-beta motion (Fig. 2);
- residuals of the best fit and their spectrum with signed frequency, the body's own
  frequencies marked.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from annulus.footage.atomic import write_bytes


def _save(fig, path: Path) -> Path:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return write_bytes(path, buf.getvalue())


def alpha_vs_impact(curves: pd.DataFrame, path: Path) -> tuple[Path, str]:
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    data = curves[curves.curve == "data"]
    ax.errorbar(data.t_to_impact_s, data.alpha_t_deg, yerr=data.sigma_alpha_deg, fmt=".",
                ms=2, lw=0.5, color="0.2", label="measured (fused)", zorder=1)
    for name, g in curves[curves.curve != "data"].groupby("curve", sort=False):
        ax.plot(g.t_to_impact_s, g.alpha_t_deg, lw=2.0 if name == "fit" else 1.2,
                ls="-" if name == "fit" else "--", label=f"6-DOF, {name}")
    ax.invert_xaxis()
    ax.set_xlabel("time to impact (s)")
    ax.set_ylabel("total angle of attack alpha_t (deg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    text = ("alpha_t against time to impact, as in the paper's Figs. 5-7: the fused measurement "
            "with the best-fit 6-DOF and the paper's bracket of constant C_dyn.")
    return _save(fig, path), text


def alpha_beta(fused: pd.DataFrame, path: Path) -> tuple[Path, str]:
    a = np.radians(fused.alpha_t_deg.to_numpy())
    ph = np.radians(fused.phase_deg.to_numpy())
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(np.degrees(a * np.cos(ph)), np.degrees(a * np.sin(ph)), lw=0.7)
    ax.set_aspect("equal")
    ax.set_xlabel("alpha_t cos(phase), toward +x of B (deg)")
    ax.set_ylabel("alpha_t sin(phase), toward +y of B (deg)")
    ax.grid(alpha=0.3)
    text = ("The alpha-beta motion (as in Fig. 2): the axis's tilt from the flight path in the "
            "building's axes; near-circular growth is the slow precession mode.")
    return _save(fig, path), text


def residuals(t: np.ndarray, r_deg: np.ndarray, lines_hz: dict[str, float], path: Path
              ) -> tuple[Path, str]:
    """r_deg: complex residual (measured minus fitted complex yaw), degrees."""
    ok = np.isfinite(r_deg)
    t, r = t[ok], r_deg[ok]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 6))
    a1.plot(t, r.real, lw=0.6, label="x component")
    a1.plot(t, r.imag, lw=0.6, label="y component")
    a1.set_xlabel("time since release (s)")
    a1.set_ylabel("residual (deg)")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    if len(r) > 16:
        dt = float(np.median(np.diff(t)))
        z = (r - r.mean()) * np.hanning(len(r))
        f = np.fft.fftshift(np.fft.fftfreq(len(z), dt))
        S = np.fft.fftshift(np.abs(np.fft.fft(z))) / len(z)
        a2.semilogy(f, S + 1e-9, lw=0.7)
        for name, hz in lines_hz.items():
            if math.isfinite(hz):
                a2.axvline(hz, color="r", lw=0.6, ls=":")
                a2.text(hz, a2.get_ylim()[1], name, rotation=90, va="top", fontsize=7)
        a2.set_xlim(-5, 5)
    a2.set_xlabel("signed frequency (Hz; + counter-clockwise seen from above)")
    a2.set_ylabel("amplitude (deg)")
    a2.grid(alpha=0.3)
    text = ("Residuals of the best fit and their spectrum with signed frequency, so a line "
            "turning with the roll is told from one against it; dotted: the body's own rates.")
    return _save(fig, path), text
