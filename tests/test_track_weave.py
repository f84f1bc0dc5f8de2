"""Gate weave registration from the previous frame's weave (warm start) against the full
phase-correlation search, on a drawn floor moved by a known weave.

Truth is the weave applied (`cv2.getRotationMatrix2D` about the principal point plus a
shift, as the renderer's film applies it); each frame has its own grain and flicker gain.
"""

from __future__ import annotations

import cv2
import numpy as np

from annulus.track.top import artificial as art
from annulus.track.weave import reference, register

PP = (524.0, 376.0)


def _weaved(floor: np.ndarray, dx: float, dy: float, deg: float, gain: float, seed: int):
    M = cv2.getRotationMatrix2D(PP, deg, 1.0)
    M[:, 2] += (dx, dy)
    img = cv2.warpAffine(floor, M, floor.shape[::-1], flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REFLECT)
    noise = np.random.default_rng(seed).normal(0.0, 3.0, img.shape)
    return np.clip(gain * img + noise, 0, 255).astype(np.float32)


def test_warm_start_matches_truth_and_search():
    floor = (art.floor_texture(seed=3) * art.EXPOSURE_DN).astype(np.float32)
    ref = reference(_weaved(floor, 0.0, 0.0, 0.0, 1.0, 0), (24, 1024), PP)
    t = np.linspace(0.0, 1.0, 40)
    truth = np.column_stack([1.2 * np.sin(5 * t), -0.9 * np.cos(4 * t) + 0.9,
                             0.08 * np.sin(3 * t)])
    guess, warm, full = None, [], []
    for k, (dx, dy, deg) in enumerate(truth):
        img = _weaved(floor, dx, dy, deg, 1.0 + 0.03 * np.sin(k), k + 1)
        w = register(img, ref, [], guess)
        warm.append(w)
        full.append(register(img, ref, []))
        guess = w
    warm, full = np.array(warm), np.array(full)
    # the turn's sign: register's turn is the picture's clockwise one (+x toward +y)
    want = truth * (1.0, 1.0, -1.0)
    err_w, err_f = warm - want, full - want
    rms_w = np.sqrt(np.mean(err_w[:, :2] ** 2))
    assert rms_w < 0.035                                       # px
    assert np.abs(err_w[:, :2]).max() < 0.1
    assert np.sqrt(np.mean(err_w[:, 2] ** 2)) < 0.008          # deg
    # (the full search it replaces: about 0.1 px here)
    assert rms_w < 0.5 * np.sqrt(np.mean(err_f[:, :2] ** 2))


def test_warm_start_far_off_falls_back_to_the_search():
    floor = (art.floor_texture(seed=4) * art.EXPOSURE_DN).astype(np.float32)
    ref = reference(_weaved(floor, 0.0, 0.0, 0.0, 1.0, 0), (24, 1024), PP)
    img = _weaved(floor, 1.4, -1.1, 0.0, 1.0, 9)
    full = register(img, ref, [])
    for guess in ((0.0, 0.5, 0.05), (-1.5, 1.5, 0.1)):   # stale guesses 2 and 4 px off
        w = register(img, ref, [], guess=guess)
        assert np.allclose(w, full, atol=1e-9)   # searched, as without a guess
