"""The sigmas every track states, held against the renderer's truth (issue 20).

Four rendered drops of different models and roll rates, all four top cameras, every film
defect drawn across its range by the seed: each camera's track as annulus-drop writes it
(its sigmas calibrated against the other cameras, `annulus.fuse.calibrate`) and the fused
track. For alpha_t, phase (alpha_t >= 3 deg) and position (the circle centre's image, the
c.g. in B) the RMS of error / sigma lies within 0.7-1.4 and 55-80 % of the samples fall
within 1 sigma, over the four drops (`_check` says why pooled), and each drop alone is
within 0.5-2. Only the footage goes to the analysis; the truth folder is read here."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from annulus.footage.sidecar import read_sidecar
from annulus.fuse.fuse import fuse_tracks
from annulus.pipeline.drop import track_clip
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.synth.truth import cg_truth, truth_on
from annulus.world.registry import model

ROOT = Path(__file__).resolve().parents[1]
TOP = ["mitchel10", "milliken10", "mitchel6", "milliken6"]
pytestmark = pytest.mark.slow

# (model, roll rps, seed, window): near and far ranges, slow and fast coning
DROPS = [("model3", 1.32, 41, (2.0, 6.4)), ("model1", 0.65, 42, (4.0, 8.4)),
         ("cone70", 1.32, 43, (2.0, 6.4)), ("model2", 2.66, 44, (4.0, 8.4))]


def _render(out, mid, p, seed, window):
    d = load_description(ROOT / "pipelines" / "drop16.toml")
    d = replace(d, model=model(mid), roll_rps=p, nominal_roll_rps=p, effect="none",
                effect_params=(), seed=seed).with_film(defects="random")
    render_drop(plan_drop(d, TOP, window), out, workers=2, progress=False)
    return d


@pytest.fixture(scope="module")
def drops(tmp_path_factory):
    """Per drop: (output folder, window, FusedDrop)."""
    out = []
    for mid, p, seed, window in DROPS:
        folder = tmp_path_factory.mktemp(mid)
        d = _render(folder, mid, p, seed, window)
        tracks = {}
        for cam in TOP:
            clip = folder / "clips" / cam
            tracks[cam] = track_clip(clip, read_sidecar(clip), d.model, workers=2,
                                     progress=False)[0]
        out.append((folder, window, fuse_tracks(tracks, d.model, 466.0, 0.00227)))
    return out


def _wrap(d):
    return (np.asarray(d, float) + 180.0) % 360.0 - 180.0


def _z(err, sig) -> np.ndarray:
    z = np.asarray(err, float) / np.asarray(sig, float)
    return z[np.isfinite(z)]


def _camera_z(folder, window, fd, cam) -> dict[str, np.ndarray]:
    m = fd.cameras[cam].table.merge(pd.read_csv(folder / "truth" / f"{cam}.csv"), on="frame",
                                    suffixes=("", "_true"))
    d = m[(m.status == "ok") & (m.t_s_true >= window[0])]
    big = d.alpha_t_deg_true >= 3.0
    cg = cg_truth(pd.read_csv(folder / "truth" / "trajectory.csv"), d.t_s_true.to_numpy())
    return {"alpha": _z(d.alpha_t_deg - d.alpha_t_deg_true, d.sigma_alpha_deg),
            "phase": _z(_wrap((d.phase_deg - d.phase_deg_true)[big].to_numpy()),
                        d.sigma_phase_deg[big]),
            "base_px": _z(np.concatenate([d.base_u_px - d.base_x_px, d.base_v_px - d.base_y_px]),
                          np.tile(d.sigma_base_px.to_numpy(), 2)),
            "cg": _z(np.concatenate([d.cg_x_ft - cg[:, 0], d.cg_y_ft - cg[:, 1]]),
                     np.tile(d.sigma_cg_lateral_ft.to_numpy(), 2))}


def _fused_z(folder, window, fd) -> dict[str, np.ndarray]:
    f = fd.table
    tr = truth_on(pd.read_csv(folder / "truth" / "trajectory.csv"), f.t_s.to_numpy())
    late = (f.t_s >= window[0]).to_numpy() & np.isfinite(f.alpha_t_deg.to_numpy())
    big = late & (tr.alpha_t_deg.to_numpy() >= 3.0)
    return {"alpha": _z((f.alpha_t_deg - tr.alpha_t_deg)[late], f.sigma_alpha_deg[late]),
            "phase": _z(_wrap(f.phase_deg.to_numpy() - tr.phase_deg.to_numpy())[big],
                        f.sigma_phase_deg.to_numpy()[big]),
            "cg": _z(np.concatenate([(f.cg_x_ft - tr.x_ft)[late], (f.cg_y_ft - tr.y_ft)[late]]),
                     np.tile(f.sigma_cg_lateral_ft.to_numpy()[late], 2))}


def _check(per_drop: list[dict[str, np.ndarray]]):
    """The issue's bounds on the four drops pooled; each drop alone within 0.5-2 in RMS z.
    The errors are correlated over up to a second, so one 4-s window holds few independent
    samples and its fraction within 1 sigma scatters by about 0.1: a single drop cannot
    decide the 55-80 % bound, four together can."""
    bad = {}
    for name in per_drop[0]:
        z = np.concatenate([d[name] for d in per_drop])
        rms, frac = float(np.sqrt(np.mean(z ** 2))), float(np.mean(np.abs(z) < 1))
        each = [float(np.sqrt(np.mean(d[name] ** 2))) for d in per_drop]
        if not (0.7 <= rms <= 1.4 and 0.55 <= frac <= 0.80
                and all(0.5 <= e <= 2.0 for e in each)):
            bad[name] = (round(rms, 2), round(frac, 2), [round(e, 2) for e in each])
    return bad


@pytest.mark.parametrize("cam", TOP)
def test_each_cameras_sigmas_cover_the_truth(drops, cam):
    bad = _check([_camera_z(f, w, fd, cam) for f, w, fd in drops])
    assert not bad, bad


def test_the_fused_sigmas_cover_the_truth(drops):
    bad = _check([_fused_z(f, w, fd) for f, w, fd in drops])
    assert not bad, bad
