"""The sigmas every track states, held against the renderer's truth (issue 20).

Four rendered drops of different models and roll rates, all four top cameras, every film
defect drawn across its range by the seed: each camera's track as annulus-drop writes it
(its sigmas calibrated against the other cameras, `annulus.fuse.calibrate`) and the fused
track. For alpha_t, phase (alpha_t >= 3 deg) and position (the circle centre's image, the
c.g. in B) the RMS of error / sigma lies within 0.7-1.4 and 55-80 % of the samples fall
within 1 sigma. Only the footage goes to the analysis; the truth folder is read here."""

from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest

from annulus.footage.sidecar import read_sidecar
from annulus.fuse.accuracy import fused_honesty
from annulus.fuse.fuse import fuse_tracks
from annulus.synth.description import load_description
from annulus.synth.drop import plan_drop, render_drop
from annulus.track.accuracy import sigma_honesty
from annulus.track.run import track_clip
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


@pytest.fixture(scope="module", params=DROPS, ids=[f"{m}-{p}" for m, p, _, _ in DROPS])
def drop(request, tmp_path_factory):
    mid, p, seed, window = request.param
    out = tmp_path_factory.mktemp(mid)
    d = _render(out, mid, p, seed, window)
    tracks = {}
    for cam in TOP:
        clip = out / "clips" / cam
        tracks[cam] = track_clip(clip, read_sidecar(clip), d.model, workers=2,
                                 progress=False)[0]
    fd = fuse_tracks(tracks, d.model, 466.0, 0.00227)
    return out, window, fd


def _honest(stats, names):
    bad = {}
    for name in names:
        z, frac = stats[f"{name}_z_rms"], stats[f"{name}_in_1sigma"]
        if not (0.7 <= z <= 1.4 and 0.55 <= frac <= 0.80):
            bad[name] = (round(z, 2), round(frac, 2))
    return bad


@pytest.mark.parametrize("cam", TOP)
def test_each_cameras_sigmas_cover_the_truth(drop, cam):
    out, window, fd = drop
    traj = pd.read_csv(out / "truth" / "trajectory.csv")
    stats = sigma_honesty(fd.cameras[cam].table, pd.read_csv(out / "truth" / f"{cam}.csv"),
                          traj, t_min=window[0])
    assert not _honest(stats, ("alpha", "phase", "base_px", "cg")), stats


def test_the_fused_sigmas_cover_the_truth(drop):
    out, window, fd = drop
    stats = fused_honesty(fd, out / "truth", t_min=window[0])
    assert not _honest(stats, ("alpha", "phase", "cg")), stats
