"""Gate weave registration from the previous frame's weave (warm start) against the full
phase-correlation search, on a drawn floor moved by a known weave; the same registration on
a faint wall, and the measured weave carrying a point back.

Truth is the weave applied (`cv2.getRotationMatrix2D` about the principal point plus a
shift, as the renderer's film applies it); each frame has its own grain and flicker gain.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from annulus.track.top import artificial as art
from annulus.track.weave import reference, register, unweave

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


def _faint_wall(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.normal(0.0, 1.0, (752, 1024)).astype(np.float32), (0, 0), 3.0)
    return (200.0 * (1.0 + 0.008 * tex / tex.std())).astype(np.float32)


@pytest.mark.parametrize("texture", ["patches", "wall"])
def test_one_register_and_unweave_carry_a_point_back_on_either_texture(texture):
    """The top cameras' floor and the side cameras' wall (under 1 % contrast, a brightness
    ramp across it), the model's dark box left out, through the same `register`: the
    shift within 0.25 px and the turn within 0.01 deg of the applied weave (the patches'
    phase correlation is the rougher), and `unweave` with the measured weave carries a point
    near the picture's corner back to where the reference has it within 0.35 px (a turn read
    with the wrong sign would leave 1.5 px)."""
    bg = (art.floor_texture(seed=5) * art.EXPOSURE_DN).astype(np.float32) \
        if texture == "patches" else _faint_wall(7)
    ref = reference(_weaved(bg, 0.0, 0.0, 0.0, 1.0, 0), (24, 1024), PP, texture=texture)
    xx = np.arange(bg.shape[1])[None, :]
    for k, (dx, dy, deg) in enumerate([(0.8, -0.5, 0.09), (-1.3, 1.1, -0.1)]):
        img = _weaved(bg, dx, dy, deg, 1.0, k + 1) * (1.0 + 0.02 * (xx - PP[0]) / 1024)
        box = (400 + 80 * k, 560 + 80 * k, 300, 460)
        img[box[2]:box[3], box[0]:box[1]] = 40.0
        got = register(img.astype(np.float32), ref, box)
        assert abs(got[0] - dx) < 0.25 and abs(got[1] - dy) < 0.25
        assert abs(got[2] + deg) < 0.01   # (the picture's clockwise turn, as above)
        M = cv2.getRotationMatrix2D(PP, deg, 1.0)
        M[:, 2] += (dx, dy)
        p = np.array([980.0, 60.0])
        q = M @ np.append(p, 1.0)
        assert np.hypot(*(np.array(unweave(q[0], q[1], got, PP)) - p)) < 0.35


def test_an_unknown_texture_is_refused():
    with pytest.raises(ValueError, match="texture"):
        reference(np.zeros((8, 8), np.float32), (0, 8), (4.0, 4.0), texture="brick")


def test_the_wall_from_the_frame_before_is_as_good_as_a_cold_start_in_fewer_steps(monkeypatch):
    """A smooth weave over 30 frames of the faint wall (a dark model box moving across):
    started from the frame before's weave, the registration is as close to the truth as the
    cold start's (about 0.05 px RMS: the wall's faint texture, not the start, sets it; the
    two differ by under 0.1 px, the robust weights having started elsewhere), in fewer
    Gauss-Newton steps."""
    from annulus.track.weave import wall

    bg = _faint_wall(11)
    ref = reference(_weaved(bg, 0.0, 0.0, 0.0, 1.0, 0), (24, 1024), PP, texture="wall")
    steps = [0]
    solve = wall._solve

    def counted(*a):
        steps[0] += 1
        return solve(*a)
    monkeypatch.setattr(wall, "_solve", counted)
    t = np.linspace(0.0, 0.3, 30)   # the weave drifts 0.05 px a frame
    guess, err, n = None, {"cold": [], "warm": []}, {"cold": 0, "warm": 0}
    for k, (dx, dy, deg) in enumerate(zip(1.2 * np.sin(5 * t), 0.8 * np.cos(4 * t),
                                          0.08 * np.sin(3 * t))):
        img = _weaved(bg, dx, dy, deg, 1.0, k + 1)
        box = (100 + 25 * k, 260 + 25 * k, 250, 450)
        img[box[2]:box[3], box[0]:box[1]] = 40.0
        for start, g in (("cold", None), ("warm", guess)):
            steps[0] = 0
            got = register(img, ref, box, g)
            n[start] += steps[0]
            err[start].append(np.array(got) - (dx, dy, -deg))
        guess = tuple(err["warm"][-1] + (dx, dy, -deg))
    rms = {k: np.sqrt(np.mean(np.array(v) ** 2, axis=0)) for k, v in err.items()}
    assert np.all(rms["warm"][:2] < 0.08) and rms["warm"][2] < 0.01, rms
    assert np.all(rms["warm"][:2] < 1.3 * rms["cold"][:2]), rms
    assert np.abs(np.array(err["warm"]) - np.array(err["cold"]))[:, :2].max() < 0.1
    assert n["warm"] < 0.85 * n["cold"], n


def test_the_wall_solve_is_the_least_squares_of_the_pixels_it_uses():
    """The reference's normal matrix less the pixels left out solves the same least squares
    as gathering the pixels used (to rounding)."""
    from annulus.geometry.lstsq import normal_lstsq
    from annulus.track.weave import wall

    ref = reference(_faint_wall(5), (24, 1024), PP, texture="wall")
    rng = np.random.default_rng(2)
    use = ref.valid & (rng.uniform(size=ref.valid.shape) > 0.03)
    use[60:110, 90:140] = False   # the model's box
    r = rng.normal(0.0, 0.01, use.shape)
    got = wall._solve(ref.basis, ref.normal, ref.valid, use, r)
    want = normal_lstsq(ref.basis[:, use].T, r[use])
    assert np.allclose(got, want, rtol=1e-8, atol=1e-12)
