"""annulus-drop: from footage to report in one command.

    annulus-drop MANIFEST.toml [MORE.toml ...] --out DIR [--rerun] [--workers N]
                 [--no-cache] [--scheduler ADDRESS]

For each drop: track every clip, fuse, fit the 6-DOF, and write tracks/<profile>.csv,
fused.csv, bias.json, fit.json, report.md with figures (and drop.rrd with --rerun). With one
manifest the files go straight into DIR; with several, each drop into DIR/<drop id>/, plus
the campaign (`annulus.report.campaign`): campaign.json (each model's campaign fit, C_dyn
against roll rate), cdyn_vs_roll.png and campaign.md.

Finished stages are kept in DIR/.cache (`annulus.cache`: keyed by the content of the clips
and the code) and reused on a re-run, so an interrupted run loses nothing finished;
--no-cache runs everything again.

With --scheduler, the work runs on that Dask cluster (`annulus.cluster`): every clip of
every drop, split into frame ranges, then each drop's fit and diagnosis; the results are
those of a local run with the same --workers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from annulus.cli.common import cap_workers, guarded
from annulus.diagnose.residuals import body_lines_hz
from annulus.errors import InputError
from annulus.footage.atomic import write_text
from annulus.footage.safe_io import check_drop_outputs, file_status, input_path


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


def _speed(table, model) -> float:
    """Median fused speed after 5 s (near terminal), else over the track, else the model's
    terminal speed (a short window may end before 5 s)."""
    if "speed_fps" in table:
        v = table.speed_fps.to_numpy(float)
        for sel in (table.t_s.to_numpy(float) > 5, np.ones(len(v), bool)):
            ok = sel & np.isfinite(v)
            if ok.any():
                return float(np.median(v[ok]))
    return model.terminal_speed_fps()


def analyse_drop(manifest: Path, out: Path, workers: int, rerun: bool,
                 cache_dir: Path | None | bool = True, stages=None) -> dict:
    """One drop from footage to report in `out`. Finished stages (each clip's tracking, the
    fusion, the fit, the diagnosis) are kept in `cache_dir` (True: out/.cache; None or
    False: no cache) and reused when their inputs are unchanged (`annulus.cache`)."""
    from annulus.cache import DropStages
    from annulus.diagnose.inputs import from_fused
    from annulus.footage.manifest import read_manifest
    from annulus.fuse.fuse import write_outputs
    from annulus.match import DropData, bracket_curves
    from annulus.match.forward import predict
    from annulus.report import figures

    m = read_manifest(manifest, check_clips=False)
    if not any(d.is_dir() for d in m.clip_dirs().values()):
        raise InputError("none of the manifest's clip folders exists ("
                         + ", ".join(m.clip_dirs()) + ")", manifest)
    print(f"annulus-drop: {m.id}: tracking and fusing", file=sys.stderr)
    if cache_dir is True:
        cache_dir = out / ".cache"
    if stages is None:
        stages = DropStages(cache_dir or None, workers=workers, progress=sys.stderr.isatty())
    fd = stages.fuse(manifest)
    for profile, ct in fd.cameras.items():
        write_text(out / "tracks" / f"{profile}.csv",
                   ct.table.to_csv(index=False, float_format="%.6g", lineterminator="\n"))
    write_outputs(fd, out)
    data = DropData.from_track(fd.table, m.model)
    print(f"annulus-drop: {m.id}: fitting the 6-DOF to {data.n} fused samples", file=sys.stderr)
    stages.prefetch_fit(data, profile=True)  # independent of the diagnosis: alongside it
    V = _speed(fd.table, m.model)
    print(f"annulus-drop: {m.id}: diagnosing the baseline's discrepancies", file=sys.stderr)
    diag = stages.diagnose(from_fused(fd, m.model), speed_fps=V)
    write_text(out / "diagnosis.json", _json(diag.to_json()))
    fit = stages.fit(data, profile=True)
    fj = fit.to_json()
    write_text(out / "fit.json", _json(fj))
    curves = bracket_curves(fit, data)
    resid = data.xi_deg - predict(data, fit.theta)
    figs = [figures.alpha_vs_impact(curves, out / "alpha_vs_impact.png"),
            figures.alpha_beta(fd.table, out / "alpha_beta.png"),
            figures.residuals(data.t_s, resid, body_lines_hz(m.model, fit.p_rps, V),
                              out / "residuals.png")]
    cd = fit.params["Cdyn"]
    lines = [f"# Drop {m.id}: {m.model.id} ({m.model.shape})", "",
             f"Roll rate {fit.p_rps:.3f} rps (nominal {m.nominal_roll_rps}).",
             (f"C_dyn = {cd.value:.4f} +- {cd.sigma:.4f}, C_malpha = "
             f"{fit.params['Cmalpha'].value:.4f} +- {fit.params['Cmalpha'].sigma:.4f}; "
             f"residual RMS {fit.rms_deg:.3f} deg over {fit.n} samples"
             f"{'' if fit.converged else ' (fit did not converge)'}."), ""]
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
    lines += diagnosis_section(diag, m.model, V, out)
    write_text(out / "report.md", "\n".join(lines))
    if rerun:
        write_recording(out / "drop.rrd", fd, curves, fit=fit, model=m.model,
                        clips=stages.clip_folders, pool=stages.local_pool())
    return {"id": m.id, "model": m.model.id, "p_rps": fit.p_rps, "fit": fit, "data": data,
            "diagnosis": diag,
            "nominal_roll_rps": m.nominal_roll_rps, "folder": out, "stages": stages}


def diagnosis_section(diag, model, V: float, out: Path) -> list[str]:
    """report.md's diagnosis: the named cause, the evidence, the gain, the candidates, and
    the figure of both models against the measurement."""
    from annulus.diagnose.xifit import model_xi
    from annulus.report import figures

    j = diag.to_json()
    inp, b = diag.input, diag.baseline
    xb = model_xi(inp, b.theta, b.ext)
    xe = None
    if diag.extended is not None and diag.extended.fit is not None:
        xe = model_xi(inp, diag.extended.fit.theta, diag.extended.fit.ext)
    lines_hz = body_lines_hz(model, inp.data.p_rps, V)
    path, text = figures.diagnosis(inp.data.t_s, inp.data.xi_deg, xb, xe, diag.named_cause,
                                   lines_hz, diag.noise_floor_deg, out / "diagnosis.png")
    out_lines = ["## Discrepancy diagnosis", "", f"Named cause: **{diag.named_cause}**.", "",
                 j["evidence"], ""]
    if j["gain"]:
        g, e, bb = j["gain"], j["extended"], j["baseline"]
        out_lines += [
            f"| | baseline | extended ({e['effect']}) |", "|---|---|---|",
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
    out_lines += [f"![{path.stem}]({path.name})", "", text, ""]
    return out_lines


def write_recording(path: Path, fd, curves, fit=None, model=None,
                    clips: dict[str, Path] | None = None, pool=None) -> None:
    """drop.rrd: each camera's frames with overlays (from `clips`, one per
    `recording.FRAME_EVERY_S` of film time), alpha_t/phase/roll per camera and fused, the
    fitted simulation's (with `fit` and `model`), and the 3-D replay of the drop in the
    building (`annulus.viz.recording` lists the entities). With `pool` (an executor) the
    clips' frames are read on it."""
    from annulus.viz import recording as rec_mod

    frames = {p: (pool.submit(rec_mod.clip_frames, folder, fd.cameras[p].table).result
                  if pool is not None else None)
              for p, folder in (clips or {}).items() if p in fd.cameras}
    rec = rec_mod.new_recording("annulus-drop")
    rec_mod.save(rec, path, rec_mod.drop_blueprint(list(fd.cameras)))
    for profile, frames_of in frames.items():
        rec_mod.log_clip_frames(rec, profile, clips[profile], fd.cameras[profile].table,
                                frames=frames_of() if frames_of else None)
    for profile, ct in fd.cameras.items():
        rec_mod.log_track_series(rec, ct.table, profile)
    rec_mod.log_track_series(rec, fd.table, "fused")
    best = curves[curves.curve == "fit"]
    rec_mod.log_series(rec, "/sim/alpha_t", best.t_s.to_numpy(), best.alpha_t_deg.to_numpy())
    traj = None
    if fit is not None and model is not None:
        from annulus.physics.observables import observables
        from annulus.physics.sixdof import simulate

        traj = simulate(fit.sim_params(model))
        obs = observables(traj, np.arange(0.0, traj.t_net_s, 0.01))
        rec_mod.log_sim(rec, obs.drop(columns=["alpha_t_deg"]))
    if model is not None:
        rec_mod.log_replay(rec, model, fd.table, traj,
                           {p: ct.spec for p, ct in fd.cameras.items()})
    rec.flush()
    rec.disconnect()


@guarded("annulus-drop")
def main(argv: list[str] | None = None) -> int:
    p = _Parser(prog="annulus-drop", description=__doc__.split("\n\n")[0])
    p.add_argument("manifests", nargs="+", help="drop manifest(s)")
    p.add_argument("--out", required=True)
    p.add_argument("--rerun", action="store_true", help="write drop.rrd")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--no-cache", action="store_true",
                   help="run every stage (default: reuse finished ones from DIR/.cache)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on this Dask scheduler (e.g. tcp://host:8786); default: local "
                        "processes")
    a = p.parse_args(argv)
    a.workers = cap_workers(a.workers)
    out = input_path(a.out, "--out")
    cache_dir = None if a.no_cache else out / ".cache"
    from annulus.footage.manifest import check_profiles, read_manifest

    ids: dict[str, Path] = {}
    for mf in map(Path, a.manifests):
        if file_status(mf) is None:  # (a FIFO or a device: load_toml says so, never opens it)
            raise InputError("manifest not found", mf)
        man = read_manifest(mf, check_clips=False)
        check_profiles(man)  # before any work: two clips of one camera would collide
        mid = man.id
        if mid in ids and len(a.manifests) > 1:
            raise InputError(f"drop id {mid!r} also in {ids[mid]}", mf, field="drop.id")
        ids[mid] = mf
    check_drop_outputs(out, list(ids.values()))
    client = None if a.scheduler is None else _connect(a.scheduler)
    try:
        return _run(a, ids, out, cache_dir, client)
    finally:
        if client is not None:
            client.close()


def _connect(address: str):
    from annulus.cluster import connect

    print(f"annulus-drop: connecting to the Dask scheduler at {address}", file=sys.stderr)
    return connect(address)


def _start_on_cluster(ids: dict[str, Path], client, workers: int, cache_dir) -> dict:
    """Each drop's DropStages on the cluster, with every clip submitted, then each drop's fit
    and diagnosis as soon as its tracks are fused."""
    from annulus.cache import DropStages
    from annulus.diagnose.inputs import from_fused
    from annulus.footage.manifest import read_manifest
    from annulus.match import DropData

    stages = {mid: DropStages(cache_dir, workers=workers, progress=sys.stderr.isatty(),
                              client=client) for mid in ids}
    for mid, mf in ids.items():
        stages[mid].submit_tracks(mf)
    for st in stages.values():
        st.start_tracks()
    for mid, mf in ids.items():
        m = read_manifest(mf, check_clips=False)
        try:
            fd = stages[mid].fuse(mf)
        except InputError:
            continue  # analyse_drop raises it again
        stages[mid].prefetch_fit(DropData.from_track(fd.table, m.model), profile=True)
        stages[mid].prefetch_diagnose(from_fused(fd, m.model),
                                      speed_fps=_speed(fd.table, m.model))
    return stages


def _run(a, ids: dict[str, Path], out: Path, cache_dir, client) -> int:
    stages = {}
    if client is not None:
        stages = _start_on_cluster(ids, client, a.workers, cache_dir)
    results = []
    for mid, mf in ids.items():
        folder = out if len(a.manifests) == 1 else out / mid
        results.append(analyse_drop(mf, folder, a.workers, a.rerun, cache_dir,
                                    stages=stages.get(mid)))
        print(f"annulus-drop: {mid}: report in {folder / 'report.md'}", file=sys.stderr)
    if len(results) > 1:
        from annulus.cache import DropStages
        from annulus.report.campaign import write_campaign

        camp = DropStages(cache_dir, workers=a.workers, client=client)
        write_campaign(out, results, camp.campaign, _json)
        print(f"annulus-drop: campaign of {len(results)} drops: {out / 'campaign.md'}",
              file=sys.stderr)
    print(f"report: {out}")
    return 0
