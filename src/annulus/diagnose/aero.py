"""The aerodynamics the diagnosis's baseline stands on: the coefficients the data support.

A body may depart from the models table by up to 6% in C_D and 30% in C_Lα (WORLD.md). The
complex yaw alone hardly tells C_Lα from C_dyn, so a baseline with C_Lα near the table's
would meet an off-table body with a misfit that some extension then explains: a false cause.
The c.g.'s swerve and the fall measure them: the match fit (`match.fit.fit_drop`, the fit of
fit.json) is run once on the same drop and its posterior for C_D and C_Lα (mean, sigma)
becomes the diagnosis's: C_D is held at its mean, C_Lα enters every fit under a Gaussian of
that mean and sigma. Where the match fit is misled (`measured_aero`) or the drop has no
path, C_D comes from the fall and C_Lα from the table (`xifit`'s prior).
"""

from __future__ import annotations

import math
from dataclasses import replace

from annulus.diagnose.inputs import DiagnosisInput

MEASURED = ("CD", "CLalpha")
# WORLD.md: a body departs from the table by at most these fractions
RANGE = {"CD": 0.06, "CLalpha": 0.30}
MARGIN_SIGMA = 2.0
# the match fit's reduced chi-square up to which the paper's model describes the drop: a clean
# rendered cone70 drop leaves 1.84 (film's small systematic errors, the match fit's own
# warning is at 1.5); WORLD.md's effects leave hundreds to thousands
S2_AERO = 4.0


def measured_aero(inp: DiagnosisInput) -> tuple[dict[str, tuple[float, float]], str]:
    """{name: (mean, sigma)} for C_D and C_Lα, and a note on where they came from.

    From the match fit of the drop where the paper's model describes it (s² within `S2_AERO`)
    and both lie within WORLD.md's range of bodies (`RANGE`, give or take
    `MARGIN_SIGMA` sigma). Otherwise the drop hides something that misleads the match fit
    (an air current bends the path, a light off the axis the yaw): C_D then comes from the
    fall alone (with the table's prior), which none of WORLD.md's effects moves, and C_Lα
    from the table ({} without a fall either)."""
    from annulus.match.fit import fit_drop, table_priors

    d = inp.data
    fall = {}
    if d.cd_fall is not None:
        fall = {"CD": table_priors(d.model, d.cd_fall)["CD"]}
    if not d.has_path:
        return fall, ("C_D from the fall, " if fall else "C_D and ") + \
            "C_Lalpha from the table: the drop has no c.g. path"
    try:
        f = fit_drop(d)
    except (ValueError, FloatingPointError, ArithmeticError):
        return fall, "C_Lalpha from the table: the match fit failed"
    if not (f.converged and f.s2 <= S2_AERO):
        return fall, (f"C_Lalpha from the table{', C_D from the fall' if fall else ''}: the "
                      f"paper's model leaves s2 = {f.s2:.3g} in the match fit, whose "
                      "aerodynamics are then not the body's")
    out = {}
    for k in MEASURED:
        v, s = f.params[k]
        nominal = getattr(d.model, k)
        if not (math.isfinite(v) and math.isfinite(s) and s > 0) \
                or abs(v - nominal) > RANGE[k] * abs(nominal) + MARGIN_SIGMA * s:
            return fall, (f"C_Lalpha from the table{', C_D from the fall' if fall else ''}: "
                          f"the match fit puts {k} at {v:.3g} +- {s:.2g}, beyond any body's "
                          f"({nominal:.3g} +-{RANGE[k]:.0%})")
        out[k] = (float(v), float(s))
    return out, "C_D and C_Lalpha as the c.g.'s swerve and the fall measure them (match fit)"


def with_aero(inp: DiagnosisInput) -> tuple[DiagnosisInput, str]:
    """`inp` with its `aero` measured (unless it already has one), and where it came from."""
    if inp.aero:
        return inp, "C_D and C_Lalpha as given with the input"
    aero, note = measured_aero(inp)
    return replace(inp, aero=aero), note
