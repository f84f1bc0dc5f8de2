"""annulus-drop's stages with the cache in front: each clip's tracking, the fusion, the fit,
the diagnosis and the campaign fit are looked up by the content of their inputs before they
are run, and stored as soon as they finish, so an interrupted run loses only the stage it was
in.

Keys (see `annulus.cache.store`), besides each stage's code digest:

- track: the clip's content digest, the sidecar's CameraSpec, the model, and the worker count
  (the chunking decides where each chunk's search starts from scratch);
- fuse: each clip's track key (or why it is missing), the manifest's fields (not its path),
  paper_from_s;
- fit: the DropData (fused samples, model, roll rate) and the fit options;
- diagnose: the DiagnosisInput and the speed (`annulus.cache.diagnosis` for its stored form);
- campaign: the drops' DropData and the options.

`DropStages.fuse` does what `annulus.fuse.fuse.fuse_drop` does (same notes and errors for
missing or unreadable clips; keep the two in step) with `track_clip` and `fuse_tracks`
behind the cache.

Without a cluster and with workers > 1, the fit and the diagnosis's candidate fits run on
tracking's process pool (`track_run.worker_pool`) once this process has started it; the
results are those of one process.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import annulus.track.run as track_run
from annulus.cache.store import StageCache, clip_digest, code_digest, key_of
from annulus.errors import InputError, computing
from annulus.footage.manifest import check_profiles

BASE = ("__init__.py", "errors.py", "cache")
TRACK_CODE = (*BASE, "track", "geometry", "footage", "world", "physics")
FUSE_CODE = (*TRACK_CODE, "fuse")
FIT_CODE = (*BASE, "match", "physics", "world")
DIAG_CODE = (*FIT_CODE, "diagnose", "fuse")
_STARTED: set[int] = set()  # worker counts whose pool this process started for tracking


class _Count:
    """A future's done-callback: its frames onto the tracking bar."""

    def __init__(self, bar, n: int):
        self.bar, self.n = bar, n

    def __call__(self, _future) -> None:
        self.bar.update(self.n)


class DropStages:
    """The cached stages of annulus-drop.

    Parameters
    ----------
    cache_dir : path or None
        The cache's folder (annulus-drop: DIR/.cache); None runs every stage.
    workers : int
        Worker processes for tracking.
    progress : bool
        Progress and cache messages on stderr.
    client : distributed.Client or None
        Run the stages on this Dask cluster (`annulus.cluster`); results come back here and
        are cached here. Each clip is split into fixed runs of frames
        (`annulus.track.run.CHUNK`), so the results are those of a local run.
    pool : bool or None
        Run the fit and the diagnosis's fits on the local worker pool (workers > 1, no
        client): None when this process already started it for tracking (a fresh pool's
        start-up costs more than they gain), True always, False never.
    """

    def __init__(self, cache_dir: str | Path | None, workers: int = 1, progress: bool = True,
                 client=None, pool: bool | None = None):
        self.workers = workers
        self.progress = progress
        self.client = client
        self.use_pool = pool
        self.pending: dict = {}  # started on the cluster, collected by the stage's method
        self._plans: dict = {}
        self._fused: dict = {}
        self.cache = StageCache(cache_dir, log=self._say)
        self.clip_folders: dict[str, Path] = {}
        self.keys: dict[str, str] = {}
        self._bar = None   # fuse's tracking progress (annulus.progress.Progress)

    def _say(self, msg: str) -> None:
        if self.progress:
            print(msg, file=sys.stderr)

    def local_pool(self):
        """The process pool for the fits (see `pool`), or None to run them here."""
        if self.client is not None or self.workers <= 1 or self.use_pool is False:
            return None
        if self.use_pool is None and self.workers not in _STARTED:
            return None
        return track_run.worker_pool(self.workers)

    def run(self, fn, *args, **kw):
        """fn(*args, **kw): on the cluster with a client (the result comes back here)."""
        if self.client is None:
            return fn(*args, **kw)
        return self.client.submit(fn, *args, pure=False, **kw).result()

    def prefetch(self, tag, fn, *args, **kw) -> None:
        """Start fn(*args, **kw) now, on the cluster or else the local pool; `take(tag, ...)`
        collects it. Without either, nothing (take computes it)."""
        if tag in self.pending:
            return
        if self.client is not None:
            self.pending[tag] = self.client.submit(fn, *args, pure=False, **kw)
        elif (pool := self.local_pool()) is not None:
            self.pending[tag] = pool.submit(fn, *args, **kw)

    def take(self, tag, fn, *args, **kw):
        """The result of what `prefetch(tag, ...)` started, else fn(*args, **kw) (`run`)."""
        fut = self.pending.pop(tag, None)
        return fut.result() if fut is not None else self.run(fn, *args, **kw)

    def _track_key(self, folder: Path, spec, model) -> str | None:
        if not self.cache.enabled:
            return None
        try:
            digest = clip_digest(folder, self.cache.memo_dir)
        except OSError as e:
            self._say(f"annulus-drop: {folder}: not hashed ({e}); tracking uncached")
            return None
        return key_of({"stage": "track", "code": code_digest(TRACK_CODE), "clip": digest,
                       "spec": spec, "model": model})

    def submit_tracks(self, manifest_path: str | Path) -> None:
        """Start every clip of the manifest that is not cached: with a client, its planning
        (`annulus.cluster`; `start_tracks` then submits their frame ranges); else, with
        workers > 1, its plan here and its frame ranges on the local pool. Clips that
        cannot be read are left to `fuse`, which notes why."""
        from annulus.cluster import submit_plan
        from annulus.footage.manifest import read_manifest
        from annulus.footage.sidecar import read_sidecar

        if self.client is None and self.workers <= 1:
            return
        m = read_manifest(manifest_path, check_clips=False)
        check_profiles(m)
        for folder in m.clip_dirs().values():
            if not folder.is_dir() or ("track", str(folder)) in self.pending:
                continue
            try:
                spec = read_sidecar(folder)
            except InputError:
                continue
            key = self._track_key(folder, spec, m.model)
            if key is not None and self._stored("track", key):
                continue
            if self.client is not None:
                self._plans[str(folder)] = (submit_plan(self.client, folder, spec,
                                                        self.workers), spec, m.model, key)
                continue
            # locally: plan here (a frame or two), every clip's runs of frames queued on
            # the pool at once, so it is not idle between clips
            try:
                plan = track_run.plan_clip(folder, spec, self.workers,
                                           progress=self._bar or False)
            except InputError:
                continue   # `track` meets it again and `fuse` notes it
            pool = track_run.worker_pool(self.workers)
            _STARTED.add(self.workers)
            futs = [pool.submit(track_run._run_job, job) for job in plan.jobs]
            if self._bar is not None:
                for job, f in zip(plan.jobs, futs):
                    f.add_done_callback(_Count(self._bar, len(job.numbers)))
            self.pending[("track", str(folder))] = ((plan, futs), key)

    def start_tracks(self) -> None:
        """Submit the frame ranges of every clip `submit_tracks` planned."""
        from annulus.cluster import submit_rest

        by_model: dict = {}
        for tag, (fut, spec, model, key) in self._plans.items():
            by_model.setdefault(model, {})[tag] = (fut, spec, key)
        for model, group in by_model.items():
            futs = submit_rest(self.client, {t: v[0] for t, v in group.items()},
                               {t: v[1] for t, v in group.items()}, model)
            for t, f in futs.items():
                self.pending[("track", t)] = (f, group[t][2])
        self._plans.clear()

    def track(self, folder: Path, spec, model):
        """One clip's ClipTrack (annulus.track.run.track_clip), and its cache key."""
        if ("track", str(folder)) not in self.pending and str(folder) in self._plans:
            self.start_tracks()
        started = self.pending.pop(("track", str(folder)), None)
        if started is not None:
            fut, key = started
            if isinstance(fut, tuple):   # planned here, its runs on the local pool
                plan, futs = fut
                ct = track_run.track_plan(plan, spec, model, *(f.result() for f in futs))
            else:
                ct = fut.result()
            if key is not None:
                self.cache.put("track", key, ct, {"clip": str(folder), "profile": spec.profile})
            return ct, key
        key = self._track_key(folder, spec, model)
        if key is not None:
            hit = self.cache.get("track", key)
            if hit is not None:
                self._say(f"annulus-drop: {spec.profile}: tracking reused from the cache")
                return hit, key
        if self.client is not None:
            from annulus.cluster import track_clip

            ct = track_clip(self.client, folder, spec, model, self.workers)
        else:
            ct, _ = track_run.track_clip(folder, spec, model, workers=self.workers,
                                         progress=self._bar or self.progress)
            if self.workers > 1:
                _STARTED.add(self.workers)
        if key is not None:
            self.cache.put("track", key, ct, {"clip": str(folder), "profile": spec.profile})
        return ct, key

    def fuse(self, manifest_path: str | Path, paper_from_s: float = 3.0):
        """Track every clip the manifest names and fuse them: a FusedDrop."""
        from annulus.footage.manifest import read_manifest

        memo = (str(manifest_path), paper_from_s)
        if memo in self._fused:
            return self._fused[memo]
        m = read_manifest(manifest_path, check_clips=False)
        check_profiles(m)
        if self.client is None and self.progress:
            from annulus.progress import Progress

            # one bar over every clip of the drop that is tracked here (frames)
            self._bar = Progress(None, f"annulus-drop: {m.id}: tracking", unit="frame")
        try:
            fd = self._fuse(manifest_path, m, memo, paper_from_s)
        except BaseException:
            if self._bar is not None:
                self._bar.abandon()
            raise
        finally:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
        return fd

    def _fuse(self, manifest_path, m, memo, paper_from_s):
        from annulus.footage.sidecar import read_sidecar
        from annulus.fuse.fuse import fuse_tracks

        if self.client is None:
            self.submit_tracks(manifest_path)
        tracks, notes, missing, inputs = {}, [], [], []
        for rel, folder in m.clip_dirs().items():
            if not folder.is_dir():
                notes.append(f"{rel}: clip folder missing, not used")
                missing.append(rel)
                inputs.append([rel, "missing"])
                continue
            try:
                spec = read_sidecar(folder)
                ct, key = self.track(folder, spec, m.model)
            except InputError as e:
                notes.append(f"{rel}: not read ({e})")
                missing.append(rel)
                inputs.append([rel, f"error: {e}"])
                continue
            tracks[spec.profile] = ct
            self.clip_folders[spec.profile] = folder
            inputs.append([rel, key])
        if not tracks:
            why = "; ".join(notes)
            raise InputError("none of the manifest's clips could be read"
                             + (f" ({why})" if why else ""), manifest_path)
        key = None
        if self.cache.enabled and all(k is not None for _, k in inputs):
            key = key_of({"stage": "fuse", "code": code_digest(FUSE_CODE), "clips": inputs,
                          "manifest": dataclasses.replace(m, path=None),
                          "paper_from_s": paper_from_s, "notes": notes})
            hit = self.cache.get("fuse", key)
            if hit is not None:
                self._say(f"annulus-drop: {m.id}: fusion reused from the cache")
                self.keys["fuse"] = key
                self._fused[memo] = hit
                return hit
        # the manifest's numbers beyond what the trajectory fit can take: one line naming it
        with computing("fusing the tracks", "drop", manifest_path):
            fd = fuse_tracks(tracks, m.model, m.release_height_ft, m.density_slug_ft3,
                             paper_from_s, notes)
        fd.used["missing"] = missing
        if key is not None:
            self.cache.put("fuse", key, fd, {"manifest": str(manifest_path)})
            self.keys["fuse"] = key
        self._fused[memo] = fd
        return fd

    def cached(self, stage: str, compute, material, code: tuple[str, ...] = FIT_CODE,
               about: dict | None = None):
        """compute() unless a result for `material` (what it depends on, any codec-ready
        value) and the `code` packages' digest is stored under `stage`."""
        key = None
        if self.cache.enabled:
            key = self._key(stage, material, code)
            hit = self.cache.get(stage, key)
            if hit is not None:
                self._say(f"annulus-drop: {stage} reused from the cache")
                return hit
        value = compute()
        if key is not None:
            self.cache.put(stage, key, value, about)
        return value

    @staticmethod
    def _key(stage: str, material, code: tuple[str, ...] = FIT_CODE) -> str:
        return key_of({"stage": stage, "code": code_digest(code), "material": material})

    def fit(self, data, **options):
        """annulus.match.fit_drop(data, **options), cached by the data's content."""
        import annulus.match

        material = {"data": data, "options": options}
        return self.cached(
            "fit", lambda: self.take(("fit", self._key("fit", material)),
                                     annulus.match.fit_drop, data, **options),
            material, about={"n": data.n, "model": data.model.id})

    def prefetch_fit(self, data, **options) -> None:
        """Start `fit(data, **options)` on the cluster or the local pool unless it is cached."""
        import annulus.match

        key = self._key("fit", {"data": data, "options": options})
        if not self._stored("fit", key):
            self.prefetch(("fit", key), annulus.match.fit_drop, data, **options)

    def _stored(self, stage: str, key: str) -> bool:
        return self.cache.folder is not None and \
            (self.cache.folder / stage / f"{key}.json").is_file()

    def diagnose(self, inp, speed_fps: float | None = None):
        """annulus.diagnose.diagnose(inp, speed_fps=...), cached by its input; its candidate
        fits on the local pool (`local_pool`)."""
        from annulus.cache.diagnosis import restore, storable
        from annulus.diagnose import select

        key = self._key("diagnose", {"input": inp, "speed_fps": speed_fps}, DIAG_CODE)
        if self.cache.enabled:
            hit = self.cache.get("diagnose", key)
            if hit is not None:
                self._say("annulus-drop: diagnose reused from the cache")
                return restore(hit, inp)
        diag = self.take(("diagnose", key), select.diagnose, inp, speed_fps=speed_fps,
                         pool=self.local_pool())
        if self.cache.enabled:
            self.cache.put("diagnose", key, storable(diag), {"n": inp.data.n})
        return diag

    def prefetch_diagnose(self, inp, speed_fps: float | None = None) -> None:
        """With a client, start `diagnose(inp, speed_fps)` on the cluster unless it is cached
        (locally it runs from here, its fits on the pool)."""
        from annulus.diagnose import select

        key = self._key("diagnose", {"input": inp, "speed_fps": speed_fps}, DIAG_CODE)
        if self.client is not None and not self._stored("diagnose", key):
            self.prefetch(("diagnose", key), select.diagnose, inp, speed_fps=speed_fps)

    def campaign(self, datas: list, **options):
        """annulus.match.fit_campaign(datas, **options), cached by the drops' data."""
        import annulus.match

        return self.cached("campaign",
                           lambda: self.run(annulus.match.fit_campaign, datas, **options),
                           {"data": datas, "options": options}, about={"drops": len(datas)})
