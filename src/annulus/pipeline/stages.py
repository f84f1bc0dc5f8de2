"""The stages of a drop as starters: each starts its work on the executor
(`annulus.pipeline.executor`) and returns a thunk for its result, with the cache around it
(`annulus.cache.wrap.cached`). `annulus.pipeline.drop` calls them in order.

What each stage's result is keyed by (besides the digest of the code it runs):

- track: the clip's content (`annulus.cache.store.clip_digest`), its CameraSpec, the model;
- fuse: each clip's track material (or why it is missing: `Tracked.inputs`), the
  manifest's fields (not its path), paper_from_s;
- fit: the DropData (fused samples, model, roll rate) and the fit options;
- diagnose: the DiagnosisInput and the speed (`annulus.cache.diagnosis`: its stored form);
- campaign: the drops' DropData and the options.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path

import annulus.pipeline.executor as ex
from annulus.cache.store import StageCache, clip_digest
from annulus.cache.wrap import cached
from annulus.errors import computing
from annulus.footage.manifest import Manifest
from annulus.pipeline.result import Tracked

BASE = ("__init__.py", "errors.py", "cache")
TRACK_CODE = (*BASE, "track", "geometry", "footage", "world", "physics")
FUSE_CODE = (*TRACK_CODE, "fuse")
FIT_CODE = (*BASE, "match", "physics", "world")
DIAG_CODE = (*FIT_CODE, "diagnose", "fuse")


@dataclasses.dataclass
class Stages:
    """The cached stages of one run, sharing its cache, executor and progress.

    Parameters
    ----------
    cache : StageCache
        Where finished stages are kept (a folder of None: never).
    executor : concurrent.futures.Executor or None
        Where the work runs (None: here).
    workers : int
        More than one splits each clip into runs of frames for the executor.
    progress : bool
        Progress bars and cache messages on stderr.
    """

    cache: StageCache
    executor: Executor | None = None
    workers: int = 1
    progress: bool = True

    def __post_init__(self):
        self.cache.log = self.say
        c = self.cache
        self._split = self.workers > 1 or self.executor is not None
        self.track = cached(c, "track", TRACK_CODE, self._track_start,
                            lambda folder, spec, model, digest, bar:
                                track_material(digest, spec, model),
                            about=lambda folder, spec, *_: {"profile": spec.profile,
                                                            "clip": str(folder)},
                            label=lambda folder, spec, *_: spec.profile)
        self.fuse = cached(c, "fuse", FUSE_CODE, _later_here(_fuse), _fuse_material,
                           about=lambda m, *_: {"drop": m.id}, label=lambda m, *_: m.id)
        self.fit = cached(c, "fit", FIT_CODE, self._fit_start,
                          lambda data, **o: {"data": data, "options": o},
                          about=lambda data, **o: {"model": data.model.id, "n": data.n})
        self.diagnose = cached(c, "diagnose", DIAG_CODE, self._diagnose_start,
                               lambda inp, speed_fps: {"input": inp, "speed_fps": speed_fps},
                               store=_storable, restore=_restore,
                               about=lambda inp, speed_fps: {"n": inp.data.n})
        self.campaign = cached(c, "campaign", FIT_CODE, self._campaign_start,
                               lambda datas, **o: {"data": datas, "options": o},
                               about=lambda datas, **o: {"drops": len(datas)})

    def say(self, msg: str) -> None:
        if self.progress:
            print(msg, file=sys.stderr)

    def digest(self, folder: Path) -> str | None:
        """The clip's content digest for its track key (None: uncached, and why said)."""
        if not self.cache.enabled:
            return None
        try:
            return clip_digest(folder, self.cache.memo_dir)
        except OSError as e:
            self.say(f"annulus-drop: {folder}: not hashed ({e}); tracking uncached")
            return None

    def _track_start(self, folder: Path, spec, model, digest, bar) -> Callable:
        """Plan the clip here (its first frames; all of them without a split), its runs of
        frames on the executor; the thunk joins them (`annulus.track.run`)."""
        import annulus.track.run as track_run

        plan = track_run.plan_clip(folder, spec, 2 if self._split else 1,
                                   progress=bar or False)
        on = self.executor
        futs = [on.submit(track_run._run_job, job) if on else None for job in plan.jobs]
        for job, f in zip(plan.jobs, futs):
            if f is not None and bar:
                f.add_done_callback(functools.partial(_count, bar, len(job.numbers)))

        def finish():
            try:
                parts = [f.result() if f is not None else track_run._run_job(job)
                         for job, f in zip(plan.jobs, futs)]
            except BaseException:
                for f in futs:
                    if f is not None:
                        f.cancel()
                raise
            return track_run.track_plan(plan, spec, model, *parts)
        return finish

    def _fit_start(self, data, **options) -> Callable:
        import annulus.match

        return ex.later(ex.warm(self.executor), annulus.match.fit_drop, data, **options)

    def _diagnose_start(self, inp, speed_fps) -> Callable:
        """The diagnosis here, its candidates' fits on the executor."""
        from annulus.diagnose import select

        return lambda: select.diagnose(inp, speed_fps=speed_fps, pool=ex.warm(self.executor))

    def _campaign_start(self, datas, **options) -> Callable:
        import annulus.match

        return ex.later(self.executor, annulus.match.fit_campaign, datas, **options)


def track_material(digest: str | None, spec, model) -> dict | None:
    """What a clip's track is keyed by (None: a clip not hashed, tracked uncached)."""
    return None if digest is None else {"clip": digest, "spec": spec, "model": model}


def _count(bar, n: int, _future) -> None:
    """A run of frames done: its frames onto the tracking bar."""
    bar.update(n)


def _later_here(fn: Callable) -> Callable:
    """A stage computed here when its result is asked for."""
    return lambda *a, **kw: (lambda: fn(*a, **kw))


def _fuse(m: Manifest, tr: Tracked, paper_from_s: float = 3.0):
    from annulus.fuse.fuse import fuse_tracks

    # the manifest's numbers beyond what the trajectory fit can take: one line naming it
    with computing("fusing the tracks", "drop", m.path):
        fd = fuse_tracks(tr.tracks, m.model, m.release_height_ft, m.density_slug_ft3,
                         paper_from_s, tr.notes)
    fd.used["missing"] = list(tr.missing)
    return fd


def _fuse_material(m: Manifest, tr: Tracked, paper_from_s: float = 3.0):
    if any(k is None for _, k in tr.inputs):
        return None
    return {"clips": tr.inputs, "manifest": dataclasses.replace(m, path=None),
            "paper_from_s": paper_from_s, "notes": tr.notes}


def _storable(diag):
    from annulus.cache.diagnosis import storable

    return storable(diag)


def _restore(stored, inp, speed_fps):
    from annulus.cache.diagnosis import restore

    return restore(stored, inp)
