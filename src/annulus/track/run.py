"""One camera's clip, read once in film-frame order, to the per-frame track table.

Stages: frames -> image measurements and mark levels (per frame, in workers) -> the camera's
clock (timing and release lamps) -> status per frame -> perspective geometry -> table.
Top cameras measure the base (`measure.measure_top`) and give attitude; side cameras measure
the silhouette (`side.measure.measure_side`) and give the c.g.'s position (`annulus.track.side.silhouette`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from annulus.errors import InputError
from annulus.footage.frames import Frame, FrameSource, prefetched
from annulus.geometry.camera import Camera
from annulus.track import marks
from annulus.track.clock import Clock, fit_clock
from annulus.track.consistency import model_notes, numbering_notes
from annulus.track.top.geometry import flight_path_angles, frame_attitude
from annulus.world.registry import CameraSpec, Model

COLUMNS = ["frame", "t_s", "status", "cx_px", "cy_px", "a_px", "b_px", "theta_deg",
           "light_x_px", "light_y_px", "range_ft", "alpha_light_deg", "alpha_ellipse_deg",
           "alpha_t_deg", "sigma_alpha_deg", "phase_deg", "roll_deg",
           # the two tilt estimates apart, for the light-against-ellipse check (diagnosis)
           "phase_light_deg", "phase_ellipse_deg", "sigma_light_deg", "sigma_ellipse_deg",
           # the circle's centre in the picture and the c.g. in B, with their sigmas
           "sigma_phase_deg", "base_u_px", "base_v_px", "sigma_base_px", "cg_x_ft", "cg_y_ft",
           "cg_z_ft", "sigma_cg_lateral_ft", "sigma_gate_px"]
STATUSES = ("ok", "partial", "no_model", "no_light", "damaged", "release_segment")


@dataclass(frozen=True)
class ClipTrack:
    table: pd.DataFrame
    clock: Clock | None
    spec: CameraSpec
    notes: tuple[str, ...]


@dataclass(frozen=True)
class _Job:
    path: str
    numbers: tuple[int, ...]
    spec: CameraSpec
    lamp_xy: tuple[float, float] | None
    jpeg: bool
    ref: object | None = None  # the gate-weave reference (track.weave)
    to_end: bool = False       # a video's last run: read on to its end (its frame count
    #                            from the container is only a hint)


@dataclass(frozen=True)
class ClipPlan:
    """A clip read up to its first readable frame, the rest split into `_Job`s: `rows` and
    `jpegs` of the frames read so far (all of them when `jobs` is empty) and the frame
    ranges left, each measured by `_run_job` anywhere (a local process or a Dask worker;
    `annulus.pipeline.executor`). `join_clip` puts the results together in the order of
    `jobs`."""
    path: str
    n_frames: int
    rows: tuple
    jpegs: tuple
    jobs: tuple[_Job, ...]


def _marks(frame: Frame, job: _Job) -> dict:
    """What a decoded frame's measurement needs that does not depend on the frame before:
    the mark levels."""
    lamp = None if job.lamp_xy is None else np.asarray(job.lamp_xy)
    return {"box_level": marks.box_level(frame.image, job.spec.marks.timing_lamp_box_px),
            "lamp_level": marks.lamp_level(frame.image, lamp)}


def _measured(frames, job: _Job):
    """(frame, row, JPEG) for each of `frames` in order, decoded ahead in a reader thread,
    each run of `CHUNK` frames measured from no prior."""
    # The reader thread takes on the mark levels only when it has time to spare (a frame
    # waiting: the readers are the slower); when decoding is the slower (a side clip) they
    # are found here. The results are the same either way. (The top cameras' gate-weave
    # searches are not taken on ahead: done there for every patch, against here only for
    # those clear of the model, they cost more CPU than they saved.)
    def ahead(fr, spare):
        return _marks(fr, job) if spare and fr.image is not None else None

    prior = None
    for i, (fr, early) in enumerate(prefetched(frames, work=ahead)):
        if i % CHUNK == 0:   # (a video's last run may go on past CHUNK frames)
            prior = None
        row, prior, jpeg = _measure(fr, job, prior, early)
        yield fr, row, jpeg


def _measure(frame: Frame, job: _Job, prior, early: dict | None = None):
    """Row of raw measurements for one decoded frame, the prior for the next, and JPEG.
    `early`: `_marks`'s for this frame, where already worked out."""
    from annulus.track.side.measure import measure_side  # the image readers
    from annulus.track.top.measure import measure_top

    row: dict = {"frame": frame.number, "problem": frame.problem}
    img = frame.image
    if img is None:
        row["status2d"] = "damaged"
        return row, None, b""
    early = early or _marks(frame, job)
    row["box_level"], row["lamp_level"] = early["box_level"], early["lamp_level"]
    intr = job.spec.intrinsics
    if job.spec.kind == "side":
        cols, status = measure_side(img, intr.picture_columns, job.ref, intr.principal_point_px,
                                    prior)
        prior = (cols["weave_dx_px"], cols["weave_dy_px"], cols["weave_deg"])
    else:
        cols, status, prior = measure_top(img, intr.picture_columns, prior, job.ref,
                                          intr.principal_point_px, job.lamp_xy)
    row.update(cols)
    row["status2d"] = status
    jpeg = b""
    if job.jpeg:
        from annulus.viz.recording import encode_frame
        jpeg = encode_frame(img)
    return row, prior, jpeg


def _scan_shape(spec: CameraSpec) -> tuple[int, int]:
    return spec.intrinsics.height_px, spec.intrinsics.width_px


def _run_job(job: _Job) -> list[tuple[dict, bytes]]:
    src = FrameSource(job.path, _scan_shape(job.spec))
    if src.video:  # a seek to the run's first frame, then its frames in order
        frames = src.iter_video(job.numbers[0], None if job.to_end else job.numbers[-1] + 1)
    else:
        frames = src.iter_numbers(set(job.numbers))
    return [(row, jpeg) for _, row, jpeg in _measured(frames, job)]


def _release_lamp(src: FrameSource, lit: np.ndarray, guess: np.ndarray, spec: CameraSpec,
                  lit_number: int | None = None):
    """The release lamp's pixel: the spot that goes dark between the first frame and the last
    frame of the first scanned segment (after release), so that a static bright feature near
    where the sidecar puts the lamp is not taken for it; the first frame alone if the clip
    has no later frame of its first segment."""
    nums = np.asarray(src.numbers)
    cols = spec.intrinsics.picture_columns
    k0 = int(nums[0]) if lit_number is None or not len(nums) else lit_number
    if len(nums) > 2 and not src.video:
        gaps = np.flatnonzero(np.diff(nums) > 1)
        last = int(nums[gaps[0]] if len(gaps) else nums[-1])
        dark = next(iter(src.iter_numbers({last})), None)
        if dark is not None and dark.image is not None and last > k0:
            return marks.find_lamp_by_change(lit, dark.image, guess, picture=cols)
    return marks.find_lamp(lit, guess, picture=cols)


MAX_FRAME_NOTES = 5   # unreadable frames named one by one in a clip's notes
CHUNK = 64  # frames a reader task measures in order, the first without a prior: fixed, so
#            a clip's results are the same on any number of workers (or a cluster)


def plan_clip(path: str | Path, spec: CameraSpec, workers: int = 1, jpeg: bool = False,
              progress: bool = False) -> ClipPlan:
    """The clip read up to its first readable frame (the release lamp's pixel, the gate-weave
    reference and, when the model is not yet in it, the background), the rest as runs of
    `CHUNK` frames, each measured in order from no prior; with one worker the clip is read
    whole here, run by run the same way (no jobs left). A video's runs each seek to their
    first frame (`FrameSource.iter_video`)."""
    src = FrameSource(path, _scan_shape(spec))
    numbers = list(src.numbers)
    cam = Camera.from_spec(spec)
    # The first frame that can be read (before release: the lamp is lit) fixes the release
    # lamp's pixel and the gate-weave reference; damaged frames before it are only flagged.
    it = iter(src)
    head: list[Frame] = []
    first = None
    for fr in it:
        if fr.image is not None:
            first = fr
            break
        head.append(fr)
    if first is None:
        if not head:
            raise InputError("no frames", path)
        h, w = _scan_shape(spec)
        raise InputError(f"none of the {len(head)} frames could be read as a {w}x{h} "
                         f"8- or 16-bit scan (frame {head[0].number}: {head[0].problem})",
                         path)
    guess = cam.project(np.asarray(spec.marks.release_lamp_ft, float))
    lamp_xy = _release_lamp(src, first.image, guess, spec, first.number)
    ref = None
    if first.image is not None:
        from annulus.track.weave import reference

        ref = reference(first.image, spec.intrinsics.picture_columns,
                        spec.intrinsics.principal_point_px,
                        texture="wall" if spec.kind == "side" else "patches")
    job0 = _Job(str(path), (), spec, None if lamp_xy is None else tuple(lamp_xy), jpeg, ref)
    rows, jpegs = [], []
    for fr in head:
        row, _, jp = _measure(fr, job0, None)
        rows.append(row)
        jpegs.append(jp)
    row0, _, jpeg0 = _measure(first, job0, None)
    rows.append(row0)
    jpegs.append(jpeg0)
    if ref is not None and spec.kind != "side" and row0["status2d"] == "no_model":
        # the model not yet in the picture: this frame is the background behind the base
        from annulus.track.weave import with_background
        ref = with_background(ref, first.image, lamp_xy)
        job0 = replace(job0, ref=ref)
    rest = numbers[len(head) + 1:]
    if _counts(progress):
        progress.add_total(len(numbers))
        progress.update(len(rows))
    if workers <= 1 or not rest:
        for i, (fr, row, jp) in enumerate(_measured(it, job0)):
            rows.append(row)
            jpegs.append(jp)
            if _counts(progress):
                progress.update(1)
            elif progress and i % 200 == 0:
                print(f"\r{Path(path).name}: frame {fr.number} ({len(rows)}/{len(numbers)})",
                      end="", file=sys.stderr)
        jobs = ()
    else:
        jobs = tuple(replace(job0, numbers=tuple(int(x) for x in rest[i:i + CHUNK]),
                             to_end=src.video and i + CHUNK >= len(rest))
                     for i in range(0, len(rest), CHUNK))
    return ClipPlan(str(path), len(numbers), tuple(rows), tuple(jpegs), jobs)


def join_clip(plan: ClipPlan, results) -> tuple[pd.DataFrame, list[bytes]]:
    """The raw table and JPEGs from a plan and its jobs' results (in the order of jobs)."""
    rows, jpegs = list(plan.rows), list(plan.jpegs)
    for res in results:
        for row, jp in res:
            rows.append(row)
            jpegs.append(jp)
    return pd.DataFrame(rows), jpegs


def read_clip(path: str | Path, spec: CameraSpec, workers: int = 1, jpeg: bool = False,
              progress: bool = True, executor=None) -> tuple[pd.DataFrame, list[bytes]]:
    """Decode every frame once; measure it. Returns the raw table and JPEGs (if asked).
    With workers > 1 the clip is split into runs of `CHUNK` frames, measured on `executor`
    (a `concurrent.futures.Executor`; `annulus.pipeline.executor`) or else here in turn."""
    plan = plan_clip(path, spec, workers, jpeg, progress)
    futures = [executor.submit(_run_job, job) for job in plan.jobs] if executor else []
    results = []
    try:
        for i, job in enumerate(plan.jobs):
            results.append(futures[i].result() if futures else _run_job(job))
            if _counts(progress):
                progress.update(len(job.numbers))
            elif progress:
                print(f"\r{Path(path).name}: {i + 1}/{len(plan.jobs)} chunks", end="",
                      file=sys.stderr)
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
    if progress and not _counts(progress):
        print(file=sys.stderr)
    return join_clip(plan, results)


def _counts(progress) -> bool:
    """`progress` is a counter of frames (`annulus.progress.Progress`), not a flag."""
    return hasattr(progress, "update") and hasattr(progress, "add_total")


def _segments(frames: np.ndarray) -> np.ndarray:
    """Index of the scanned segment each frame belongs to (split at gaps in numbering)."""
    gaps = np.diff(frames) > 1
    return np.concatenate([[0], np.cumsum(gaps)])


def timeline(raw: pd.DataFrame, spec: CameraSpec, release: np.ndarray | None = None
             ) -> tuple[pd.DataFrame, Clock | None, list]:
    """The clip's clock from its lamps; adds t_s and status (release_segment set). The
    release segment is, where `release` (a mask over the rows in frame order) does not say,
    the scanned segment (split at gaps in numbering) that holds t = 0 or ends before 0.75 s."""
    notes = []
    raw = raw.sort_values("frame").reset_index(drop=True)
    frames = raw.frame.to_numpy()
    good = raw.status2d.to_numpy() != "damaged"
    for col in ("box_level", "lamp_level"):
        if col not in raw:
            raw[col] = np.nan
    usable = good & np.isfinite(raw.box_level.to_numpy())
    clock = None
    if usable.sum() >= 3:
        clock = fit_clock(frames[usable], raw.box_level.to_numpy()[usable],
                          np.nan_to_num(raw.lamp_level.to_numpy()[usable]),
                          spec.intrinsics.nominal_fps, spec.marks.timing_period_s,
                          spec.marks.timing_pulse_s)
    if clock is None:
        notes.append("no timing lamp found (no regular pulses in the timing box): frame times "
                     "from the nominal rate, t = 0 unknown")
        t = (frames - frames[0]) / spec.intrinsics.nominal_fps
    else:
        t = clock.t(frames)
        if not math.isfinite(clock.release_lamp_t_s):
            notes.append("release lamp not seen: t = 0 taken from the pulse nearest the start")
    seg = _segments(frames)
    status = raw.status2d.to_numpy().astype(object)
    if release is not None:
        status[np.asarray(release, bool) & (status != "damaged")] = "release_segment"
    elif clock is not None:
        for s in np.unique(seg):
            ts = t[seg == s]
            if ts.min() <= 0.0 <= ts.max() or ts.max() < 0.75:
                status[(seg == s) & (status != "damaged")] = "release_segment"
    return raw.assign(t_s=t, status=status).drop(columns=["status2d"]), clock, notes


def _top_geometry(raw: pd.DataFrame, spec: CameraSpec, model: Model) -> pd.DataFrame:
    from annulus.track.top.measure import to_mean_gate

    raw = to_mean_gate(raw, spec.intrinsics.principal_point_px)
    use = raw.status.isin(["ok", "partial"]).to_numpy()
    cam = Camera.from_spec(spec)
    geo = flight_path_angles(frame_attitude(raw[use].reset_index(drop=True), cam, model), model)
    table = raw.merge(
        geo[["frame"] + [c for c in geo.columns if c not in raw.columns]], on="frame", how="left")
    for c in COLUMNS:
        if c not in table:
            table[c] = np.nan
    return table[COLUMNS + [c for c in table.columns if c not in COLUMNS]]


def _side_geometry(raw: pd.DataFrame, spec: CameraSpec, model: Model) -> pd.DataFrame:
    from annulus.track.side.silhouette import SIDE_COLUMNS, side_geometry

    for c in ("cu_px", "cv_px", "sig_cu_px", "sig_cv_px", "area_px"):
        if c not in raw:
            raw[c] = np.nan
    table = side_geometry(raw, Camera.from_spec(spec), model, spec.intrinsics.picture_columns)
    for c in SIDE_COLUMNS:
        if c not in table:
            table[c] = np.nan
    return table[SIDE_COLUMNS + [c for c in table.columns if c not in SIDE_COLUMNS]]


def analyse_clip(raw: pd.DataFrame, spec: CameraSpec, model: Model,
                 release: np.ndarray | None = None) -> ClipTrack:
    """Clock, status and geometry for one clip's raw measurements. Top cameras: the table of
    `COLUMNS` (attitude); side cameras: `annulus.track.side.silhouette.SIDE_COLUMNS` (c.g. position in
    the plane through the drop line, body axis taken as straight down). `release`: see
    `timeline`."""
    raw, clock, notes = timeline(raw, spec, release)
    notes += numbering_notes(raw.frame.to_numpy(), raw.t_s.to_numpy(), model,
                             spec.intrinsics.nominal_fps, clock is not None)
    if spec.kind == "side":
        table = _side_geometry(raw, spec, model)
        if "weave_dy_px" in table and not np.isfinite(table.weave_dy_px).any() and \
                table.status.isin(["ok", "partial"]).any():
            notes.append("gate weave not measured (no reference frame): positions uncorrected")
        return ClipTrack(table, clock, spec, tuple(notes))
    table = _top_geometry(raw, spec, model)
    timed = clock is not None and math.isfinite(clock.release_lamp_t_s)
    return ClipTrack(table, clock, spec, tuple(notes + model_notes(table, spec, model, timed)))


def track_clip(path: str | Path, spec: CameraSpec, model: Model, workers: int = 1,
               jpeg: bool = False, progress: bool = True, executor=None
               ) -> tuple[ClipTrack, list[bytes]]:
    """One clip's ClipTrack (and JPEGs in frame order); `read_clip` for the arguments."""
    raw, jpegs = read_clip(path, spec, workers, jpeg, progress, executor)
    return finish_track(raw, jpegs, spec, model, path)


def track_plan(plan: ClipPlan, spec: CameraSpec, model: Model, *results) -> ClipTrack:
    """track_clip's ClipTrack from a plan and its jobs' results (`annulus.pipeline`)."""
    raw, jpegs = join_clip(plan, results)
    return finish_track(raw, jpegs, spec, model, plan.path)[0]


def _file_names(path: str | Path) -> dict[int, str]:
    """Frame number -> its file (clip folder/name) in an image-sequence clip."""
    try:
        src = FrameSource(path, None)
    except InputError:
        return {}
    if src.video:
        return {}
    return {int(k): f"{Path(path).name}/{f.name}" for k, f in zip(src.numbers, src.files)}


def finish_track(raw: pd.DataFrame, jpegs: list[bytes], spec: CameraSpec, model: Model,
                 path: str | Path) -> tuple[ClipTrack, list[bytes]]:
    """The ClipTrack (and JPEGs in frame order) from a clip's raw measurements."""
    if raw.empty:
        raise InputError("no frames", path)
    if (raw.status2d == "damaged").all():
        raise InputError(f"every one of the {len(raw)} frames is damaged (unreadable, or all "
                         "black or white)", path)
    order = np.argsort(raw.frame.to_numpy(), kind="stable")
    if FrameSource.is_video_clip(path):
        from annulus.track.video import analyse_video
        ct = analyse_video(raw, spec, model)
    else:
        ct = analyse_clip(raw, spec, model)
    bad = raw[(raw.status2d == "damaged") & (raw.problem.astype(str) != "")].sort_values("frame")
    if len(bad):
        # one note per unreadable frame, naming its file (the first few; then a count)
        names = _file_names(path)
        said = [f"{names.get(int(r.frame), f'frame {r.frame}')}: {r.problem} (damaged)"
                for r in bad.head(MAX_FRAME_NOTES).itertuples()]
        if len(bad) > MAX_FRAME_NOTES:
            said.append(f"{len(bad) - MAX_FRAME_NOTES} more frames unreadable (the problem "
                        "column of the table names each)")
        ct = replace(ct, notes=(*ct.notes, *said))
    return ct, [jpegs[i] for i in order]
