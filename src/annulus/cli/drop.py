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

import sys
from pathlib import Path

import numpy as np

from annulus.cli.common import cap_workers, guarded, make_parser
from annulus.errors import InputError
from annulus.footage.atomic import write_text
from annulus.footage.safe_io import check_drop_outputs, file_status, input_path


def _json(obj) -> str:
    from annulus.report.drop import json_text

    return json_text(obj)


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
    from annulus.match import bracket_curves
    from annulus.match.forward import drop_data
    from annulus.progress import Progress
    from annulus.report.drop import inputs_digest, write_drop_results

    m = read_manifest(manifest, check_clips=False)
    if not any(d.is_dir() for d in m.clip_dirs().values()):
        raise InputError("none of the manifest's clip folders exists ("
                         + ", ".join(m.clip_dirs()) + ")", manifest)
    print(f"annulus-drop: {m.id}: tracking and fusing", file=sys.stderr)
    if cache_dir is True:
        cache_dir = out / ".cache"
    if stages is None:
        stages = DropStages(cache_dir or None, workers=workers, progress=True)
    fd = stages.fuse(manifest)
    for profile, ct in fd.cameras.items():
        write_text(out / "tracks" / f"{profile}.csv",
                   ct.table.to_csv(index=False, float_format="%.6g", lineterminator="\n"))
    write_outputs(fd, out)
    data = drop_data(fd, m.model, m.density_slug_ft3)
    print(f"annulus-drop: {m.id}: fitting the 6-DOF to {data.n} fused samples", file=sys.stderr)
    stages.prefetch_fit(data, profile=True)  # independent of the diagnosis: alongside it
    V = _speed(fd.table, m.model)
    print(f"annulus-drop: {m.id}: diagnosing the baseline's discrepancies", file=sys.stderr)
    with Progress(2, f"annulus-drop: {m.id}: diagnosis and fit", unit="stage",
                  enabled=stages.progress) as bar:
        diag = stages.diagnose(from_fused(fd, m.model, m.density_slug_ft3), speed_fps=V)
        bar.update()
        fit = stages.fit(data, profile=True)
        bar.update()
    curves = bracket_curves(fit, data)
    verdict = write_drop_results(out, m, fd, fit, data, diag, V, curves=curves,
                                 digest=inputs_digest(m, stages.cache.memo_dir))
    if rerun:
        write_recording(out / "drop.rrd", fd, curves, fit=fit, model=m.model,
                        clips=stages.clip_folders, pool=stages.local_pool(), drop=m.id,
                        diag=diag, verdict=verdict)
    return {"id": m.id, "model": m.model.id, "p_rps": fit.p_rps, "fit": fit, "data": data,
            "diagnosis": diag, "verdict": verdict, "fused": fd,
            "nominal_roll_rps": m.nominal_roll_rps, "folder": out, "stages": stages}


def write_recording(path: Path, fd, curves, fit=None, model=None,
                    clips: dict[str, Path] | None = None, pool=None, drop: str = "drop",
                    diag=None, verdict=None) -> None:
    """drop.rrd: each camera's frames with overlays (from `clips`, one per
    `recording.FRAME_EVERY_S` of film time), alpha_t/phase/roll per camera and fused, the
    baseline fit's simulation (with `fit` and `model`) beside the extended model's (with
    `diag` naming a cause), and the 3-D replay of the drop in the building
    (`annulus.viz.recording` lists the entities); named `drop`, with the `verdict` as its
    properties. With `pool` (an executor) the clips' frames are read on it."""
    from annulus.viz import recording as rec_mod

    frames = {p: (pool.submit(rec_mod.clip_frames, folder, fd.cameras[p].table).result
                  if pool is not None else None)
              for p, folder in (clips or {}).items() if p in fd.cameras}
    rec = rec_mod.new_recording("annulus-drop")
    rec_mod.save(rec, path, rec_mod.drop_blueprint(list(fd.cameras)))
    rec_mod.log_verdict(rec, drop, verdict)
    for profile, frames_of in frames.items():
        rec_mod.log_clip_frames(rec, profile, clips[profile], fd.cameras[profile].table,
                                frames=frames_of() if frames_of else None)
    for profile, ct in fd.cameras.items():
        rec_mod.log_track_series(rec, ct.table, profile)
    rec_mod.log_track_series(rec, fd.table, "fused")
    traj = None
    rejected = verdict is not None and verdict.baseline_failed
    base_label = "baseline 6-DOF fit" + (" (rejected)" if rejected else "")
    if fit is not None and model is not None:
        from annulus.physics.observables import observables
        from annulus.physics.sixdof import simulate

        traj = simulate(fit.sim_params(model))
        rec_mod.log_sim(rec, observables(traj, np.arange(0.0, traj.t_net_s, 0.01)),
                        "baseline", base_label)
    else:
        best = curves[curves.curve == "fit"]
        rec_mod.name_series(rec, "/sim/alpha_t/baseline", base_label)
        rec_mod.log_series(rec, "/sim/alpha_t/baseline", best.t_s.to_numpy(),
                           best.alpha_t_deg.to_numpy())
    ext = _extended_observables(diag)
    if ext is not None:
        rec_mod.log_sim(rec, ext, "extended",
                        f"extended model: baseline + {diag.extended.effect}")
    if model is not None:
        rec_mod.log_replay(rec, model, fd.table, traj,
                           {p: ct.spec for p, ct in fd.cameras.items()})
    rec.flush()
    rec.disconnect()


def _extended_observables(diag):
    """The extended model's simulation (observables every 10 ms) over the diagnosis's data,
    or None when no cause with a fit of its own is named."""
    if diag is None or diag.extended is None or diag.extended.fit is None \
            or diag.input is None:
        return None
    from annulus.diagnose.xifit import sim_of
    from annulus.physics.observables import observables
    from annulus.physics.sixdof import simulate

    f, inp = diag.extended.fit, diag.input
    traj = simulate(sim_of(inp, f.theta, f.ext, float(inp.data.t_s[-1])), stop_at_net=False)
    return observables(traj, np.arange(0.0, float(inp.data.t_s[-1]), 0.01))


@guarded("annulus-drop")
def main(argv: list[str] | None = None) -> int:
    p = make_parser("annulus-drop", __doc__.split("\n\n")[0],
                    "annulus-drop out/demo/manifest.toml --out out/demo/results --rerun")
    p.add_argument("manifests", nargs="+", help="drop manifest(s)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--rerun", action="store_true", help="write drop.rrd")
    p.add_argument("--workers", type=int, default=2, help="worker processes")
    p.add_argument("--no-cache", action="store_true",
                   help="run every stage (else: reuse finished ones from DIR/.cache)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on this Dask scheduler (e.g. tcp://host:8786); none: local "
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
    from annulus.match.forward import drop_data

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
        stages[mid].prefetch_fit(drop_data(fd, m.model, m.density_slug_ft3), profile=True)
        stages[mid].prefetch_diagnose(from_fused(fd, m.model, m.density_slug_ft3),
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
    for r in results:  # the answer last
        print()
        print(r["verdict"].text(), end="")
    return 0
