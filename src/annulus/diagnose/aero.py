"""The aerodynamics the diagnosis's fits stand on: the coefficients the data support.

A body may depart from the models table by up to 6% in C_D and 30% in C_Lα (WORLD.md). The
complex yaw alone hardly tells C_Lα from C_dyn, so a baseline with C_Lα held near the
table's would meet an off-table body with a misfit that some extension then explains: a
false cause. The fall measures C_D, which none of WORLD.md's effects moves: it is held at
the fall's (combined with the table's prior, `match.fit.table_priors`). C_Lα is measured by
every fit itself from the c.g.'s swerve (`xifit`), so that an extended model (an air current
bending the path) measures its own rather than inheriting one the baseline got wrong; a drop
without a path keeps the table's (`xifit.clalpha_prior`).
"""

from __future__ import annotations

from dataclasses import replace

from annulus.diagnose.inputs import DiagnosisInput


def measured_aero(inp: DiagnosisInput) -> tuple[dict[str, tuple[float, float]], str]:
    """{name: (mean, sigma)} of what the fits hold or stand on, and a note on where it came
    from: C_D from the fall ({} without one)."""
    from annulus.match.fit import table_priors

    d = inp.data
    aero = {} if d.cd_fall is None else {"CD": table_priors(d.model, d.cd_fall)["CD"]}
    cd = "C_D from the fall" if aero else "C_D from the table"
    if d.has_path:
        return aero, f"{cd}; C_Lalpha measured by every fit from the c.g.'s swerve"
    return aero, f"{cd}; C_Lalpha from the table: the drop has no c.g. path"


def with_aero(inp: DiagnosisInput) -> tuple[DiagnosisInput, str]:
    """`inp` with its `aero` measured (unless it already has one), and where it came from."""
    if inp.aero:
        return inp, "C_D and C_Lalpha as given with the input"
    aero, note = measured_aero(inp)
    return replace(inp, aero=aero), note
