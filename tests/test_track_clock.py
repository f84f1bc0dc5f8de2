"""Clocks from the marks: true frame rate to 0.02% and release to 2 ms, across WORLD.md's
ranges of rate (within 3% of nominal) and camera start (5-10 s before release)."""

import numpy as np
import pytest

from annulus.track.clock import _overlap, fit_clock, release_from_lamp


def _clip(rng, nominal, binary=False, flicker=0.03, noise=2.0, data=(1.0, 8.5), f=None):
    f = nominal * (1 + rng.uniform(-0.03, 0.03)) if f is None else f
    tau = -rng.uniform(5, 10) + 0.25 / f
    k = np.arange(int(20 * f))
    s = tau + k / f
    keep = ((s > -0.5) & (s < 0.5)) | ((s > data[0]) & (s < data[1]))
    k, s = k[keep], s[keep]
    e = 0.5 / f
    ov = _overlap(s, e, 0.1, 0.010)
    lit = (ov > 0).astype(float) if binary else ov / e
    gain = 1 + rng.uniform(-flicker, flicker, len(s))
    box = gain * (15 + 220 * lit) + rng.normal(0, noise, len(s))
    frac = np.clip(-(s - e / 2) / e, 0, 1)
    rel = gain * (40 + 150 * frac) + rng.normal(0, noise, len(s))
    return k, box, rel, f, tau


@pytest.mark.parametrize("nominal", [100.0, 400.0])
@pytest.mark.parametrize("binary", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_rate_and_release(nominal, binary, seed):
    rng = np.random.default_rng(seed + 10 * int(binary))
    k, box, rel, f, tau = _clip(rng, nominal, binary)
    c = fit_clock(k, box, rel, nominal)
    assert c is not None
    assert abs(c.fps / f - 1) < 2e-4
    # release instant on this clock: frame 0's stamp is tau
    assert abs(c.tau_s - tau) < 2e-3
    assert abs(c.release_lamp_t_s) < 2.6e-3 + 0.5 / f  # the lamp alone: within its frame


def test_release_lamp_fraction_gives_subframe_release():
    f = 100.0
    k = np.arange(100)
    tau = -0.4213
    s = tau + k / f
    e = 0.5 / f
    frac = np.clip(-(s - e / 2) / e, 0, 1)
    assert np.any((frac > 0) & (frac < 1))
    kr = release_from_lamp(k, 20 + 200 * frac)
    assert tau + kr / f == pytest.approx(0.0, abs=2e-4)


def test_no_pulses_is_no_clock():
    k = np.arange(300)
    assert fit_clock(k, np.full(300, 10.0), np.full(300, 10.0), 100.0) is None


@pytest.mark.parametrize("nominal", [100.0, 400.0])
def test_damaged_frames_inside_a_pulse_and_the_release_segment(nominal):
    # The caller leaves damaged frames out: a hole in the numbers inside a lit pulse must not
    # make two pulses of it (the rate came out halved), nor one in the release segment end
    # that segment before the lamp goes dark (the release lamp was lost).
    rng = np.random.default_rng(7)
    k, box, rel, f, tau = _clip(rng, nominal)
    s = tau + k / f
    lit = np.flatnonzero(_overlap(s, 0.5 / f, 0.1, 0.010) > 0)
    first = lit[(s[lit] > -0.45) & (s[lit] < -0.3)]
    hole = first[len(first) // 2]  # in the middle of a pulse, before release
    keep = np.ones(len(k), bool)
    keep[hole] = False
    c = fit_clock(k[keep], box[keep], rel[keep], nominal)
    assert abs(c.fps / f - 1) < 2e-4
    assert abs(c.tau_s - tau) < 2e-3
    assert np.isfinite(c.release_lamp_t_s) and abs(c.release_lamp_t_s) < 2.6e-3 + 0.5 / f


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("f", [100.75, 101.3, 98.9, None])
def test_short_data_segment_after_a_long_gap(seed, f):
    """Only the last 0.6 s before the net scanned after the release segment: the pulse
    count across the 7-s gap must come out right (one off is a 100-ms error). These graded
    boxes are counted right from the centres' spacing too; the rendered clip where it was
    not is tests/test_track_clip.py's far-range case. (A box drawn lit-or-dark cannot settle
    it: both counts then fit a segment this short.)"""
    rng = np.random.default_rng(100 + seed)
    k, box, rel, f, tau = _clip(rng, 100.0, data=(7.8, 8.4), f=f)
    c = fit_clock(k, box, rel, 100.0)
    assert c is not None
    assert abs(c.fps / f - 1) < 2e-4
    assert abs(c.tau_s - tau) < 2e-3
