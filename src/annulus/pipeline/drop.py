"""A drop from footage to results, its stages in order:

1. track every clip the manifest names (`annulus.track.run`: per-frame table, `ClipTrack`);
2. fuse them into one track of the drop (`annulus.fuse.fuse_tracks`: `FusedDrop`);
3. fit the baseline 6-DOF to it (`annulus.match.fit_drop` on its `DropData`: `FitResult`),
   alongside
4. the discrepancy diagnosis (`annulus.diagnose.select.diagnose` on its `DiagnosisInput`:
   `Diagnosis`);
5. write the tables, fit.json, diagnosis.json, figures and report.md (`annulus.report`) and,
   asked, drop.rrd (`annulus.viz.write`).

Each stage runs behind the cache and submits its parallel work to one executor
(`annulus.pipeline.stages`); a campaign runs this for each drop (`annulus.pipeline.campaign`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

import numpy as np

import annulus.pipeline.executor as ex
from annulus.errors import InputError
from annulus.pipeline.result import DropResult, Tracked
from annulus.pipeline.stages import Stages, track_material


def read(manifest_path: str | Path):
    """The manifest, with at least one of its clip folders there."""
    from annulus.footage.manifest import check_profiles, read_manifest

    m = read_manifest(manifest_path, check_clips=False)
    check_profiles(m)   # two clips of one camera would collide
    if not any(d.is_dir() for d in m.clip_dirs().values()):
        raise InputError("none of the manifest's clip folders exists ("
                         + ", ".join(m.clip_dirs()) + ")", manifest_path)
    return m


def start_tracks(m, st: Stages) -> Callable[[], Tracked]:
    """Start tracking every clip of the manifest; the thunk waits for them (`Tracked`). A
    clip that cannot be read is a note, not an error."""
    from annulus.footage.sidecar import read_sidecar
    from annulus.progress import Progress

    bar = Progress(None, f"annulus-drop: {m.id}: tracking", unit="frame",
                   enabled=st.progress)
    specs = {}   # rel: the clip's CameraSpec, or why it has none
    for rel, folder in m.clip_dirs().items():
        if not folder.is_dir():
            specs[rel] = "clip folder missing, not used"
            continue
        try:
            specs[rel] = read_sidecar(folder)
        except InputError as e:
            specs[rel] = e
    # the side clips first: theirs is the most work a frame and after the last frame (the
    # c.g. placed frame by frame), which then overlaps the top clips' reading
    order = sorted(specs, key=lambda rel: getattr(specs[rel], "kind", None) != "side")
    started = {}   # rel: (folder, spec, digest, thunk, or why there is none)
    for rel in order:
        folder, spec = m.clip_dirs()[rel], specs[rel]
        if isinstance(spec, (str, InputError)):
            started[rel] = (folder, None, None, spec)
            continue
        try:
            digest = st.digest(folder)
            started[rel] = (folder, spec, digest, st.track(folder, spec, m.model, digest, bar))
        except InputError as e:
            started[rel] = (folder, None, None, e)

    def collect():
        done, notes = {}, {}   # rel: its ClipTrack / (why it is missing, its input entry)
        try:
            for rel in order:   # as started: the first done is the first finished
                folder, spec, digest, result = started[rel]
                if isinstance(result, str):
                    notes[rel] = (f"{rel}: {result}", "missing")
                    continue
                try:
                    if isinstance(result, InputError):
                        raise result
                    done[rel] = result()
                except InputError as e:
                    notes[rel] = (f"{rel}: not read ({e})", f"error: {e}")
        except BaseException:
            bar.abandon()
            raise
        bar.close()
        tracks, clips, inputs = {}, {}, []
        for rel in specs:   # the manifest's order
            folder, spec, digest, _ = started[rel]
            if rel in done:
                tracks[spec.profile], clips[spec.profile] = done[rel], folder
                inputs.append([rel, track_material(digest, spec, m.model)])
            else:
                inputs.append([rel, notes[rel][1]])
        said = [notes[rel][0] for rel in specs if rel in notes]
        if not tracks:
            why = "; ".join(said)
            raise InputError("none of the manifest's clips could be read"
                             + (f" ({why})" if why else ""), m.path)
        return Tracked(tracks, clips, inputs, said, [rel for rel in specs if rel in notes])
    return collect


def track_clip(clip: str | Path, spec, model, *, workers: int = 1, jpeg: bool = False,
               progress=False) -> tuple:
    """Stage 1 alone, for one clip: its ClipTrack and (with `jpeg`) each frame's JPEG, read
    on the executor of `workers` (`annulus.track.run.track_clip`)."""
    from annulus.track.run import track_clip as track

    return track(clip, spec, model, workers, jpeg, progress, ex.executor_for(workers))


def fuse_drop(manifest_path: str | Path, workers: int = 1, progress: bool = False):
    """Stages 1 and 2 alone, uncached and writing nothing: the drop's FusedDrop."""
    from annulus.cache.store import StageCache

    st = Stages(StageCache(None), ex.executor_for(workers), workers, progress)
    m = read(manifest_path)
    return st.fuse(m, start_tracks(m, st)())()


def speed_fps(table, model) -> float:
    """Median fused speed after 5 s (near terminal), else over the track, else the model's
    terminal speed (a short window may end before 5 s)."""
    if "speed_fps" in table:
        v = table.speed_fps.to_numpy(float)
        for sel in (table.t_s.to_numpy(float) > 5, np.ones(len(v), bool)):
            ok = sel & np.isfinite(v)
            if ok.any():
                return float(np.median(v[ok]))
    return model.terminal_speed_fps()


def diagnosis(st: Stages, fd, model, speed: float, density: float):
    """The discrepancy diagnosis of the fused drop (its one call; the fit runs alongside)."""
    from annulus.diagnose.inputs import from_fused

    return st.diagnose(from_fused(fd, model, density), speed_fps=speed)()


def analyse(m, out: Path, st: Stages, tracked: Callable[[], Tracked] | None = None,
            rerun: bool = False) -> DropResult:
    """The drop of manifest `m` from footage to the files in `out` (`tracked`: its
    `start_tracks`, when a campaign started them already)."""
    from annulus.match import bracket_curves
    from annulus.match.forward import drop_data
    from annulus.report.drop import inputs_digest, write_tables
    from annulus.report.verdict import of_results

    say = st.say
    say(f"annulus-drop: {m.id}: tracking and fusing")
    tr = (tracked or start_tracks(m, st))()
    # every clip's content hashed for the outputs' inputs_digest on a worker, idle while
    # the fusion runs here (the tracking has no core to spare, and a thread here would take
    # the GIL from the fusion at every file; with the cache on, the digests taken for the
    # track keys are remembered and this costs nothing)
    digest = ex.later(ex.warm(st.executor), inputs_digest, m, st.cache.memo_dir)
    fd = st.fuse(m, tr)()
    tables = write_tables(out, fd)   # before the fit: the tables stand if it fails
    data = drop_data(fd, m.model, m.density_slug_ft3)
    say(f"annulus-drop: {m.id}: fitting the 6-DOF to {data.n} fused samples")
    fitted = st.fit(data, profile=True)   # on the executor, while the diagnosis runs here
    speed = speed_fps(fd.table, m.model)
    say(f"annulus-drop: {m.id}: diagnosing the baseline's discrepancies")
    diag = diagnosis(st, fd, m.model, speed, m.density_slug_ft3)
    fit = fitted()
    r = DropResult(m, fd, data, fit, diag, of_results(fit, diag, m.id), speed,
                   bracket_curves(fit, data), out, tuple(tables), tr.clips)
    return write(r, st, rerun, digest())


def write(r: DropResult, st: Stages, rerun: bool, digest: str) -> DropResult:
    """The result's files (`annulus.report.drop.write_drop`, `digest` their inputs';
    drop.rrd with `rerun`)."""
    from dataclasses import replace

    from annulus.report.drop import write_drop

    # the figures drawn on the pool's workers, idle by now, while the rest is written here
    paths = [*r.paths, *write_drop(r, digest, functools.partial(ex.later, ex.warm(st.executor)))]
    if rerun:
        from annulus.viz.write import write_drop_recording

        ext = extended_sim(r.diagnosis)
        paths.append(write_drop_recording(r.folder / "drop.rrd", r, ex.warm(st.executor),
                                          *(ext or ())))
    return replace(r, paths=tuple(paths))


def extended_sim(diag):
    """(observables every 10 ms, label) of the extended model over the diagnosis's data, or
    None when no cause with a fit of its own is named."""
    if diag is None or diag.extended is None or diag.extended.fit is None \
            or diag.input is None:
        return None
    from annulus.diagnose.xifit import sim_of
    from annulus.physics.observables import observables
    from annulus.physics.sixdof import simulate

    f, inp = diag.extended.fit, diag.input
    end = float(inp.data.t_s[-1])
    traj = simulate(sim_of(inp, f.theta, f.ext, end), stop_at_net=False)
    return (observables(traj, np.arange(0.0, end, 0.01)),
            f"extended model: baseline + {diag.extended.effect}")


def run_drop(manifest_path: str | Path, out: str | Path, *, workers: int = 2,
             cache_dir: str | Path | None = None, rerun: bool = False, client=None,
             progress: bool = True) -> DropResult:
    """One drop from footage to report in `out`: `analyse` with the cache in `cache_dir`
    (None: none) and the executor of `workers` and `client` (a `distributed.Client`)."""
    from annulus.cache.store import StageCache

    st = Stages(StageCache(cache_dir), ex.executor_for(workers, client), workers, progress)
    return analyse(read(manifest_path), Path(out), st, rerun=rerun)
