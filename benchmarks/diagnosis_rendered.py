"""The diagnosis from rendered footage: the cases of tests/test_diagnose_rendered.py (two top
cameras, 2-5 s, random defects, model1 at 1.3 rps), each rendered if missing, tracked, fused
and diagnosed. Prints the named cause, the recovered size, the extended (or baseline) RMS over
the fused noise floor, and the same ratio with the first 0.3 s of data left out.

    python benchmarks/diagnosis_rendered.py [--work /tmp/annulus-diag-rendered]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from annulus.diagnose import diagnose
from annulus.diagnose.inputs import from_tables
from annulus.pipeline.drop import fuse_drop
from annulus.synth.description import description_from_dict
from annulus.synth.drop import plan_drop, render_drop

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_diagnose_rendered import CAMERAS, CASES, WINDOW


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", default="/tmp/annulus-diag-rendered")
    a = ap.parse_args()
    print(f"{'effect':<14}{'named':<14}{'size':>10}{'truth':>8}{'rms/floor':>11}"
          f"{'from +0.3 s':>12}")
    for effect, (params, key, size) in CASES.items():
        out = Path(a.work) / effect
        if not (out / "manifest.toml").is_file():
            d = {"drop": {"id": f"diag-{effect}", "model": "model1", "roll_rps": 1.3,
                          "seed": 5}, "coefficients": {"Cdyn": -0.10},
                 "release": {"alpha0_deg": 4.0}, "film": {"defects": "random", "bit_depth": 8}}
            if effect != "none":
                d["effect"] = {"name": effect, "params": params}
            render_drop(plan_drop(description_from_dict(d), CAMERAS, WINDOW), out, workers=2,
                        progress=False)
        fd = fuse_drop(out / "manifest.toml", workers=2, progress=False)
        tops = {p: ct.table for p, ct in fd.cameras.items() if ct.spec.kind == "top"}
        cams = {p: b["consensus"] for p, b in fd.bias.items()
                if isinstance(b, dict) and isinstance(b.get("consensus"), dict)}
        ratios = []
        for t0 in (-1.0, fd.table.t_s.min() + 0.3):
            dg = diagnose(from_tables(fd.table[fd.table.t_s >= t0], "model1", tops, cams))
            fit = dg.extended.fit if dg.extended is not None and dg.extended.fit else dg.baseline
            ratios.append(fit.rms_deg / dg.noise_floor_deg)
            if t0 < 0:
                first = dg
        got = first.extended.size.get(key) if key and first.extended else None
        print(f"{effect:<14}{first.named_cause:<14}"
              f"{(f'{got:.4g}' if got is not None else '-'):>10}{(size or '-')!s:>8}"
              f"{ratios[0]:>11.3f}{ratios[1]:>12.3f}")


if __name__ == "__main__":
    main()
