"""Time one single-drop fit (target <= 5 s on one core) and the simulator's runs per second.

    python benchmarks/fit_speed.py [--repeat 5]

BLAS threads are limited to one before numpy loads, so the numbers are one core's.
"""

from __future__ import annotations

import argparse
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import time

import numpy as np

from annulus.match.campaign import fit_campaign
from annulus.match.fit import fit_drop
from annulus.match.forward import FIT_DT_S
from annulus.match.synthetic import synthetic_track
from annulus.physics.sixdof import SimParams, simulate
from annulus.world.registry import model


def _median_time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    m = model("model3")
    sp = SimParams(m, 1.32, -0.10, alpha0_deg=4.0, phase0_deg=30.0, cone_deg=0.5,
                   cone_az_deg=100.0)
    track = synthetic_track(sp, seed=1, noise_deg=0.07)
    fit_drop(track, "model3")  # warm-up: numba's compiled core loads from its cache
    for dt in (1e-3, FIT_DT_S):
        s = SimParams(m, 1.32, -0.10, alpha0_deg=4.0, dt_s=dt)
        t = _median_time(lambda s=s: simulate(s), 3 * args.repeat)
        print(f"simulate, dt {dt * 1e3:.0f} ms, release to net: {1 / t:7.1f} sims/s")
    t = _median_time(lambda: fit_drop(track, "model3"), args.repeat)
    print(f"single-drop fit (model3, 1.32 rps, {len(track)} frames):  {t:.2f} s")
    t = _median_time(lambda: fit_drop(track, "model3", profile=True), args.repeat)
    print(f"single-drop fit with its C_dyn profile:              {t:.2f} s")
    tracks = [synthetic_track(SimParams(m, p, -0.10, alpha0_deg=3.0 + k, phase0_deg=90.0 * k),
                              seed=k) for k, p in enumerate((1.32, 2.61, 1.30))]
    t = _median_time(lambda: fit_campaign(tracks, "model3"), max(1, args.repeat // 2))
    print(f"campaign fit, 3 drops:                               {t:.2f} s")


if __name__ == "__main__":
    main()
