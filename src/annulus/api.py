"""The Python API: what the commands do, returning tables and results instead of files.

    import annulus
    table = annulus.track("out/demo/clips/mitchel10", camera="mitchel10")   # DataFrame
    r = annulus.analyse("out/demo/manifest.toml")   # r.verdict, r.fit, r.diagnosis, ...
    sim = annulus.simulate("model3", roll_rps=1.32, cdyn=-0.10)             # DataFrame

`import annulus` imports none of this until one of the three is first used.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd


def track(clip: str | Path, camera: str | None = None, *, model: str | None = None,
          workers: int = 1, progress: bool = False) -> pd.DataFrame:
    """One camera's clip measured frame by frame (what annulus-track writes as CSV).

    Parameters
    ----------
    clip : path
        A clip folder (frame_NNNNNN.png/.tif beside camera.toml) or a video file.
    camera : str, optional
        The camera profile, checked against the clip's camera.toml (default: the sidecar's).
    model : str, optional
        The model id (default: from a drop manifest up to three folders above naming the
        clip).
    workers : int
        Reader processes.

    Returns
    -------
    DataFrame
        A row per frame; docs/outputs.md lists the columns (tracks/*.csv).
    """
    from annulus.errors import InputError
    from annulus.footage.manifest import model_for_clip
    from annulus.footage.sidecar import camera_for_clip
    from annulus.pipeline.drop import track_clip

    clip = Path(clip)
    if not clip.exists():
        raise InputError("clip not found", clip)
    spec = camera_for_clip(clip if clip.is_dir() else clip.parent, camera)
    res, _ = track_clip(clip, spec, model_for_clip(clip, model), workers=workers,
                        progress=progress)
    return res.table


@dataclass(frozen=True)
class Analysis:
    """One analysed drop (`analyse`).

    Attributes
    ----------
    id : str
        The drop id.
    tracks : dict of str to DataFrame
        Each camera's track (tracks/<profile>.csv).
    fused : DataFrame
        The fused track (fused.csv).
    fit : annulus.match.FitResult
        The baseline 6-DOF fit (fit.json).
    diagnosis : annulus.diagnose.select.Diagnosis
        The discrepancy diagnosis (diagnosis.json).
    verdict : annulus.report.verdict.Verdict
        The answer: `print(r.verdict.text())`.
    report_path : Path
        report.md; the other files are beside it.
    result : annulus.pipeline.DropResult
        Everything each stage made, and the paths written.
    """

    id: str
    tracks: dict[str, pd.DataFrame]
    fused: pd.DataFrame
    fit: Any
    diagnosis: Any
    verdict: Any
    report_path: Path
    folder: Path = field(repr=False)
    result: Any = field(default=None, repr=False)


def analyse(manifest: str | Path, out: str | Path | None = None, *, workers: int = 2,
            cache: bool = True, rerun: bool = False) -> Analysis:
    """A drop from footage to results, as annulus-drop MANIFEST --out OUT.

    Parameters
    ----------
    manifest : path
        The drop's manifest.toml.
    out : path, optional
        The folder for the files (report.md, fit.json, ...; its .cache keeps finished stages
        for the next call). None: a new temporary folder (`tempfile.mkdtemp`, prefix
        ``annulus-``), left in place so that `report_path` stays readable and not cached
        across calls; delete it when done (`shutil.rmtree(r.folder)`).
    workers : int
        Worker processes.
    cache : bool
        Reuse and store finished stages in OUT/.cache (only with `out`).
    rerun : bool
        Also write the recording, drop.rrd.
    """
    from annulus.errors import InputError
    from annulus.pipeline import run_drop

    manifest = Path(manifest)
    if not manifest.is_file():
        raise InputError("manifest not found", manifest)
    if out is None:
        folder, cache_dir = Path(tempfile.mkdtemp(prefix="annulus-")), None
    else:
        folder = Path(out)
        cache_dir = folder / ".cache" if cache else None
    r = run_drop(manifest, folder, workers=workers, cache_dir=cache_dir, rerun=rerun)
    return Analysis(r.id, r.tracks, r.fused.table, r.fit, r.diagnosis, r.verdict,
                    folder / "report.md", folder, r)


def simulate(model: str, roll_rps: float, cdyn: float, *, cmalpha: float | None = None,
             clalpha: float | None = None, alpha0_deg: float = 4.0, phase0_deg: float = 0.0,
             effect: str = "none", effect_params: dict[str, float] | None = None,
             step_s: float = 0.01) -> pd.DataFrame:
    """One simulated drop from release to the net, a row per `step_s` (as annulus-sim):
    t_s, z_ft, speed_fps, alpha_t_deg, phase_deg, p_rps (and the other observables)."""
    import numpy as np

    from annulus.physics.effects import apply_effect
    from annulus.physics.observables import observables
    from annulus.physics.sixdof import SimParams
    from annulus.physics.sixdof import simulate as run
    from annulus.world.registry import model as lookup

    sp = SimParams(lookup(model), roll_rps, cdyn, Cmalpha=cmalpha, CLalpha=clalpha,
                   alpha0_deg=alpha0_deg, phase0_deg=phase0_deg)
    sp = apply_effect(sp, effect, dict(effect_params or {}))
    traj = run(sp)
    end = traj.t_net_s if np.isfinite(traj.t_net_s) else traj.t[-1]
    return observables(traj, np.arange(0.0, end + 1e-9, step_s))
