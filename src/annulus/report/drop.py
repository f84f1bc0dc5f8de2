"""One drop's results as files: fit.json and diagnosis.json with their metadata, the figures
and report.md, which opens with the verdict (`annulus.report.verdict`) and its figure (the
model that describes the drop against the data, the rejected baseline beside it).

Every JSON document of a drop starts with `metadata`: drop id, model, annulus's version, the
schema version and the inputs' digest (`inputs_digest`). docs/outputs.md lists every key.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from annulus.footage.atomic import write_text
from annulus.report.verdict import Verdict

SCHEMA_VERSION = 1
BASELINE = "baseline 6-DOF (WORLD.md's model, no effect)"


def json_text(obj) -> str:
    """JSON as annulus writes it: indented, non-finite numbers as null, numpy scalars plain."""
    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, np.generic):
            return clean(x.item())
        return x
    return json.dumps(clean(obj), indent=2, default=float) + "\n"


def inputs_digest(manifest, memo_dir: Path | None = None) -> str:
    """SHA-256 of what a drop's results are computed from: the manifest's fields (not its
    path) and every clip's content (`annulus.cache.store.clip_digest`: frames and sidecar);
    a clip folder that is missing counts as missing. The same drop copied elsewhere has the
    same digest; a changed frame changes it."""
    import dataclasses

    from annulus.cache.store import clip_digest, key_of

    clips = {rel: (clip_digest(folder, memo_dir) if folder.is_dir() else "missing")
             for rel, folder in sorted(manifest.clip_dirs().items())}
    return key_of({"manifest": dataclasses.replace(manifest, path=None), "clips": clips})


def metadata(drop: str, model: str, digest: str | None) -> dict:
    """The keys every drop JSON document starts with."""
    from annulus import __version__

    return {"drop": drop, "model": model, "annulus_version": __version__,
            "schema_version": SCHEMA_VERSION, "inputs_digest": digest}


# the coefficients' one spelling in what users read (the code's names on the left)
SPELLING = {"Cdyn": "C_dyn", "Cmalpha": "C_malpha", "CLalpha": "C_Lalpha", "CD": "C_D",
            "Cmpalpha": "C_mpalpha", "Clp": "C_lp", "cdyn": "C_dyn", "clalpha": "C_Lalpha",
            "cdyn_given_clalpha": "C_dyn_given_C_Lalpha", "Cdyn_given_CLalpha": "C_dyn_given_C_Lalpha",
            "clalpha_prior": "C_Lalpha_prior",
            "profile_cdyn": "profile_C_dyn"}


def spelled(x):
    """`x` with every dict key and name list in `SPELLING` spelled as users read it."""
    if isinstance(x, dict):
        return {SPELLING.get(k, k): spelled(v) for k, v in x.items()}
    if isinstance(x, list):
        return [SPELLING.get(v, v) if isinstance(v, str) else spelled(v) for v in x]
    return x


def fit_document(fit, meta: dict) -> dict:
    """fit.json: the metadata, what this fit is, then `FitResult.to_json()` with the
    coefficients spelled C_dyn, C_malpha, C_Lalpha, C_D (`SPELLING`)."""
    body = {k: v for k, v in fit.to_json().items() if k not in ("model", "warnings")}
    return {**meta, "fit": BASELINE + ": the answer only when diagnosis.json names no cause",
            **spelled(body), "warnings": fit.to_json()["warnings"]}


def diagnosis_document(diag, meta: dict, verdict: Verdict) -> dict:
    """diagnosis.json: the metadata, the verdict, then `Diagnosis.to_json()`."""
    return {**meta, "verdict": verdict.to_json(), **diag.to_json()}


def describing_curves(fit, data, diag):
    """(xi of the model that describes the drop, its label, the rejected baseline's xi or
    None), complex deg at the data's samples."""
    from annulus.diagnose.xifit import model_xi
    from annulus.match.forward import predict

    base = predict(data, fit.theta)
    ext = diag.extended
    if diag.named_cause != "none" and ext is not None and diag.input is not None:
        f = ext.fit or diag.baseline
        inp = diag.input
        xi = model_xi(inp, f.theta, f.ext)
        # at the fit's own samples (the diagnosis's input may hold a subset)
        xi = np.interp(data.t_s, inp.data.t_s, xi.real) + 1j * np.interp(
            data.t_s, inp.data.t_s, xi.imag)
        return xi, f"extended model: baseline + {ext.effect}", base
    return base, "baseline 6-DOF fit", None


def write_tables(out: Path, fd) -> list[Path]:
    """A fused drop's tables in `out`: tracks/<profile>.csv, fused.csv and bias.json
    (`annulus.fuse.fuse.write_outputs`). Returns the paths written."""
    from annulus.fuse.fuse import write_outputs

    paths = [write_text(out / "tracks" / f"{p}.csv", ct.table.to_csv(
        index=False, float_format="%.6g", lineterminator="\n")) for p, ct in fd.cameras.items()]
    return paths + list(write_outputs(fd, out))


def write_drop(r, digest: str | None, later: Later) -> list[Path]:
    """The rest of one drop's files in `r.folder`, from its result
    (`annulus.pipeline.DropResult`): fit.json, diagnosis.json, the figures and report.md.
    Returns the paths written. `later(fn, *args)`: fn(*args) started where the figures are
    drawn, a thunk for its result (`annulus.pipeline.executor.later` on the run's pool)."""
    return write_drop_results(Path(r.folder), r.manifest, r.fused, r.fit, r.data,
                              r.diagnosis, r.speed_fps, digest, r.verdict, r.curves, later)


Later = Callable[..., Callable[[], Any]]


def _figure(later: Later, figure, *args, **kw) -> Callable[[], tuple[Path, str]]:
    """`figure(*args, **kw)` (of `annulus.report.figures`) drawn where `later` runs it
    (`figures.drawn`: no file written there) and written here when its result is asked for:
    the figures of a drop are drawn side by side on the pool's workers while this process
    writes the rest."""
    from annulus.report import figures

    pending = later(figures.drawn, figure, *args, **kw)
    return lambda: figures.written(pending())


def write_drop_results(out: Path, m, fd, fit, data, diag, speed_fps: float,
                       digest: str | None, v: Verdict, curves, later: Later) -> list[Path]:
    """fit.json, diagnosis.json, the figures and report.md of one drop in `out`, opening
    with the verdict `v`; returns the paths written. `later`: see `write_drop`."""
    from annulus.diagnose.residuals import body_lines_hz
    from annulus.match.forward import predict
    from annulus.report import figures

    meta = metadata(m.id, m.model.id, digest)
    paths = [write_text(out / "diagnosis.json", json_text(diagnosis_document(diag, meta, v))),
             write_text(out / "fit.json", json_text(fit_document(fit, meta)))]
    xi_model, label, xi_rejected = describing_curves(fit, data, diag)
    resid = data.xi_deg - predict(data, fit.theta)
    first = _figure(later, figures.verdict_figure, data.t_s, data.xi_deg, data.sigma_deg,
                    xi_model, label, xi_rejected, v.headline(), out / "verdict.png")
    figs = [_figure(later, figures.alpha_vs_impact, curves, out / "alpha_vs_impact.png",
                    rejected=v.baseline_failed),
            _figure(later, figures.alpha_beta, fd.table, out / "alpha_beta.png"),
            _figure(later, figures.residuals, data.t_s, resid,
                    body_lines_hz(m.model, fit.p_rps, speed_fps), out / "residuals.png")]
    aero = aero_section(fit, m.model, data, out, figs, later)
    diag_section = diagnosis_section(diag, m.model, speed_fps, out, later)
    first = first()
    lines = [f"# Drop {m.id}: {m.model.id} ({m.model.shape})", "", *v.markdown(),
             f"![{first[0].stem}]({first[0].name})", "", first[1], ""]
    cd, cm = fit.params["Cdyn"], fit.params["Cmalpha"]
    status = "rejected: see the verdict" if v.baseline_failed else "the answer"
    lines += [f"## The {BASELINE} ({status})", "",
              f"Roll rate {fit.p_rps:.3f} rps (nominal {m.nominal_roll_rps}).",
              (f"Baseline C_dyn = {cd.value:.4f} +- {cd.sigma:.4f}, baseline C_malpha = "
               f"{cm.value:.4f} +- {cm.sigma:.4f}; residual RMS {fit.rms_deg:.3f} deg over "
               f"{fit.n} samples{'' if fit.converged else ' (fit did not converge)'}."), ""]
    lines += aero
    lines += [f"**Warning:** {w}." for w in fit.warnings]
    lines += [f"Not identifiable: {k} ({v_})." for k, v_ in fit.not_identifiable.items()]
    lines += [""]
    if fd.paper is not None:
        lines += ["Paper quantities: " + ", ".join(
            f"{k} {v_:.4g}" for k, v_ in fd.paper.as_dict().items()
            if isinstance(v_, (int, float)) and math.isfinite(v_)), ""]
    flagged = [p for p, b in fd.bias.items() if isinstance(b, dict) and b.get("flagged")]
    lines += [f"Cameras used: {', '.join(fd.cameras)}; flagged: {', '.join(flagged) or 'none'}.",
              ""]
    lines += [f"Notes: {n}" for n in fd.notes] + [""]
    figs = [f() for f in figs]
    for path, text in figs:
        lines += [f"![{path.stem}]({path.name})", "", text, ""]
    diag_lines, diag_fig = diag_section()
    lines += diag_lines
    paths.append(write_text(out / "report.md", "\n".join(lines)))
    return paths + [f for path, _ in [first, *figs, diag_fig]
                    for f in (path, path.with_suffix(".pdf"))]


def aero_section(fit, model, data, out: Path, figs: list, later: Later) -> list[str]:
    """report.md's aerodynamics from the data: the fitted C_D, C_Lalpha, C_malpha beside
    the table's nominal values (the difference in sigmas), what carried each, and the swerve
    figure (its thunk appended to `figs`: `_figure`)."""
    from annulus.match.forward import predict_obs
    from annulus.report import figures

    rows = ["| coefficient | fitted | table (nominal) | difference |", "|---|---|---|---|"]
    for k in ("CD", "CLalpha", "Cmalpha"):
        e, nom = fit.params[k], float(getattr(model, k))
        z = (e.value - nom) / e.sigma if e.sigma > 0 else math.nan
        rows.append(f"| {SPELLING[k]} | {e.value:.4f} +- {e.sigma:.4f} | {nom:.4f} | "
                    f"{100 * (e.value / nom - 1):+.1f} % ({z:+.1f} sigma) |")
    ch = fit.channels
    carried = ["the complex yaw"] + (["the c.g.'s swerve"] if "lateral_path" in ch else []) \
        + (["the fall (C_D)"] if "fall" in ch else [])
    lines = ["### Aerodynamics from the data", "",
             ("Fitted with " + ", ".join(carried) + "; the table's values enter only as weak "
              "priors (3 %, 15 %, 5 % of nominal)."), "", *rows, ""]
    e2 = fit.eq2
    if e2 is not None and math.isfinite(e2["C_dyn"]):
        lines += [(f"Eq. (2) check: the slow mode grows {1e3 * e2['growth_per_ft']:.3f} +- "
                   f"{1e3 * e2['sigma_growth_per_ft']:.3f} per 1000 ft after "
                   f"{e2['t_from_s']:g} s; with the fitted {SPELLING['CLalpha']} "
                   f"({e2['C_Lalpha_used']:.3f}) that is {SPELLING['Cdyn']} = {e2['C_dyn']:.4f} +- "
                   f"{e2['sigma_C_dyn']:.4f} (closed form, linearised at "
                   f"{e2['mean_speed_fps']:.1f} ft/s); with the table's "
                   f"({e2['C_Lalpha_table']:.3f}) it would read {e2['C_dyn_table_C_Lalpha']:.4f}."),
                  ""]
    if "lateral_path" not in ch:
        lines += [("No c.g. path in the track: C_Lalpha rests on its table prior, and "
                   "C_dyn's sigma carries that prior's width."), ""]
    elif data is not None and data.has_path:
        _, sim = predict_obs(data, fit.theta)
        if sim is not None:
            figs.append(_figure(later, figures.swerve, data.cg_t_s, data.cg_xy_ft, sim,
                                data.cg_sigma_ft, out / "swerve.png"))
    return lines


def diagnosis_section(diag, model, V: float, out: Path, later: Later
                      ) -> Callable[[], tuple[list[str], tuple[Path, str]]]:
    """report.md's diagnosis, as a thunk for (its lines, its figure's path and text): the
    named cause, the evidence, the gain, the candidates, and the figure of both models
    against the measurement (drawn by `later`: `_figure`)."""
    from annulus.diagnose.residuals import body_lines_hz
    from annulus.diagnose.xifit import model_xi
    from annulus.report import figures

    j = diag.to_json()
    inp, b = diag.input, diag.baseline
    xb = model_xi(inp, b.theta, b.ext)
    xe = None
    if diag.extended is not None and diag.extended.fit is not None:
        xe = model_xi(inp, diag.extended.fit.theta, diag.extended.fit.ext)
    lines_hz = body_lines_hz(model, inp.data.p_rps, V)
    fig = _figure(later, figures.diagnosis, inp.data.t_s, inp.data.xi_deg, xb, xe,
                  diag.named_cause, lines_hz, diag.noise_floor_deg, out / "diagnosis.png")
    out_lines = ["## Discrepancy diagnosis", "", f"Named cause: **{diag.named_cause}**.", "",
                 j["evidence"], ""]
    if j["gain"]:
        g, e, bb = j["gain"], j["extended"], j["baseline"]
        out_lines += [
            f"| | baseline (the diagnosis's refit) | extended ({e['effect']}) |",
            "|---|---|---|",
            f"| residual RMS (deg) | {bb['rms_deg']:.3f} | {e['rms_deg']:.3f} |",
            f"| noise floor (deg) | {j['noise_floor_deg']:.3f} | {j['noise_floor_deg']:.3f} |",
            (f"| C_dyn | {bb['C_dyn']:.4f} +- {bb['C_dyn_sigma']:.4f} | "
             f"{e['C_dyn']:.4f} +- {e['C_dyn_sigma']:.4f} |"),
            f"| C_malpha | {bb['C_malpha']:.4f} | {e['C_malpha']:.4f} |", "",
            f"Gain: RMS ratio {g['rms_ratio']:.3f}, delta BIC {g['delta_bic']:.0f}. "
            "Effect parameters: " + ", ".join(
                f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                for k, v in e["params"].items() if v is not None) + ".", ""]
    out_lines += ["Candidates (delta BIC over the baseline): " + ", ".join(
        f"{c['effect']} {c['delta_bic']:.1f}" for c in j["candidates"]
        if c["delta_bic"] is not None) + ".", ""]

    def with_figure() -> tuple[list[str], tuple[Path, str]]:
        path, text = fig()
        return [*out_lines, f"![{path.stem}]({path.name})", "", text, ""], (path, text)
    return with_figure
