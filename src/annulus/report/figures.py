"""Figures of one drop (and of a campaign), as PNG and PDF, each with a sentence saying what it
shows.

- the verdict: the model that describes the drop against the data, the rejected baseline
  beside it (report.md's first figure);
- alpha_t against time to impact, measured points with simulated curves (Jaffe 1971 Figs. 5-7);
- the alpha-beta motion (Fig. 2);
- residuals of the best fit and their spectrum with signed frequency, the body's own
  frequencies marked;
- a campaign's C_dyn against roll rate, per model (Fig. 8).
"""

from __future__ import annotations

import contextvars
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from annulus.footage.atomic import write_bytes

_KEPT: contextvars.ContextVar[dict | None] = contextvars.ContextVar("kept", default=None)


def _subplots(*args, **kw):
    """pyplot.subplots, with matplotlib loaded at a process's first figure: a process whose
    figures are drawn on a pool's workers (`drawn`) never loads it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kw)


def _save(fig, path: Path) -> Path:
    """The figure as PNG at `path` and as PDF beside it (same name, .pdf); no time stamps in
    either, so a re-run writes the same bytes. Inside `drawn` the bytes are kept, not
    written."""
    import io

    import matplotlib.pyplot as plt

    png, pdf = io.BytesIO(), io.BytesIO()
    fig.savefig(png, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    fig.savefig(pdf, format="pdf", bbox_inches="tight",
                metadata={"CreationDate": None, "Creator": None, "Producer": None})
    plt.close(fig)
    kept = _KEPT.get()
    if kept is not None:
        kept[Path(path)] = (png.getvalue(), pdf.getvalue())
        return Path(path)
    return written(Drawn(Path(path), "", png.getvalue(), pdf.getvalue()))[0]


@dataclass(frozen=True)
class Drawn:
    """A figure drawn in memory (`drawn`): where it goes, its text, its PNG and PDF."""

    path: Path
    text: str
    png: bytes
    pdf: bytes


def drawn(figure: Callable[..., tuple[Path, str]], *args, **kw) -> Drawn:
    """`figure(*args, **kw)` (one of this module's figures) drawn without writing a file, so
    that a worker process can draw it and the process that owns the outputs write it
    (`written`): the same bytes as drawn there."""
    token = _KEPT.set({})
    try:
        path, text = figure(*args, **kw)
        png, pdf = _KEPT.get()[path]
    finally:
        _KEPT.reset(token)
    return Drawn(path, text, png, pdf)


def written(d: Drawn) -> tuple[Path, str]:
    """A drawn figure's PNG and PDF written (atomically); (its path, its text)."""
    write_bytes(d.path.with_suffix(".pdf"), d.pdf)
    return write_bytes(d.path, d.png), d.text


def verdict_figure(t: np.ndarray, xi_obs: np.ndarray, sigma: np.ndarray, xi_model: np.ndarray,
                   label: str, xi_rejected: np.ndarray | None, headline: str, path: Path
                   ) -> tuple[Path, str]:
    """alpha_t = |xi| of the data, of the model that describes the drop and (when it was
    rejected) of the baseline, over the data's own time span."""
    fig, ax = _subplots(figsize=(7.5, 4.2))
    ax.errorbar(t, np.abs(xi_obs), yerr=sigma, fmt=".", ms=2, lw=0.4, color="0.35",
                label="measured (fused)", zorder=1)
    if xi_rejected is not None:
        ax.plot(t, np.abs(xi_rejected), lw=1.0, ls="--", color="0.55",
                label="baseline 6-DOF fit (rejected)", zorder=2)
    ax.plot(t, np.abs(xi_model), lw=1.8, color="tab:red", label=label, zorder=3)
    ax.set_xlim(float(np.min(t)), float(np.max(t)))
    ax.set_xlabel("time since release (s)")
    ax.set_ylabel("total angle of attack alpha_t (deg)")
    ax.set_title(headline, fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    text = (f"The verdict's model ({label}, red) against the fused alpha_t over the measured "
            "span" + ("; dashed, the baseline 6-DOF fit the verdict rejects." if
                      xi_rejected is not None else "."))
    return _save(fig, path), text


def alpha_vs_impact(curves: pd.DataFrame, path: Path, rejected: bool = False
                    ) -> tuple[Path, str]:
    """The curves over the data's span only (a simulation run back before the first sample
    says nothing the data can check)."""
    fig, ax = _subplots(figsize=(7.5, 4.2))
    data = curves[curves.curve == "data"]
    lo, hi = data.t_to_impact_s.min(), data.t_to_impact_s.max()
    ax.errorbar(data.t_to_impact_s, data.alpha_t_deg, yerr=data.sigma_alpha_deg, fmt=".",
                ms=2, lw=0.5, color="0.2", label="measured (fused)", zorder=1)
    sims = curves[(curves.curve != "data") & curves.t_to_impact_s.between(lo, hi)]
    for name, g in sims.groupby("curve", sort=False):
        what = ("baseline fit" + (" (rejected)" if rejected else "") if name == "fit"
                else f"bracket, {name}")
        ax.plot(g.t_to_impact_s, g.alpha_t_deg, lw=2.0 if name == "fit" else 1.2,
                ls="-" if name == "fit" else "--", label=f"6-DOF {what}")
    ax.invert_xaxis()
    ax.set_xlabel("time to impact (s)")
    ax.set_ylabel("total angle of attack alpha_t (deg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    text = ("alpha_t against time to impact, as in the paper's Figs. 5-7: the fused measurement "
            "with the baseline 6-DOF's best fit and the paper's bracket of constant C_dyn"
            + (" (the baseline is rejected: see the verdict)." if rejected else "."))
    return _save(fig, path), text


def alpha_beta(fused: pd.DataFrame, path: Path) -> tuple[Path, str]:
    a = np.radians(fused.alpha_t_deg.to_numpy())
    ph = np.radians(fused.phase_deg.to_numpy())
    fig, ax = _subplots(figsize=(5, 5))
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
    fig, (a1, a2) = _subplots(2, 1, figsize=(7.5, 6))
    a1.plot(t, r.real, lw=0.6, label="x component")
    a1.plot(t, r.imag, lw=0.6, label="y component")
    a1.set_xlabel("time since release (s)")
    a1.set_ylabel("residual (deg)")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    if len(r) > 16:
        _spectrum_panel(a2, [(t, r, "residual", None)], lines_hz)
    text = ("Residuals of the best fit and their spectrum with signed frequency, so a line "
            "turning with the roll is told from one against it; dotted: the body's own rates.")
    return _save(fig, path), text


def swerve(t: np.ndarray, obs_xy: np.ndarray, sim_xy: np.ndarray, sigma: np.ndarray,
           path: Path) -> tuple[Path, str]:
    """The c.g.'s lateral path (ft, B) measured and fitted, each less the best straight line
    through the measured one's difference from the fit (what the fit itself removes)."""
    tt = t - t.mean()
    A = np.column_stack([np.ones_like(tt), tt]) / sigma[:, None]
    line = np.column_stack([np.ones_like(tt), tt]) @ np.linalg.lstsq(
        A, (obs_xy - sim_xy) / sigma[:, None], rcond=None)[0]
    fig, axes = _subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, ("x", "y"))):
        ax.plot(t, 12 * (obs_xy[:, k] - line[:, k]), lw=0.7, label="measured (fused)")
        ax.plot(t, 12 * sim_xy[:, k], lw=1.0, ls="--", label="fitted 6-DOF")
        ax.set_ylabel(f"c.g. {name} (in)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time since release (s)")
    text = ("The swerve: the c.g.'s lateral path, measured (fused cameras, less the best "
            "straight line, which the fit does not ask the lift to explain) and the fitted "
            "6-DOF's. The lift turns with the precession and the path circles with it; its "
            "size carries C_Lalpha.")
    return _save(fig, path), text


def _spectrum_panel(ax, series, lines_hz: dict[str, float]) -> None:
    """Signed-frequency amplitude spectra (diagnose.residuals.signed_spectrum) of complex
    series [(t, z, label, colour)], the body's own rates marked."""
    from annulus.diagnose.residuals import signed_spectrum

    for t, z, label, colour in series:
        f, a = signed_spectrum(t, z)
        ax.semilogy(f, a + 1e-6, lw=0.7, label=label, color=colour)
    for name, hz in lines_hz.items():
        if math.isfinite(hz):
            ax.axvline(hz, color="r", lw=0.6, ls=":")
            ax.text(hz, ax.get_ylim()[1], name, rotation=90, va="top", fontsize=7)
    ax.set_xlim(-5, 5)
    lo, hi = ax.get_ylim()
    ax.set_ylim(max(lo, hi * 1e-5), hi)
    ax.set_xlabel("signed frequency (Hz; + counter-clockwise seen from above)")
    ax.set_ylabel("amplitude (deg)")
    ax.grid(alpha=0.3)
    if len(series) > 1:
        ax.legend(fontsize=8, loc="lower left")


def diagnosis(t: np.ndarray, xi_obs: np.ndarray, xi_base: np.ndarray,
              xi_ext: np.ndarray | None, named: str, lines_hz: dict[str, float],
              noise_deg: float, path: Path) -> tuple[Path, str]:
    """The baseline and the extended model against the measurement, and the residual
    spectra of both."""
    fig, (a1, a2) = _subplots(2, 1, figsize=(7.5, 6.5))
    a1.plot(t, np.abs(xi_obs), ".", ms=1.5, color="0.3", label="measured (fused)")
    a1.plot(t, np.abs(xi_base), lw=1.2, color="tab:blue", label="baseline fit")
    if xi_ext is not None:
        a1.plot(t, np.abs(xi_ext), lw=1.2, color="tab:red", label=f"extended: {named}")
    a1.set_xlabel("time since release (s)")
    a1.set_ylabel("alpha_t (deg)")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    series = [(t, xi_obs - xi_base, "baseline residual", "tab:blue")]
    if xi_ext is not None:
        series.append((t, xi_obs - xi_ext, f"residual with {named}", "tab:red"))
    _spectrum_panel(a2, series, lines_hz)
    # white noise of sigma per component under a Hann window: sigma (3/N)^½
    a2.axhline(noise_deg * math.sqrt(3 / len(t)), color="0.5", lw=0.8, ls="--")
    text = (f"The baseline simulation (blue) and the model extended by the named cause, "
            f"{named} (red), against the fused alpha_t; below, the residual spectra with "
            "signed frequency, the body's own rates dotted and the white-noise level of the "
            "measurement dashed." if xi_ext is not None else
            "The baseline simulation against the fused alpha_t and its residual spectrum: "
            "no effect was named, so there is no extended model.")
    return _save(fig, path), text


def _short(name) -> str:
    """A drop's label on a figure: "drop16" -> "16"."""
    s = str(name)
    return s[4:] if s.startswith("drop") and len(s) > 4 else s


CDYN_RANGE = (-0.45, 0.25)  # per rad: values outside are drawn at the edge with their number
MODEL_STYLE = {"model1": ("tab:blue", "o"), "model2": ("tab:orange", "s"),
               "model3": ("tab:green", "D"), "cone45": ("tab:red", "^"),
               "cone515": ("tab:purple", "v"), "cone70": ("tab:brown", "P")}


def cdyn_vs_roll(drops: pd.DataFrame, campaigns: dict[str, tuple[float, float] | None] | None,
                 path: Path) -> tuple[Path, str]:
    """C_dyn against roll rate, one colour and marker per model (as the paper's Fig. 8).

    Parameters
    ----------
    drops : DataFrame
        A row per drop: drop, model, p_rps, sigma_p_rps (optional), Cdyn, sigma_Cdyn (the
        fit, C_Lα under its prior) and optionally Cdyn_cond, sigma_Cdyn_cond (C_Lα held at
        the table value, as the paper's simulations did), drawn in a second panel.
    campaigns : dict, optional
        Per model the campaign fit's shared (C_dyn, sigma) or None, drawn as a dashed line
        and a 1-sigma band over the model's roll rates (first panel).

    Notes
    -----
    Models are nudged apart in p by up to +-0.03 rev/s so that drops at the same roll rate
    stay legible; the error bars are the fits' 1-sigma. The C_dyn axis spans the data but no
    more than `CDYN_RANGE`: a fit outside it (one that failed, or a drop the baseline model
    does not describe) is drawn as an arrowhead at the edge, labelled with its value.
    """
    has_cond = "Cdyn_cond" in drops and np.isfinite(drops["Cdyn_cond"].to_numpy(float)).any()
    panels = [("Cdyn", "sigma_Cdyn", "single-drop fit (C_Lalpha under its prior)")]
    if has_cond:
        panels.append(("Cdyn_cond", "sigma_Cdyn_cond",
                       "C_Lalpha held at the table value (the paper's reading)"))
    fig, axes = _subplots(1, len(panels), figsize=(6.2 * len(panels), 5.6), sharey=True,
                             squeeze=False, layout="constrained")
    others = iter(["tab:pink", "tab:gray", "tab:olive", "tab:cyan"])
    models = list(dict.fromkeys(drops.model))
    styles = {m: MODEL_STYLE.get(m) or (next(others, "k"), "o") for m in models}
    nudge = {m: 0.03 * (2 * i / max(len(models) - 1, 1) - 1) if len(models) > 1 else 0.0
             for i, m in enumerate(models)}
    for ax, (col, scol, title) in zip(axes[0], panels):
        for mid in models:
            g = drops[drops.model == mid].sort_values("p_rps")
            color, marker = styles[mid]
            x = g.p_rps.to_numpy(float) + nudge[mid]
            xerr, yerr = (None if c not in g else g[c].to_numpy(float)
                          for c in ("sigma_p_rps", scol))
            y = g[col].to_numpy(float)
            inside = (y >= CDYN_RANGE[0]) & (y <= CDYN_RANGE[1])
            ax.errorbar(x[inside], y[inside], yerr=None if yerr is None else yerr[inside],
                        xerr=None if xerr is None else xerr[inside], fmt=marker, ms=7,
                        color=color, capsize=3, lw=1.0,
                        label=f"{mid} (drops {', '.join(map(_short, g['drop']))})")
            for k, (xi, yi, name) in enumerate(zip(x, y, g["drop"])):
                if not np.isfinite(yi):
                    continue
                text, at = _short(name), yi
                offset = (6, -11) if k % 2 == 0 else (-14, 5)
                if not CDYN_RANGE[0] <= yi <= CDYN_RANGE[1]:
                    offset = (8, -3)
                    at = float(np.clip(yi, *CDYN_RANGE))
                    ax.plot([xi], [at], marker="v" if yi < at else "^", ms=9, color=color,
                            ls="none")
                    text = f"{_short(name)}: {yi:.2f}"
                ax.annotate(text, (xi, at), textcoords="offset points", xytext=offset,
                            fontsize=7, color=color)
            camp = (campaigns or {}).get(mid)
            if col == "Cdyn" and camp is not None and np.isfinite(camp[0]):
                v, sd = camp
                lo, hi = float(g.p_rps.min()) - 0.1, float(g.p_rps.max()) + 0.1
                ax.plot([lo, hi], [v, v], ls="--", lw=1.2, color=color)
                if np.isfinite(sd):
                    ax.fill_between([lo, hi], v - sd, v + sd, color=color, alpha=0.12, lw=0)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_xlabel("roll rate p (rev/s)")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("C_dyn = C_mq + C_malpha_dot (per rad)")
    lo, hi = axes[0][0].get_ylim()
    axes[0][0].set_ylim(max(lo, CDYN_RANGE[0] - 0.03), min(hi, CDYN_RANGE[1] + 0.03))
    handles, labels = axes[0][0].get_legend_handles_labels()
    if campaigns and any(v is not None for v in campaigns.values()):
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="0.3", ls="--"))
        labels.append("campaign fit of the model (shared C_dyn), 1-sigma band")
    fig.legend(handles, labels, loc="outside lower center", ncol=min(3, len(labels)),
               fontsize=8)
    fig.suptitle("C_dyn against roll rate (cf. Jaffe 1971, Fig. 8); more negative is more "
                 "stable", fontsize=10)
    text = ("C_dyn fitted to each drop against its measured roll rate, one colour per model, "
            "with 1-sigma error bars (more negative is more stable)"
            + ("; right, the same with C_Lalpha held at the table value as the paper did"
               if has_cond else "") + "; dashed: each model's campaign fit.")
    return _save(fig, path), text
