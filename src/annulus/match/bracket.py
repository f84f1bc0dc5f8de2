"""The paper's view: the fused α_t beside simulated curves for a bracket of C_dyn values.

Jaffe (1971, Figs. 5-7) plots the film readings of α_t against the time to impact with three
6-DOF curves (C_dyn = -0.05, -0.10, -0.15) and picks the closest. `bracket_curves` makes that
table for any bracket at a drop's conditions (model, roll rate, and the fit's C_mα, C_Lα), so a
plot can show the data, the bracket and the fit together.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from annulus.match.fit import FitResult
from annulus.match.forward import DropData, sim_params, solve_ics
from annulus.physics.observables import observables
from annulus.physics.sixdof import simulate
from annulus.world.registry import Model
from annulus.world.registry import model as lookup_model

PAPER_BRACKET = (-0.05, -0.10, -0.15)
COLUMNS = ("curve", "cdyn", "t_s", "t_to_impact_s", "alpha_t_deg", "sigma_alpha_deg")


def bracket_curves(fit: FitResult, data: DropData | None = None, model: Model | None = None,
                   cdyn_values: Sequence[float] = PAPER_BRACKET, include_fit: bool = True,
                   refit_ics: bool = True, step_s: float = 0.02) -> pd.DataFrame:
    """Simulated α_t curves for a bracket of C_dyn values, and the data, as one long table.

    Parameters
    ----------
    fit : FitResult
        The drop's fit: roll rate, C_mα, C_Lα and release conditions.
    data : DropData, optional
        The fitted data; adds its rows (curve "data") and, with `refit_ics`, lets each bracket
        curve start from the release conditions that match the data best at its own C_dyn
        (two runs each, by superposition), as a by-eye comparison implicitly does. Without
        data, every curve starts from the fit's release conditions.
    model : Model, optional
        Needed only without data when the fit's model is not in the models table.
    cdyn_values : sequence of float
        The bracket (default the paper's -0.05, -0.10, -0.15).
    include_fit : bool
        Add the best fit's curve ("fit").
    step_s : float
        Sampling of the curves, from release to the net.

    Returns
    -------
    DataFrame with columns `COLUMNS`: curve ("C_dyn=-0.10", "fit" or "data"), cdyn (NaN for
    the data), t_s, t_to_impact_s (the best fit's net time minus t_s, so all rows share one
    abscissa, the paper's "time to reach impact"), alpha_t_deg, sigma_alpha_deg (data only).
    """
    m = data.model if data is not None else (model or lookup_model(fit.model))
    best = fit.sim_params(m)
    t_net = simulate(best).t_net_s
    curves = [(f"C_dyn={c:+.3f}", float(c)) for c in cdyn_values]
    if include_fit:
        curves.append(("fit", float(fit.theta["Cdyn"])))
    frames = []
    for label, c in curves:
        th = dict(fit.theta, Cdyn=c)
        if refit_ics and data is not None and label != "fit":
            ics, _ = solve_ics(data, th, nutation="cone_x_deg" in fit.free)
            th.update(ics)
        sp = sim_params(m, fit.p_rps, th, 40.0, dt_s=1e-3)
        traj = simulate(sp)
        t = np.arange(0.0, traj.t_net_s, step_s)
        ob = observables(traj, t)
        frames.append(pd.DataFrame({"curve": label, "cdyn": c, "t_s": t,
                                    "t_to_impact_s": t_net - t,
                                    "alpha_t_deg": ob["alpha_t_deg"].to_numpy(),
                                    "sigma_alpha_deg": np.nan}))
    if data is not None:
        frames.append(pd.DataFrame({"curve": "data", "cdyn": np.nan, "t_s": data.t_s,
                                    "t_to_impact_s": t_net - data.t_s,
                                    "alpha_t_deg": np.abs(data.xi_deg),
                                    "sigma_alpha_deg": data.sigma_deg}))
    return pd.concat(frames, ignore_index=True)[list(COLUMNS)]
