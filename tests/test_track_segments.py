"""A video scan's segments from the timing lamp's phase, and the pulse number from the fall
(`annulus.track.segments`), on timing-box levels made from the clock model with grain."""

import numpy as np
import pytest

from annulus.fuse.trajectory import distance
from annulus.track.clock import _overlap
from annulus.track.segments import find_breaks, height_offsets, pulses_from_fall
from annulus.world.registry import WORLD, model


def _levels(stamps, fps, rng, grain=1.0):
    ov = _overlap(stamps, 0.5 / fps, 0.1, 0.010)
    return 10 + 228 * np.minimum(1, ov / 0.004) + rng.normal(0, grain, len(stamps))


# each case fits some 40 local clocks: 7-11 s on a loaded machine, so one is in the fast tier
@pytest.mark.parametrize("fps,gap", [pytest.param(97.5, 342, marks=pytest.mark.slow),
                                     (102.1, 131),
                                     pytest.param(100.4, 57, marks=pytest.mark.slow)])
def test_a_scan_gap_is_found_from_the_pulse_phase(fps, gap):
    rng = np.random.default_rng(gap)
    film = np.concatenate([np.arange(100), 100 + gap + np.arange(120)])
    box = _levels(-0.5 + film / fps, fps, rng)
    br = find_breaks(np.arange(len(film)), box, 100.0)
    assert len(br) == 1
    first, jump = br[0]
    assert 100 <= first <= 100 + round(0.1 * fps)   # in the dark frames before a pulse
    true = (gap / fps) % 0.1
    assert abs((jump - true + 0.05) % 0.1 - 0.05) * fps < 0.1  # frames


def test_no_gap_in_one_continuous_segment():
    rng = np.random.default_rng(1)
    k = np.arange(220)
    assert find_breaks(k, _levels(3.9 + k / 98.7, 98.7, rng), 100.0) == []


def test_pulse_number_from_the_fall():
    m = model("model3")
    vt = m.terminal_speed_fps()
    t = np.arange(4.0, 4.6, 0.01)
    z = WORLD.release_point_ft[2] - distance(t, vt, 0.0)
    assert np.allclose(height_offsets(t, z, m), 0.0, atol=1e-9)
    rng = np.random.default_rng(2)
    zn = z + rng.normal(0, 0.5, len(z))       # a top camera's scatter at 260 ft
    n, left = pulses_from_fall(t - 3.0, zn, m, 0.1)   # a clock 30 periods early
    assert n == 30 and abs(left) < 0.01
    assert pulses_from_fall(t[:5], z[:5], m, 0.1) is None
