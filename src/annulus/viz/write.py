"""The recordings the commands write (`annulus.viz.recording` lists the entities).

- `write_drop_recording`: annulus-drop's drop.rrd from the drop's result
  (`annulus.pipeline.DropResult`): each camera's frames with overlays (one per
  `recording.FRAME_EVERY_S` of film time), alpha_t, phase and roll per camera and fused,
  the baseline fit's simulation beside the extended model's, and the 3-D replay of the
  drop in the building; named by the drop id, with the verdict as its properties.
- `write_clip_recording`: annulus-track's, every frame of one clip with its overlays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from annulus.viz import recording as rec_mod


def write_drop_recording(path: Path, r, executor=None, extended: pd.DataFrame | None = None,
                         extended_label: str = "") -> Path:
    """drop.rrd at `path`. `extended`: the extended model's observables (every 10 ms), when
    the diagnosis names a cause with a fit of its own. With `executor` the clips' frames are
    read on it."""
    from annulus.physics.observables import observables
    from annulus.physics.sixdof import simulate

    fd, fit, model, verdict = r.fused, r.fit, r.model, r.verdict
    clips = {p: folder for p, folder in r.clips.items() if p in fd.cameras}
    frames = {p: (executor.submit(rec_mod.clip_frames, folder, fd.cameras[p].table).result
                  if executor is not None else None) for p, folder in clips.items()}
    rec = rec_mod.new_recording("annulus-drop")
    rec_mod.save(rec, path, rec_mod.drop_blueprint(list(fd.cameras)))
    rec_mod.log_verdict(rec, r.id, verdict)
    for profile, frames_of in frames.items():
        rec_mod.log_clip_frames(rec, profile, clips[profile], fd.cameras[profile].table,
                                frames=frames_of() if frames_of else None)
    for profile, ct in fd.cameras.items():
        rec_mod.log_track_series(rec, ct.table, profile)
    rec_mod.log_track_series(rec, fd.table, "fused")
    rejected = verdict is not None and verdict.baseline_failed
    traj = simulate(fit.sim_params(model))
    rec_mod.log_sim(rec, observables(traj, np.arange(0.0, traj.t_net_s, 0.01)), "baseline",
                    "baseline 6-DOF fit" + (" (rejected)" if rejected else ""))
    if extended is not None:
        rec_mod.log_sim(rec, extended, "extended", extended_label)
    rec_mod.log_replay(rec, model, fd.table, traj, {p: ct.spec for p, ct in fd.cameras.items()})
    rec.flush()
    rec.disconnect()
    return Path(path)


def write_clip_recording(path: str | Path, ct, jpegs: list[bytes]) -> Path:
    """One clip's recording: each frame (its JPEG) with the overlays of its row of the
    track `ct.table` where measured, and the track's series."""
    profile = ct.spec.profile
    rec = rec_mod.new_recording("annulus-track")
    rec_mod.save(rec, path, rec_mod.track_blueprint([profile]))
    for row, jp in zip(ct.table.to_dict("records"), jpegs):
        rec_mod.log_frame(rec, profile, row["t_s"], jp,
                          row if row["status"] in ("ok", "partial") else None)
    rec_mod.log_track_series(rec, ct.table, profile)
    rec.flush()
    rec.disconnect()  # the file closed, its footer written
    return Path(path)
