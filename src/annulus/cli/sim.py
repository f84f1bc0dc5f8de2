"""annulus-sim: print a simulated drop as CSV, one row per 10 ms from release to the net."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from annulus.cli.common import guarded, make_parser
from annulus.errors import InputError, computing
from annulus.footage.safe_io import finite_or_error
from annulus.physics.effects import EFFECTS, apply_effect
from annulus.physics.observables import observables
from annulus.physics.sixdof import SimParams, simulate
from annulus.world.limits import COEFF_MAX, ROLL_RPS_MAX, bounded
from annulus.world.registry import model

COLUMNS = ["t_s", "z_ft", "speed_fps", "alpha_t_deg", "phase_deg", "p_rps"]


def parse_effect_params(items: list[str]) -> dict[str, float]:
    out = {}
    for it in items:
        key, sep, val = it.partition("=")
        if not sep or not key:
            raise InputError(f"expected KEY=VALUE, got {it!r}", field="--effect-param")
        try:
            out[key] = float(val)
        except ValueError:
            raise InputError(f"{key}: not a number: {val!r}", field="--effect-param") from None
    return out


def build_parser() -> argparse.ArgumentParser:
    p = make_parser("annulus-sim", __doc__,
                    "annulus-sim --model model3 --roll-rps 1.32 --cdyn -0.10 > drop.csv")
    p.add_argument("--model", required=True, help="model id from the models table")
    p.add_argument("--roll-rps", type=float, required=True, help="roll rate, rev/s")
    p.add_argument("--cdyn", type=float, required=True, help="dynamic stability coefficient")
    p.add_argument("--cmalpha", type=float, help="none: the model's")
    p.add_argument("--clalpha", type=float, help="none: the model's")
    p.add_argument("--alpha0-deg", type=float, default=4.0,
                   help="nose tilt from the vertical at release")
    p.add_argument("--phase0-deg", type=float, default=0.0, help="tilt's phase at release")
    p.add_argument("--effect", choices=sorted(EFFECTS), default="none",
                   help="an effect outside the baseline model")
    p.add_argument("--effect-param", action="append", default=[], metavar="KEY=VALUE",
                   help="a parameter of --effect (repeatable)")
    return p


@guarded("annulus-sim")
def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    for name in ("roll_rps", "cdyn", "cmalpha", "clalpha", "alpha0_deg", "phase0_deg"):
        v = getattr(a, name)
        if v is not None and not np.isfinite(v):
            raise InputError(f"must be finite, got {v}", field="--" + name.replace("_", "-"))
    if not 0.0 <= a.alpha0_deg < 90.0:
        raise InputError("must be in [0, 90)", field="--alpha0-deg")
    bounded(a.roll_rps, -ROLL_RPS_MAX, ROLL_RPS_MAX, "--roll-rps")
    for name in ("cdyn", "cmalpha", "clalpha"):
        if getattr(a, name) is not None:
            bounded(getattr(a, name), -COEFF_MAX, COEFF_MAX, "--" + name)
    bounded(a.phase0_deg, -1.0e4, 1.0e4, "--phase0-deg")
    if sys.stdout is None:  # started with stdout closed: the table would go nowhere
        raise InputError("stdout is closed: nowhere to write the table")
    sp = SimParams(model(a.model), a.roll_rps, a.cdyn, Cmalpha=a.cmalpha, CLalpha=a.clalpha,
                   alpha0_deg=a.alpha0_deg, phase0_deg=a.phase0_deg)
    if a.effect_param and a.effect == "none":
        raise InputError("--effect-param given without --effect")
    try:
        with computing(f"the effect {a.effect!r}", "--effect-param"):
            sp = apply_effect(sp, a.effect, parse_effect_params(a.effect_param))
    except InputError as e:
        raise InputError(e.reason, field="--effect-param" if a.effect_param else "--effect") \
            from None
    with computing("the simulation", "options"):
        traj = simulate(sp)
        end = traj.t_net_s if np.isfinite(traj.t_net_s) else traj.t[-1]
        times = np.arange(0.0, end + 1e-9, 0.01)
        ob = observables(traj, times)
    finite_or_error(ob[COLUMNS].to_numpy(float), "the simulated drop", field="options")
    text = ob[COLUMNS].to_csv(index=False, float_format="%.6g", lineterminator="\n")
    sys.stdout.write(text)
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
