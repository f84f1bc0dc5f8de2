"""A campaign's outputs: several analysed drops to campaign.json, cdyn_vs_roll.png and
campaign.md (annulus-drop with more than one manifest).

Drops are grouped by model; each model with two drops or more gets a campaign fit
(`annulus.match.fit_campaign`: C_dyn, C_mα, C_Lα shared by the model's drops, their roll rates
breaking the single drop's C_Lα-C_dyn degeneracy). Every drop is a point of the Fig. 8-style
figure, C_dyn against roll rate.

campaign.json::

    {"named_cause": "magnus" | "none" (a dict per model when there are several),
     "cdyn_vs_roll": [{"drop", "model", "p_rps", "sigma_p_rps", "nominal_roll_rps",
                       "C_dyn", "sigma" (of C_dyn: the baseline fit's),
                       "C_dyn_given_C_Lalpha": {C_Lalpha, value, sigma},
                       "C_malpha": {value, sigma}, "C_Lalpha": {value, sigma}, "rms_deg", "n",
                       "converged", "warnings", "report"}, ...],
     "campaigns": {"<model>": {"drops": [ids], "campaign_fit": {...} or null, "note": str,
                               "diagnosis": {named_cause, cdyn_vs_roll, baseline, extended,
                                             gain, evidence} or null}},
     "figure": "cdyn_vs_roll.png"}

`campaign_fit` is `CampaignResult.to_json()` with the coefficients spelled as above (params, correlation, per-drop release
conditions, convergence, what is not identifiable).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from annulus.footage.atomic import write_text


def _est(e) -> dict:
    return {"value": float(e.value), "sigma": float(e.sigma)}


def drop_rows(results: list, out: Path) -> list[dict]:
    """A row of campaign.json's cdyn_vs_roll per drop result (`annulus.pipeline.DropResult`:
    id, model, fit, data, nominal_roll_rps, folder)."""
    rows = []
    for r in results:
        fit, data = r.fit, r.data
        cond = fit.cdyn_given_clalpha
        folder = Path(r.folder)
        try:
            rel = folder.relative_to(out)
        except ValueError:
            rel = folder
        rows.append({"drop": r.id, "model": r.model.id, "p_rps": float(fit.p_rps),
                     "sigma_p_rps": float(getattr(data, "p_sigma_rps", math.nan)),
                     "nominal_roll_rps": r.nominal_roll_rps,
                     "Cdyn": fit.params["Cdyn"].value, "sigma": fit.params["Cdyn"].sigma,
                     "Cdyn_given_CLalpha": {k: float(cond[k]) for k in ("clalpha", "value",
                                                                        "sigma")},
                     "Cmalpha": _est(fit.params["Cmalpha"]),
                     "CLalpha": _est(fit.params["CLalpha"]),
                     "rms_deg": fit.rms_deg, "n": int(fit.n), "converged": bool(fit.converged),
                     "warnings": list(fit.warnings), "report": str(rel / "report.md")})
    return rows


def campaign_fits(results: list, fit_campaign) -> dict[str, dict]:
    """Per model: its drops and the campaign fit (None with a note when it has one drop or
    the fit fails). `fit_campaign(datas)` is the (cached) campaign fit."""
    from annulus.errors import InputError

    out: dict[str, dict] = {}
    for mid in dict.fromkeys(r.model.id for r in results):
        group = [r for r in results if r.model.id == mid]
        entry: dict = {"drops": [r.id for r in group], "campaign_fit": None, "note": ""}
        if len(group) < 2:
            entry["note"] = "one drop: no campaign fit"
        else:
            try:
                camp = fit_campaign([r.data for r in group])
                entry["campaign_fit"] = camp.to_json()
                entry["result"] = camp
                entry["note"] = f"C_dyn, C_malpha, C_Lalpha shared by {len(group)} drops"
            except (ValueError, ArithmeticError, np.linalg.LinAlgError, InputError) as e:
                entry["note"] = f"campaign fit failed: {e}"
            entry["diagnosis"] = campaign_diagnosis(group)
        out[mid] = entry
    return out


def campaign_diagnosis(group: list) -> dict | None:
    """Does C_dyn depend on roll rate, and does a Magnus moment explain it
    (`annulus.diagnose.campaign`)? From the drops' own diagnoses."""
    from annulus.diagnose.campaign import diagnose_campaign

    diags = [r.diagnosis for r in group]
    if any(d is None or d.input is None for d in diags):
        return None
    return diagnose_campaign([d.input for d in diags], [d.baseline for d in diags])


def write_campaign(out: Path, results: list, fit_campaign, json_text) -> dict:
    """campaign.json, cdyn_vs_roll.png and campaign.md in out; returns the JSON document.
    `json_text(obj)` renders JSON (non-finite numbers as null)."""
    from annulus.report import figures

    rows = drop_rows(results, out)
    camps = campaign_fits(results, fit_campaign)
    table = pd.DataFrame({
        "drop": [r["drop"] for r in rows], "model": [r["model"] for r in rows],
        "p_rps": [r["p_rps"] for r in rows], "sigma_p_rps": [r["sigma_p_rps"] for r in rows],
        "Cdyn": [r["Cdyn"] for r in rows], "sigma_Cdyn": [r["sigma"] for r in rows],
        "Cdyn_cond": [r["Cdyn_given_CLalpha"]["value"] for r in rows],
        "sigma_Cdyn_cond": [r["Cdyn_given_CLalpha"]["sigma"] for r in rows]})
    shared = {m: ((c["result"].value("Cdyn"), c["result"].sigma("Cdyn"))
                  if c.get("result") is not None else None) for m, c in camps.items()}
    fig, caption = figures.cdyn_vs_roll(table, shared, out / "cdyn_vs_roll.png")
    named = {m: (c.get("diagnosis") or {}).get("named_cause", "none")
             for m, c in camps.items()}
    doc = {"named_cause": named[next(iter(named))] if len(named) == 1 else named,
           "cdyn_vs_roll": rows,
           "campaigns": {m: {k: v for k, v in c.items() if k != "result"}
                         for m, c in camps.items()},
           "figure": fig.name}
    from annulus.report.drop import spelled

    doc = spelled(doc)   # the coefficients as users read them: C_dyn, C_malpha, C_Lalpha
    write_text(out / "campaign.json", json_text(doc))
    title = f"# Campaign: {len(rows)} drops of {len(camps)} model{'s' if len(camps) != 1 else ''}"
    head = ("| drop | model | p (rps) | verdict | baseline C_dyn (fit) | baseline C_dyn, "
            "C_Lalpha at table value | baseline residual RMS (deg) | report |")
    lines = [title, "", f"![{fig.stem}]({fig.name})", "", caption, "", head,
             "|---|---|---|---|---|---|---|---|"]
    verdicts = {r.id: r.verdict for r in results}
    for r in rows:
        c = r["Cdyn_given_CLalpha"]
        v = verdicts.get(r["drop"])
        lines.append(f"| {r['drop']} | {r['model']} | {r['p_rps']:.3f} | "
                     f"{v.headline() if v is not None else ''} | "
                     f"{r['Cdyn']:.4f} +- {r['sigma']:.4f} | {c['value']:.4f} +- "
                     f"{c['sigma']:.4f} | {r['rms_deg']:.3f} | [{r['report']}]({r['report']}) |")
    lines += ["", "## Campaign fits (per model)", ""]
    for m, c in camps.items():
        res = c.get("result")
        if res is None:
            lines.append(f"- {m} (drops {', '.join(c['drops'])}): {c['note']}.")
            continue
        from annulus.report.drop import SPELLING

        par = ", ".join(f"{SPELLING.get(k, k)} = {e.value:.4f} +- {e.sigma:.2g}"
                        for k, e in res.params.items())
        extra = "; ".join(f"{k}: {v}" for k, v in res.not_identifiable.items())
        lines.append(f"- {m} (drops {', '.join(c['drops'])}): {par}"
                     f"{'' if res.converged else ' (did not converge)'}"
                     f"{'; not identifiable: ' + extra if extra else ''}.")
    lines += ["", "## Does C_dyn depend on roll rate? (named cause per model)", ""]
    for m, c in camps.items():
        dg = c.get("diagnosis")
        if dg:
            lines.append(f"- {m}: **{dg['named_cause']}**. {dg['evidence']}")
    lines.append("")
    write_text(out / "campaign.md", "\n".join(lines))
    return doc
