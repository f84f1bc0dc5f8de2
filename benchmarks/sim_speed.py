"""Time one simulated drop (release to net) on one core, after compilation.

    python benchmarks/sim_speed.py
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from annulus.physics.sixdof import SimParams, simulate
from annulus.world import model


def main() -> None:
    sp = SimParams(model("model3"), 1.32, -0.10)
    t0 = time.perf_counter()
    simulate(sp)
    first = time.perf_counter() - t0
    n = 50
    t0 = time.perf_counter()
    for _ in range(n):
        tr = simulate(sp)
    per = (time.perf_counter() - t0) / n
    print(f"first call (compile or cache load): {first * 1e3:.0f} ms")
    print(f"one drop, {len(tr.t)} steps of {sp.dt_s * 1e3:.0f} ms: {per * 1e3:.1f} ms "
          f"(target <= 50 ms: ratio {per / 0.050:.2f})")


if __name__ == "__main__":
    main()
