"""The forward model of simulation matching: fit parameters -> simulated complex yaw.

The observable is the complex yaw ξ = α_t exp(i·phase) (deg), the paper's ξ of Eq. (1) seen
in the building frame: its two components are what the light-in-annulus measurement gives,
so residuals taken on them have no phase wrap and stay well behaved as α_t -> 0.

Internal parameters (`NAMES`) are Cartesian so that the least-squares problem has no
coordinate singularity at zero tilt or zero coning:

- ``Cdyn``, ``Cmalpha``, ``CLalpha``: aerodynamic coefficients, per rad; ``CD``;
- ``alpha0_x_deg``, ``alpha0_y_deg``: the release tilt, alpha0·(cos phase0, sin phase0);
- ``cone_x_deg``, ``cone_y_deg``: the release coning (the K1 initial condition of Eq. (1)),
  cone·(cos cone_az, sin cone_az).

The roll rate ``p_rps`` is held at its measured value, but its measurement error is carried
through the covariance (it sets P in Eq. (1), hence the precession rate that fixes C_mα).
The inertias and the air are held at the model's (measured on the bench) and the building's.

Two more observables, where the track has them:
- the c.g.'s lateral path (the swerve: the lift turns with the precession, so the path
  circles at the precession rate, about C_Lα alpha_t q S / (m omega²) across; it is what
  separates C_Lα from C_dyn). Residuals per axis of (path_obs - path_sim)/σ with the best
  straight line in time taken out (profiled): the release point's offset and any steady drift
  (an air current, the cameras' common pose) are not the lift's;
- the fall: C_D from the fitted terminal speed (`DropData.cd_fall`), a Gaussian on C_D.

The fit integrates with a 2-ms step (`FIT_DT_S`), twice the simulator's default: the complex
yaw differs from the 1-ms run by under 1e-6 deg, far below the measurement noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from annulus.errors import InputError
from annulus.physics.observables import attitude_angles
from annulus.physics.sixdof import SimParams, simulate
from annulus.world.registry import Model
from annulus.world.registry import model as lookup_model

COEFFS = ("Cdyn", "Cmalpha", "CLalpha", "CD")
ICS = ("alpha0_x_deg", "alpha0_y_deg", "cone_x_deg", "cone_y_deg")
NAMES = COEFFS + ICS
CARRIED = NAMES + ("p_rps",)   # parameters whose uncertainty the covariance carries
FIT_DT_S = 2.0e-3
BAD_RESIDUAL = 1e3
# Forward-difference steps for the Jacobian: small against the parameters' own scale, large
# against the integrator's rounding (the responses are smooth on this scale).
STEPS = {"Cdyn": 1e-3, "Cmalpha": 1e-4, "CLalpha": 2e-3, "CD": 2e-3, "alpha0_x_deg": 0.01,
         "alpha0_y_deg": 0.01, "cone_x_deg": 0.01, "cone_y_deg": 0.01, "p_rps": 1e-3}
REQUIRED = ("t_s", "alpha_t_deg", "phase_deg", "sigma_alpha_deg")


@dataclass(frozen=True)
class DropData:
    """One drop's complex-yaw history prepared for fitting.

    Attributes
    ----------
    model : Model
    p_rps : float
        Roll rate held fixed in the simulation (the measured one).
    t_s : ndarray
        Frame times after release.
    xi_deg : ndarray of complex
        Measured complex yaw α_t exp(i·phase), deg.
    sigma_deg : ndarray
        One-sigma error of each component of ξ, deg.
    speed_fps : ndarray or None
        Measured speed, if the track has it (used only for starting values).
    p_sigma_rps : float
        One-sigma error of `p_rps` (0: exact).
    cg_t_s, cg_xy_ft, cg_sigma_ft : ndarray or None
        The c.g.'s measured lateral path (x, y in B) and its 1-sigma per component.
    cd_fall : (float, float) or None
        C_D and its sigma from the fitted fall (`cd_from_fall`).
    path_corr_s : float
        Correlation time of the path's errors (fusion measures it between the cameras);
        its residuals are whitened as AR(1) over it. 0: white.
    path_weight : float
        Weight of the path's residuals against the complex yaw's (set by the fit, from the
        two channels' s² τ).
    """

    model: Model
    p_rps: float
    t_s: np.ndarray
    xi_deg: np.ndarray
    sigma_deg: np.ndarray
    speed_fps: np.ndarray | None = None
    p_sigma_rps: float = 0.0
    cg_t_s: np.ndarray | None = None
    cg_xy_ft: np.ndarray | None = None
    cg_sigma_ft: np.ndarray | None = None
    cd_fall: tuple[float, float] | None = None
    path_corr_s: float = 0.0
    path_weight: float = 1.0

    @property
    def n(self) -> int:
        return len(self.t_s)

    @property
    def has_path(self) -> bool:
        return self.cg_t_s is not None and len(self.cg_t_s) >= 20

    @classmethod
    def from_track(cls, track: pd.DataFrame, model: str | Model, p_rps: float | None = None,
                   p_sigma_rps: float | None = None,
                   cd_fall: tuple[float, float] | None = None, path: bool = True,
                   path_corr_s: float = 0.0) -> DropData:
        """Take a fused track table (columns t_s, alpha_t_deg, phase_deg, sigma_alpha_deg,
        optionally p_rps and speed_fps). Rows with a missing or non-positive sigma are dropped.

        `p_rps` defaults to the median of the track's p_rps column, with the median's standard
        error (1.25 s/√n) as its sigma; a given `p_rps` is exact unless `p_sigma_rps` says
        otherwise."""
        m = lookup_model(model) if isinstance(model, str) else model
        missing = [c for c in REQUIRED if c not in track.columns]
        if missing:
            raise InputError(f"track lacks column(s) {', '.join(missing)}", field="track")
        ok = np.isfinite(track[list(REQUIRED)].to_numpy(float)).all(axis=1)
        ok &= track["sigma_alpha_deg"].to_numpy(float) > 0
        tr = track.loc[ok].sort_values("t_s")
        if len(tr) < 20:
            raise InputError(f"track has {len(tr)} usable frames, need at least 20",
                             field="track")
        if p_rps is None:
            if "p_rps" not in tr.columns or not np.isfinite(tr["p_rps"]).any():
                raise InputError("no roll rate: give p_rps or a p_rps column", field="p_rps")
            pc = tr["p_rps"].to_numpy(float)
            pc = pc[np.isfinite(pc)]
            p_rps = float(np.median(pc))
            if p_sigma_rps is None:
                p_sigma_rps = 1.2533 * float(np.std(pc)) / np.sqrt(len(pc))
        a = np.radians(tr["alpha_t_deg"].to_numpy(float))
        f = np.radians(tr["phase_deg"].to_numpy(float))
        xi = np.degrees(a) * np.exp(1j * f)
        speed = tr["speed_fps"].to_numpy(float) if "speed_fps" in tr.columns else None
        cg = [None, None, None]
        cols = ["t_s", "cg_x_ft", "cg_y_ft", "sigma_cg_lateral_ft"]
        if path and all(c in track.columns for c in cols):
            pc = track[cols].to_numpy(float)
            pc = pc[np.all(np.isfinite(pc), axis=1) & (pc[:, 3] > 0)]
            pc = pc[np.argsort(pc[:, 0])]
            if len(pc) >= 20:
                cg = [pc[:, 0], pc[:, 1:3], pc[:, 3]]
        return cls(m, float(p_rps), tr["t_s"].to_numpy(float), xi,
                   tr["sigma_alpha_deg"].to_numpy(float), speed, float(p_sigma_rps or 0.0),
                   *cg, cd_fall, float(path_corr_s) if math.isfinite(path_corr_s) else 0.0)


def drop_data(fd, model: Model, density: float) -> DropData:
    """A fused drop's DropData (`annulus.fuse.FusedDrop`): its track with the c.g.'s path,
    and C_D from its fitted fall."""
    cd = None
    tr = fd.trajectory
    if tr is not None and np.all(np.isfinite(tr.cov)) and tr.cov[0, 0] > 0:
        cd = cd_from_fall(tr.vt_fps, math.sqrt(tr.cov[0, 0]), model, density)
    return DropData.from_track(fd.table, model, cd_fall=cd,
                               path_corr_s=getattr(fd, "cg_corr_s", 0.0))


def polar(x: float, y: float) -> tuple[float, float]:
    """(x, y) in deg -> (magnitude deg, azimuth deg in [0, 360))."""
    r = math.hypot(x, y)
    return r, (math.degrees(math.atan2(y, x)) % 360.0) if r > 0 else 0.0


def sim_params(m: Model, p_rps: float, theta: dict[str, float], t_end_s: float,
               dt_s: float = FIT_DT_S) -> SimParams:
    """The simulator's parameters for internal parameter values `theta` (all of NAMES; a
    ``p_rps`` entry overrides the argument)."""
    a0, f0 = polar(theta["alpha0_x_deg"], theta["alpha0_y_deg"])
    c, caz = polar(theta["cone_x_deg"], theta["cone_y_deg"])
    if c < 1e-7:  # below this the coning direction is numerically undefined; K1 is nil anyway
        c = 0.0
    return SimParams(m, theta.get("p_rps", p_rps), theta["Cdyn"], Cmalpha=theta["Cmalpha"],
                     CLalpha=theta["CLalpha"], CD=theta.get("CD"), alpha0_deg=a0,
                     phase0_deg=f0, cone_deg=c,
                     cone_az_deg=caz, t_max_s=t_end_s + 0.05, dt_s=dt_s)


def simulate_xi(sp: SimParams, t_s: np.ndarray) -> np.ndarray:
    """Simulated complex yaw (deg) at the given times, as the cameras measure it: the axis
    against the c.g.'s path over the ground (the same as WORLD.md's air-relative alpha_t in
    still air; in an air current the measured one carries the steady tilt between the two).
    Run to sp.t_max_s, not stopped at the net: a trial that reaches the net a frame early
    must not clip the last frames. A trial far outside the physical range (the body
    tumbling, the speed through zero) gives NaN, which `residuals` makes a step to reject."""
    try:
        traj = simulate(sp, stop_at_net=False)
    except (ZeroDivisionError, FloatingPointError, ValueError):
        return np.full(np.shape(t_s), np.nan + 0j)
    _, v, R, _ = traj.states_at(t_s)
    alpha, phase = attitude_angles(R, v)
    return np.degrees(alpha) * np.exp(1j * phase)


def predict(data: DropData, theta: dict[str, float]) -> np.ndarray:
    """Simulated ξ (deg) at the data's frame times for parameters `theta`."""
    return simulate_xi(sim_params(data.model, data.p_rps, theta, data.t_s[-1]), data.t_s)


def predict_obs(data: DropData, theta: dict[str, float]
                ) -> tuple[np.ndarray, np.ndarray | None]:
    """Simulated ξ (deg) at the data's frame times and, if the data has it, the c.g.'s
    lateral path (n, 2) ft at its times: one simulation."""
    if not data.has_path:
        return predict(data, theta), None
    t_end = max(data.t_s[-1], data.cg_t_s[-1])
    return simulate_obs(sim_params(data.model, data.p_rps, theta, t_end), data.t_s,
                        data.cg_t_s)


def simulate_obs(sp: SimParams, t_s: np.ndarray, cg_t_s: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """`simulate_xi` at `t_s` and the c.g.'s lateral position (m, 2) ft in B at `cg_t_s`,
    from one run (NaN where it failed)."""
    try:
        traj = simulate(sp, stop_at_net=False)
    except (ZeroDivisionError, FloatingPointError, ValueError):
        return np.full(len(t_s), np.nan + 0j), np.full((len(cg_t_s), 2), np.nan)
    _, v, R, _ = traj.states_at(t_s)
    alpha, phase = attitude_angles(R, v)
    r = traj.states_at(cg_t_s)[0]
    return np.degrees(alpha) * np.exp(1j * phase), r[:, :2]


def path_residuals(data: DropData, cg_sim: np.ndarray | None) -> np.ndarray:
    """Weighted residuals of the c.g.'s lateral path, x then y (length 2m): (obs - sim)/σ,
    whitened as AR(1) noise of correlation time `data.path_corr_s` (r_k - φ r_k-1, over
    (1 - φ²)^½), with the best straight line in time taken out of each axis in that metric
    (generalised least squares), times `data.path_weight`. Empty without a path. The errors
    of a fused path drift over tenths of a second; weighed as independent samples they would
    claim tens of times the information they hold."""
    if cg_sim is None or not data.has_path:
        return np.empty(0)
    w = 1.0 / data.cg_sigma_ft
    d = (data.cg_xy_ft - cg_sim) * w[:, None]
    if not np.all(np.isfinite(d)):
        return np.full(d.size, BAD_RESIDUAL)
    tt = data.cg_t_s - data.cg_t_s.mean()
    A = np.column_stack([w, w * tt])
    if data.path_corr_s > 0:
        phi = np.exp(-np.diff(data.cg_t_s) / data.path_corr_s)[:, None]
        c = np.sqrt(1.0 - phi ** 2)

        def white(x):
            return np.vstack([x[:1], (x[1:] - phi * x[:-1]) / c])

        d, A = white(d), white(A)
    # the line by its 2 x 2 normal equations, summed in one order whatever the process's
    # BLAS threads (a pool's fit must be byte for byte the one process's)
    g = np.array([[np.sum(A[:, i] * A[:, j]) for j in range(2)] for i in range(2)])
    b = np.array([[np.sum(A[:, i] * d[:, k]) for k in range(2)] for i in range(2)])
    coef = np.linalg.solve(g, b)
    return (data.path_weight * (d - (A[:, :1] * coef[0] + A[:, 1:] * coef[1]))).T.reshape(-1)


def all_residuals(data: DropData, theta: dict[str, float]) -> np.ndarray:
    """The complex yaw's residuals (`residuals`) followed by the path's (`path_residuals`)."""
    xi, cg = predict_obs(data, theta)
    return np.concatenate([residuals(data, xi), path_residuals(data, cg)])


def residuals(data: DropData, xi_sim: np.ndarray) -> np.ndarray:
    """Weighted residuals [Re, Im] of (ξ_obs - ξ_sim)/σ, length 2n (`BAD_RESIDUAL` where the
    simulation failed, so the optimiser rejects the step)."""
    d = (data.xi_deg - xi_sim) / data.sigma_deg
    r = np.concatenate([d.real, d.imag])
    return np.where(np.isfinite(r), r, BAD_RESIDUAL)


def jacobian(data: DropData, theta: dict[str, float], free: list[str],
             r0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Forward-difference Jacobian of `residuals` with respect to the `free` parameters.
    Returns (r0, J) with J of shape (2n, len(free))."""
    if r0 is None:
        r0 = all_residuals(data, theta)
    J = np.empty((len(r0), len(free)))
    for j, name in enumerate(free):
        th = dict(theta)
        th[name] = th.get(name, data.model.CD if name == "CD" else 0.0) + STEPS[name]
        J[:, j] = (all_residuals(data, th) - r0) / STEPS[name]
    return r0, J


def cd_from_fall(vt_fps: float, sigma_vt_fps: float, model: Model, density: float
                 ) -> tuple[float, float]:
    """C_D (and its sigma) from the fall's fitted terminal speed: V_t² = 2 W / (ρ S C_D)."""
    cd = 2.0 * model.weight_lb / (density * model.area_ft2 * vt_fps ** 2)
    return cd, 2.0 * cd * sigma_vt_fps / vt_fps


def solve_ics(data: DropData, coeffs: dict[str, float], nutation: bool = True
              ) -> tuple[dict[str, float], float]:
    """Release conditions that best match the data for given coefficients, by superposition.

    The problem is symmetric about the vertical, and for small angles ξ is linear in the
    complex release tilt A2 = alpha0·exp(i phase0) and coning A1 = cone·exp(i cone_az):
    ξ ≈ A2 g2(t) + A1 g1(t), with g2, g1 the unit responses (the slow and fast modes of Eq. (1)
    excited at release). Two simulations and a complex linear least squares give A2, A1.

    Returns
    -------
    ics : dict
        alpha0_x_deg, alpha0_y_deg, cone_x_deg, cone_y_deg.
    chi2 : float
        Weighted sum of squares of the superposition's misfit.
    """
    base = dict(coeffs, alpha0_x_deg=1.0, alpha0_y_deg=0.0, cone_x_deg=0.0, cone_y_deg=0.0)
    cols = [predict(data, base)]
    if nutation:
        base1 = dict(base, alpha0_x_deg=0.0, cone_x_deg=1.0)
        cols.append(predict(data, base1))
    G = np.stack(cols, axis=1) / data.sigma_deg[:, None]
    b = data.xi_deg / data.sigma_deg
    if not np.all(np.isfinite(G)):
        # raised before LAPACK sees it (it would print to stderr, then fail the same way)
        raise np.linalg.LinAlgError("a unit response is not finite: the model diverges")
    A, *_ = np.linalg.lstsq(G, b, rcond=None)
    chi2 = float(np.sum(np.abs(b - G @ A) ** 2))
    a1 = A[1] if nutation else 0.0
    return {"alpha0_x_deg": float(A[0].real), "alpha0_y_deg": float(A[0].imag),
            "cone_x_deg": float(np.real(a1)), "cone_y_deg": float(np.imag(a1))}, chi2
