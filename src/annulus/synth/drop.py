"""A whole synthetic drop: plan each camera (pose, clock, segments, film defects), render its
frames (in parallel over cameras and frame chunks), and write the clips, the manifest and the
truth folder.

Output layout (DIR):

- ``manifest.toml`` (WORLD.md's drop manifest, clip paths relative to it)
- ``clips/<profile>/frame_NNNNNN.png`` + ``camera.toml`` (the sidecar: the pose as stated)
- ``truth/`` (never read by the analysis): ``description.toml`` (the description, effect
  included), ``trajectory.csv`` (every 10 ms, release to net), per camera
  ``<profile>.csv`` (one row per rendered frame, `TRUTH_COLUMNS`) and ``<profile>.toml``
  (true fps, camera start, true and stated pose, light sigma, defect sizes).

Truth table columns (`TRUTH_COLUMNS`), at each frame's stamp (mid-exposure) and through the
true camera, without gate weave: ``t_s`` s since release; ``segment`` release | data;
``damaged`` "" | truncated | black | white; ``alpha_t_deg``, ``phase_deg``, ``roll_deg``,
``p_rps`` as `annulus.physics.observables`; ``range_ft`` camera to base centre; ``base_x_px,
base_y_px`` image of the base centre; ``light_x_px, light_y_px`` image of the light and
``light_visible`` (seen through the hole); ``outer_*`` / ``inner_*`` the exact image ellipses of
the 7-in and 4-in circles (centre, semi-axes a >= b, angle of a from +u toward +v); ``base_facing``
(the camera sees the base face), ``in_picture`` (the base centre's image is in the picture),
``n_samples`` sub-exposure samples, ``timing_overlap_s`` the exposure's overlap with timing
pulses, ``release_lamp_frac`` the fraction of the exposure before t = 0, ``gain`` the flicker
gain, ``weave_*`` the gate weave (see `annulus.synth.film`).

Camera clocks: the true rate is the nominal times (1 + U(-0.028, 0.028)); the camera starts
U(5, 10) s before release; film frame k is exposed over [t_start + k/f, t_start + (k + 1/2)/f]
and stamped at the middle. Segments: the release segment holds the frames stamped within 0.5 s
of release, the data segment those stamped from 1.0 s after release to the net (top cameras)
or while any part of the model is in the picture, two frames either side (side cameras).
Per-drop poses: each default position moves by U(-0.3, 0.3) ft and each look-at point by
U(-0.5, 0.5) ft per component; the sidecar states the moved pose. With camera_pose_error the
picture of camera TOP_ORDER[camera_index] is taken from that pose turned by `deg`.

Every random draw comes from the seed and a key path (camera, purpose, frame number), so the
output does not depend on --workers, --cameras or --window (a windowed render is a subset of
the full one, frame for frame).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import tomli_w

from annulus.errors import InputError
from annulus.footage.atomic import write_text
from annulus.footage.manifest import Manifest, write_manifest
from annulus.footage.sidecar import sidecar_dict, write_sidecar
from annulus.geometry.camera import Camera
from annulus.physics.observables import attitude_angles, observables
from annulus.physics.rigid import roll_angle
from annulus.physics.sixdof import simulate
from annulus.progress import Progress
from annulus.synth.description import DropDescription, description_dict
from annulus.synth.film import FilmPlan, FilmProcess, plan_film, timing_overlap
from annulus.synth.render import CameraRenderer, Exposure
from annulus.synth.scene import (
    TOP_ORDER,
    Body,
    base_ellipse,
    base_faces,
    jittered_pose,
    rng_for,
    rotated_pose,
    surface_points_body,
)
from annulus.world.registry import WORLD, CameraSpec, camera_profile, camera_profiles

FPS_SPREAD = 0.028
START_S = (5.0, 10.0)
RELEASE_HALF_S = 0.5
TOP_DATA_START_S = 1.0
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY,
              cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]

TRUTH_COLUMNS = [
    "frame", "t_s", "segment", "damaged", "alpha_t_deg", "phase_deg", "roll_deg", "p_rps",
    "range_ft", "base_x_px", "base_y_px", "light_x_px", "light_y_px", "light_visible",
    "outer_cx_px", "outer_cy_px", "outer_a_px", "outer_b_px", "outer_theta_deg",
    "inner_cx_px", "inner_cy_px", "inner_a_px", "inner_b_px", "inner_theta_deg",
    "base_facing", "in_picture", "n_samples", "timing_overlap_s", "release_lamp_frac",
    "gain", "weave_dx_px", "weave_dy_px", "weave_deg",
]


@dataclass(frozen=True)
class CameraPlan:
    """Everything fixed for one camera in one drop."""

    profile: str
    stated: CameraSpec          # what the sidecar says
    true: CameraSpec            # what the picture is taken with
    fps: float                  # true rate
    t_start_s: float            # camera start, s since release (negative)
    light_sigma_px: float
    release_frames: np.ndarray  # full segments, film frame numbers
    data_frames: np.ndarray
    frames: np.ndarray          # the frames to render (after --window)
    film: FilmPlan

    @property
    def kind(self) -> str:
        return self.stated.kind

    def exposure(self, k: int) -> Exposure:
        t0 = self.t_start_s + k / self.fps
        return Exposure(t0, t0 + 0.5 / self.fps)

    def t_mid(self, k) -> np.ndarray:
        return self.t_start_s + (np.asarray(k, float) + 0.25) / self.fps

    def segment(self, k: int) -> str:
        return "release" if k <= self.release_frames[-1] else "data"


@dataclass(frozen=True)
class DropPlan:
    desc: DropDescription
    body: Body
    cameras: tuple[CameraPlan, ...]


def make_body(desc: DropDescription) -> Body:
    traj = simulate(desc.sim_params())
    if not math.isfinite(traj.t_net_s):
        raise InputError("the simulated drop never reaches the net", desc.source, "drop")
    off, az = 0.0, 0.0
    light = desc.params_of("light_offset")
    if light is not None:
        off, az = light["offset_in"], light["az_deg"]
    return Body(traj, desc.model, off, az, desc.side_look)


def _frames_between(t_start: float, fps: float, a: float, b: float) -> np.ndarray:
    """Frame numbers whose stamp t_start + (k + 1/4)/fps lies in [a, b]."""
    k0 = math.ceil((a - t_start) * fps - 0.25 - 1e-9)
    k1 = math.floor((b - t_start) * fps - 0.25 + 1e-9)
    return np.arange(k0, k1 + 1) if k1 >= k0 else np.arange(0)


def side_view_interval(spec: CameraSpec, body: Body) -> tuple[float, float] | None:
    """First and last time any part of the model is inside the picture."""
    cam = Camera.from_spec(spec)
    t = np.arange(0.0, body.t_net_s, 0.002)
    s = body.states(t)
    pts = surface_points_body(body.model, 16)[::7]
    P = body.base_centre(s)[:, None, :] + np.einsum("nij,mj->nmi", s.R, pts)
    uv = cam.project(P)
    i = spec.intrinsics
    u0, u1 = i.picture_columns
    inside = ((uv[..., 0] >= u0 - 0.5) & (uv[..., 0] <= u1 - 0.5) & (uv[..., 1] >= -0.5)
              & (uv[..., 1] <= i.height_px - 0.5)).any(axis=1)
    if not inside.any():
        return None
    idx = np.flatnonzero(inside)
    return float(t[idx[0]]), float(t[idx[-1]])


def plan_camera(desc: DropDescription, body: Body, profile: str,
                window: tuple[float, float] | None = None) -> CameraPlan:
    spec = camera_profile(profile)
    stated = spec.with_pose(jittered_pose(spec, desc.seed))
    true = stated
    p = desc.params_of("camera_pose_error")
    if p is not None:
        idx = int(round(p["camera_index"]))
        if not 0 <= idx < len(TOP_ORDER):
            raise InputError(f"camera_index must be 0..{len(TOP_ORDER) - 1}, got {idx}",
                             desc.source, "effect.params.camera_index")
        if TOP_ORDER[idx] == profile:
            true = stated.with_pose(rotated_pose(stated.pose, p["deg"], p["az_deg"]))
    g = rng_for(desc.seed, profile, "clock")
    fps = spec.intrinsics.nominal_fps * (1.0 + float(g.uniform(-FPS_SPREAD, FPS_SPREAD)))
    t_start = -float(g.uniform(*START_S))
    sigma = float(rng_for(desc.seed, profile, "light").uniform(0.8, 1.5))
    rel = _frames_between(t_start, fps, -RELEASE_HALF_S, RELEASE_HALF_S)
    if spec.kind == "top":
        data = _frames_between(t_start, fps, TOP_DATA_START_S, body.t_net_s)
    else:
        iv = side_view_interval(true, body)
        if iv is None:
            data = np.arange(0)
        else:
            data = _frames_between(t_start, fps, iv[0] - 2.0 / fps, iv[1] + 2.0 / fps)
    data = data[data > rel[-1] + 1]  # keep a gap in frame numbers
    frames_data = data
    if window is not None:
        tm = t_start + (data + 0.25) / fps
        frames_data = data[(tm >= window[0]) & (tm <= window[1])]
    release_frame = int(math.floor(-t_start * fps))  # the frame exposed across t = 0 (or last before)
    film = plan_film(desc.film.defects, desc.seed, profile, data, np.concatenate([rel, data]),
                     release_frame, spec.intrinsics.picture_columns)
    look = desc.side_look
    if spec.kind == "side" and look is not None and look.lens_sigma_px is not None:
        film = replace(film, lens_sigma_px=float(look.lens_sigma_px))
    return CameraPlan(profile, stated, true, fps, t_start, sigma, rel, data,
                      np.concatenate([rel, frames_data]), film)


def plan_drop(desc: DropDescription, cameras: list[str] | None = None,
              window: tuple[float, float] | None = None) -> DropPlan:
    known = list(camera_profiles())
    cams = known if cameras is None else cameras
    for c in cams:
        if c not in known:
            raise InputError(f"unknown camera {c!r} (known: {', '.join(known)})",
                             field="--cameras")
    body = make_body(desc)
    return DropPlan(desc, body, tuple(plan_camera(desc, body, c, window) for c in cams))


# ---------------------------------------------------------------- one camera's frames


class ClipRenderer:
    """Renders frames of one camera plan: optical picture, film, truth row."""

    def __init__(self, plan: CameraPlan, body: Body, desc: DropDescription):
        self.plan = plan
        self.body = body
        self.optics = CameraRenderer(plan.true, body, plan.light_sigma_px, desc.film.motion_blur)
        i = plan.true.intrinsics
        self.film = FilmProcess(plan.film, i.width_px, i.height_px, i.principal_point_px,
                                i.picture_columns, plan.true.marks.timing_lamp_box_px,
                                desc.film.bit_depth,
                                plan.kind == "side" and desc.side_look is not None
                                and desc.side_look.vignette_after_weave)
        self.cam = Camera.from_spec(plan.true)
        self.wind = np.asarray(body.traj.params.wind_fps, float)

    def frame(self, k: int) -> tuple[np.ndarray | None, dict]:
        """(image, truth row) of film frame k. A damaged frame is all black or white here, or
        (truncated) whole here and cut short by `encode`."""
        p = self.plan
        exp = p.exposure(k)
        m = p.true.marks
        ov = timing_overlap(exp.t_open, exp.t_close, m.timing_period_s, m.timing_pulse_s)
        frac_t = ov / (exp.t_close - exp.t_open)
        damaged = p.film.damaged_map.get(int(k), "")
        img = None
        if damaged in ("", "truncated"):
            optical = self.optics.picture(exp)
            img = self.film.develop(optical, int(k), frac_t)
        else:
            img = self.film.damaged_image(damaged)
        return img, self.truth_row(k, exp, ov, damaged)

    def truth_row(self, k: int, exp: Exposure, ov: float, damaged: str) -> dict:
        b, cam = self.body, self.cam
        s = b.states([exp.t_mid])
        c = b.base_centre(s)[0]
        L = b.light(s)[0]
        alpha, phase = attitude_angles(s.R, s.v - self.wind)
        buv = cam.project(c)
        luv = cam.project(L)
        _, vis, _ = self.optics.light_samples(s)
        outer = base_ellipse(cam, c, s.yb[0], s.zb[0], WORLD.annulus_outer_radius_in)
        inner = base_ellipse(cam, c, s.yb[0], s.zb[0], WORLD.annulus_inner_radius_in)
        i = self.plan.true.intrinsics
        inpic = bool(i.picture_columns[0] - 0.5 <= buv[0] <= i.picture_columns[1] - 0.5
                     and -0.5 <= buv[1] <= i.height_px - 0.5)
        dx, dy, deg = self.plan.film.weave(int(k))
        row = {
            "frame": int(k), "t_s": exp.t_mid, "segment": self.plan.segment(int(k)),
            "damaged": damaged, "alpha_t_deg": math.degrees(alpha[0]),
            "phase_deg": math.degrees(phase[0]), "roll_deg": math.degrees(roll_angle(s.R)[0]),
            "p_rps": s.omega_b[0, 0] / (2 * math.pi),
            "range_ft": float(np.linalg.norm(c - cam.C)),
            "base_x_px": buv[0], "base_y_px": buv[1], "light_x_px": luv[0],
            "light_y_px": luv[1], "light_visible": int(bool(vis[0])),
        }
        for name, e in (("outer", outer), ("inner", inner)):
            for key, v in zip(("cx_px", "cy_px", "a_px", "b_px", "theta_deg"), e):
                row[f"{name}_{key}"] = v
        row.update(base_facing=int(base_faces(cam, c, s.xb[0])), in_picture=int(inpic),
                   n_samples=len(self.optics.sample_times(exp)), timing_overlap_s=ov,
                   release_lamp_frac=min(max(-exp.t_open / (exp.t_close - exp.t_open), 0.0),
                                         1.0),
                   gain=self.film.gain(int(k)), weave_dx_px=dx, weave_dy_px=dy, weave_deg=deg)
        return row

    def encode(self, k: int, img: np.ndarray, damaged: str) -> bytes:
        ok, buf = cv2.imencode(".png", img, PNG_PARAMS)
        if not ok:
            raise RuntimeError("PNG encoding failed")
        data = buf.tobytes()
        if damaged == "truncated":
            frac = float(rng_for(self.plan.film.seed, self.plan.profile, "truncate", int(k))
                         .uniform(0.2, 0.7))
            data = data[:max(64, int(len(data) * frac))]
        return data


def frame_name(k: int) -> str:
    return f"frame_{int(k):06d}.png"


# ---------------------------------------------------------------- parallel rendering

_CTX: dict = {}


def _init_worker(plan: DropPlan, out: str, pool_worker: bool = True) -> None:
    _CTX.clear()
    _CTX["plan"] = plan
    _CTX["out"] = out
    _CTX["clips"] = {}
    if pool_worker:
        cv2.setNumThreads(1)  # the pool is the parallelism


def _render_chunk(task: tuple[int, list[int]]) -> tuple[int, list[dict]]:
    ci, ks = task
    plan: DropPlan = _CTX["plan"]
    clips = _CTX["clips"]
    if ci not in clips:
        clips[ci] = ClipRenderer(plan.cameras[ci], plan.body, plan.desc)
    cr = clips[ci]
    folder = Path(_CTX["out"]) / "clips" / cr.plan.profile
    rows = []
    for k in ks:
        img, row = cr.frame(int(k))
        data = cr.encode(int(k), img, row["damaged"])
        (folder / frame_name(k)).write_bytes(data)
        rows.append(row)
    return ci, rows


def _chunks(plan: DropPlan, size: int) -> list[tuple[int, list[int]]]:
    tasks = []
    for ci, cp in enumerate(plan.cameras):
        ks = [int(k) for k in cp.frames]
        for i in range(0, len(ks), size):
            tasks.append((ci, ks[i:i + size]))
    return tasks


def _toml_safe(d):
    if isinstance(d, dict):
        return {k: _toml_safe(v) for k, v in d.items() if v is not None}
    if isinstance(d, (list, tuple)):
        return [_toml_safe(v) for v in d]
    if isinstance(d, (np.floating, np.integer)):
        return d.item()
    return d


def camera_truth(cp: CameraPlan) -> dict:
    sc_true, sc_stated = sidecar_dict(cp.true), sidecar_dict(cp.stated)
    return _toml_safe({
        "profile": cp.profile, "kind": cp.kind, "fps_true": cp.fps,
        "t_start_s": cp.t_start_s, "frame0_stamp_s": cp.t_start_s + 0.25 / cp.fps,
        "light_sigma_px": cp.light_sigma_px,
        "release_segment": [int(cp.release_frames[0]), int(cp.release_frames[-1])],
        "data_segment": ([int(cp.data_frames[0]), int(cp.data_frames[-1])]
                         if len(cp.data_frames) else []),
        "rendered_frames": len(cp.frames),
        "pose_true": sc_true["pose"], "pose_stated": sc_stated["pose"],
        "defects": cp.film.sizes(),
    })


def render_drop(plan: DropPlan, out: str | Path, workers: int = 1, chunk: int = 24,
                progress: bool = True) -> dict[str, pd.DataFrame]:
    """Render the plan to `out` (see the module docstring). Returns the truth tables."""
    out = Path(out)
    desc = plan.desc
    for sub in ("clips", "truth"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    for cp in plan.cameras:
        folder = out / "clips" / cp.profile
        if folder.exists():
            for f in folder.glob("frame_*.png"):
                f.unlink()
        folder.mkdir(parents=True, exist_ok=True)
        write_sidecar(folder / "camera.toml", cp.stated)
    tasks = _chunks(plan, chunk)
    total = sum(len(t[1]) for t in tasks)
    rows: dict[int, list[dict]] = {i: [] for i in range(len(plan.cameras))}
    bar = Progress(total, "annulus-synth: rendering", unit="frame", enabled=progress)

    def report(n: int) -> None:
        bar.update(n)

    workers = max(1, min(workers, len(tasks), os.cpu_count() or 1))  # no idle processes
    if workers <= 1 or len(tasks) <= 1:
        _init_worker(plan, str(out), pool_worker=False)
        for t in tasks:
            ci, r = _render_chunk(t)
            rows[ci].extend(r)
            report(len(r))
    else:
        # not "fork": a fork inherits the parent's OpenCV/numba thread pools mid-state and can
        # deadlock; forkserver children start from a clean, single-threaded server
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(plan, str(out))) as pool:
            for ci, r in pool.imap_unordered(_render_chunk, tasks):
                rows[ci].extend(r)
                report(len(r))
    bar.close()
    # truth
    truth = out / "truth"
    write_text(truth / "description.toml", tomli_w.dumps(description_dict(desc)))
    tables = {}
    for ci, cp in enumerate(plan.cameras):
        df = pd.DataFrame(sorted(rows[ci], key=lambda r: r["frame"]), columns=TRUTH_COLUMNS)
        write_text(truth / f"{cp.profile}.csv",
                   df.to_csv(index=False, float_format="%.10g", lineterminator="\n"))
        write_text(truth / f"{cp.profile}.toml", tomli_w.dumps(camera_truth(cp)))
        tables[cp.profile] = df
    tr = plan.body.traj
    times = np.arange(0.0, plan.body.t_net_s, 0.01)
    write_text(truth / "trajectory.csv", observables(tr, times).to_csv(
        index=False, float_format="%.10g", lineterminator="\n"))
    # manifest
    top = [f"clips/{cp.profile}" for cp in plan.cameras if cp.kind == "top"]
    side = [f"clips/{cp.profile}" for cp in plan.cameras if cp.kind == "side"]
    m = Manifest(id=desc.id, model=desc.model, release_height_ft=WORLD.release_point_ft[2],
                 net_height_ft=WORLD.net_height_ft, nominal_roll_rps=desc.nominal_roll_rps,
                 density_slug_ft3=WORLD.density_slug_ft3, top=tuple(top), side=tuple(side))
    write_manifest(out / "manifest.toml", m)
    return tables


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))
