"""annulus-drop: from footage to report in one command.

    annulus-drop MANIFEST.toml [MORE.toml ...] --out DIR [--rerun] [--workers N]

For each drop: track every clip, fuse, fit the 6-DOF, and write tracks/<profile>.csv,
fused.csv, bias.json, fit.json, report.md with figures (and drop.rrd with --rerun). With one
manifest the files go straight into DIR; with several, each drop into DIR/<drop id>/, plus
DIR/campaign.json from the campaign fit of drops of one model.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from annulus.cli.common import guarded
from annulus.errors import InputError
from annulus.footage.atomic import write_text


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise InputError(message)


def _json(obj) -> str:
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


def body_lines_hz(model, p_rps: float, V: float) -> dict[str, float]:
    """The body's own rates as signed frequencies in the B azimuth sense (Hz)."""
    from annulus.physics.closed_form import linear_modes

    slow, fast, _ = linear_modes(model, 2 * math.pi * p_rps, -0.1, V_fps=V)
    f2 = -slow.imag * V / (2 * math.pi)  # precession: counter-clockwise from above
    f1 = -fast.imag * V / (2 * math.pi)  # nutation: with the spin (clockwise)
    return {"phi2 (precession)": f2, "phi1 (nutation)": f1, "p": -p_rps, "2p": -2 * p_rps,
            "p - phi2": -p_rps - f2}


def analyse_drop(manifest: Path, out: Path, workers: int, rerun: bool) -> dict:
    from annulus.footage.manifest import read_manifest
    from annulus.fuse.fuse import fuse_drop, write_outputs
    from annulus.match import DropData, bracket_curves, fit_drop
    from annulus.match.forward import predict
    from annulus.report import figures

    m = read_manifest(manifest, check_clips=False)
    print(f"annulus-drop: {m.id}: tracking and fusing", file=sys.stderr)
    fd = fuse_drop(manifest, workers=workers, progress=True)
    for profile, ct in fd.cameras.items():
        write_text(out / "tracks" / f"{profile}.csv",
                   ct.table.to_csv(index=False, float_format="%.6g", lineterminator="\n"))
    write_outputs(fd, out)
    data = DropData.from_track(fd.table, m.model)
    print(f"annulus-drop: {m.id}: fitting the 6-DOF to {data.n} fused samples", file=sys.stderr)
    fit = fit_drop(data, profile=True)
    fj = fit.to_json()
    write_text(out / "fit.json", _json(fj))
    curves = bracket_curves(fit, data)
    V = float(np.nanmedian(fd.table.speed_fps[fd.table.t_s > 5])) \
        if "speed_fps" in fd.table else m.model.terminal_speed_fps()
    resid = data.xi_deg - predict(data, fit.theta)
    figs = [figures.alpha_vs_impact(curves, out / "alpha_vs_impact.png"),
            figures.alpha_beta(fd.table, out / "alpha_beta.png"),
            figures.residuals(data.t_s, resid, body_lines_hz(m.model, fit.p_rps, V),
                              out / "residuals.png")]
    cd = fit.params["Cdyn"]
    lines = [f"# Drop {m.id}: {m.model.id} ({m.model.shape})", "",
             f"Roll rate {fit.p_rps:.3f} rps (nominal {m.nominal_roll_rps}).",
             f"C_dyn = {cd.value:.4f} +- {cd.sigma:.4f}, C_malpha = "
             f"{fit.params['Cmalpha'].value:.4f} +- {fit.params['Cmalpha'].sigma:.4f}; "
             f"residual RMS {fit.rms_deg:.3f} deg over {fit.n} samples"
             f"{'' if fit.converged else ' (fit did not converge)'}.", ""]
    lines += [f"**Warning:** {w}." for w in fit.warnings]
    lines += [f"Not identifiable: {k} ({v})." for k, v in fit.not_identifiable.items()]
    lines += [""]
    if fd.paper is not None:
        lines += ["Paper quantities: " + ", ".join(
            f"{k} {v:.4g}" for k, v in fd.paper.as_dict().items()
            if isinstance(v, (int, float)) and math.isfinite(v)), ""]
    flagged = [p for p, b in fd.bias.items() if isinstance(b, dict) and b.get("flagged")]
    lines += [f"Cameras used: {', '.join(fd.cameras)}; flagged: {', '.join(flagged) or 'none'}.",
              ""]
    lines += [f"Notes: {n}" for n in fd.notes] + [""]
    for path, text in figs:
        lines += [f"![{path.stem}]({path.name})", "", text, ""]
    lines += ["Discrepancy diagnosis (named cause, extended model) is not built yet "
              "(issue 6); the residual spectrum above is its input.", ""]
    write_text(out / "report.md", "\n".join(lines))
    if rerun:
        write_recording(out / "drop.rrd", fd, curves)
    return {"id": m.id, "model": m.model.id, "p_rps": fit.p_rps, "fit": fit, "data": data}


def write_recording(path: Path, fd, curves) -> None:
    from annulus.viz import recording as rec_mod

    rec = rec_mod.new_recording("annulus-drop")
    rec_mod.save(rec, path, rec_mod.track_blueprint(list(fd.cameras)))
    for profile, ct in fd.cameras.items():
        rec_mod.log_track_series(rec, ct.table, profile)
    rec_mod.log_track_series(rec, fd.table, "fused")
    fit = curves[curves.curve == "fit"]
    rec_mod.log_series(rec, "/sim/alpha_t", fit.t_s.to_numpy(), fit.alpha_t_deg.to_numpy())
    rec.flush()


@guarded("annulus-drop")
def main(argv: list[str] | None = None) -> int:
    p = _Parser(prog="annulus-drop", description=__doc__.split("\n\n")[0])
    p.add_argument("manifests", nargs="+", help="drop manifest(s)")
    p.add_argument("--out", required=True)
    p.add_argument("--rerun", action="store_true", help="write drop.rrd")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    if a.workers < 1:
        raise InputError("must be >= 1", field="--workers")
    out = Path(a.out)
    results = []
    for mf in a.manifests:
        mf = Path(mf)
        if not mf.is_file():
            raise InputError("manifest not found", mf)
        from annulus.footage.manifest import read_manifest

        mid = read_manifest(mf, check_clips=False).id
        folder = out if len(a.manifests) == 1 else out / mid
        results.append(analyse_drop(mf, folder, a.workers, a.rerun))
        print(f"annulus-drop: {mid}: report in {folder / 'report.md'}", file=sys.stderr)
    if len(results) > 1:
        from annulus.match import fit_campaign

        models = {r["model"] for r in results}
        if len(models) != 1:
            raise InputError(f"a campaign needs drops of one model, got {sorted(models)}")
        camp = fit_campaign([r["data"] for r in results])
        doc = {"model": results[0]["model"],
               "campaign_fit": camp.to_json() if hasattr(camp, "to_json") else str(camp),
               "cdyn_vs_roll": [{"drop": r["id"], "p_rps": r["p_rps"],
                                 "Cdyn": r["fit"].params["Cdyn"].value,
                                 "sigma": r["fit"].params["Cdyn"].sigma} for r in results]}
        write_text(out / "campaign.json", _json(doc))
    print(f"report: {out}")
    return 0
