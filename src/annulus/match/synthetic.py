"""Fused tracks made from the simulator plus measurement noise, for testing the fit.

Noise model: the fused measurement is the light's position in the annulus, a 2-D quantity, so
the noise is added to the two components of the complex yaw ξ = α_t exp(i·phase), each with
standard deviation ``sigma_alpha_deg`` (isotropic; for α_t well above the noise this is the
α_t noise and α_t times the phase noise). ``noise_deg`` is the fused sigma with all four top
cameras; while only the two 6-in cameras see the model (before ``t_four_s``) it is √2 larger.
Optionally the noise is AR(1), correlated over ``corr_time_s`` (fusion smooths neighbouring
frames), with the same marginal sigma.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from annulus.physics.observables import observables
from annulus.physics.sixdof import SimParams, simulate

COLUMNS = ("t_s", "x_ft", "y_ft", "z_ft", "speed_fps", "alpha_t_deg", "sigma_alpha_deg",
           "phase_deg", "roll_deg", "p_rps", "n_cameras")


def ar1_noise(rng: np.random.Generator, n: int, corr_frames: float, size: int = 1
              ) -> np.ndarray:
    """Unit-variance AR(1) series, shape (size, n), with correlation exp(-1/corr_frames)
    between neighbours (white for corr_frames <= 0)."""
    e = rng.standard_normal((size, n))
    if corr_frames <= 0:
        return e
    phi = np.exp(-1.0 / corr_frames)
    out = np.empty_like(e)
    out[:, 0] = e[:, 0]
    c = np.sqrt(1 - phi * phi)
    for k in range(1, n):
        out[:, k] = phi * out[:, k - 1] + c * e[:, k]
    return out


def synthetic_track(sp: SimParams, *, seed: int = 0, noise_deg: float = 0.07,
                    corr_time_s: float = 0.0, t0_s: float = 1.5, fps: float = 100.0,
                    t_four_s: float = 2.0, p_noise_rps: float = 0.005,
                    roll_noise_deg: float = 0.5, speed_noise_fps: float = 0.2,
                    pos_noise_ft: float = 0.02, path_noise_ft: float | None = None,
                    path_corr_s: float = 0.3) -> pd.DataFrame:
    """A fused track of the simulated drop `sp` with measurement noise.

    Parameters
    ----------
    sp : SimParams
        The truth.
    seed : int
    noise_deg : float
        Per-component sigma of ξ with four cameras, deg (measured: 0.05-0.1).
    corr_time_s : float
        Correlation time of the AR(1) noise (0: white).
    t0_s, fps : float
        First frame time after release and frame rate; frames run to the net.
    t_four_s : float
        Time from which four cameras see the model (two before).
    path_noise_ft, path_corr_s : float
        With a path noise, the fused c.g.'s lateral path too (cg_x_ft, cg_y_ft,
        sigma_cg_lateral_ft): AR(1) noise of this sigma per axis, correlated over
        path_corr_s (the cameras' slow errors; measured about 0.0003 ft and 0.3-1 s).

    Returns
    -------
    DataFrame with columns `COLUMNS`.
    """
    rng = np.random.default_rng(seed)
    traj = simulate(sp)
    t = np.arange(t0_s, traj.t_net_s, 1.0 / fps)
    ob = observables(traj, t, air_relative=False)  # what the cameras measure
    n = len(t)
    ncam = np.where(t < t_four_s, 2, 4)
    sig = noise_deg * np.sqrt(4.0 / ncam)
    e = ar1_noise(rng, n, corr_time_s * fps, size=2) * sig
    xi = ob["alpha_t_deg"].to_numpy() * np.exp(1j * np.radians(ob["phase_deg"].to_numpy()))
    xi = xi + e[0] + 1j * e[1]
    pos = rng.standard_normal((3, n)) * pos_noise_ft
    path = {}
    if path_noise_ft is not None:
        r = traj.states_at(t)[0]
        ep = ar1_noise(rng, n, path_corr_s * fps, size=2) * path_noise_ft
        path = {"cg_x_ft": r[:, 0] + ep[0], "cg_y_ft": r[:, 1] + ep[1],
                "sigma_cg_lateral_ft": np.full(n, path_noise_ft)}
    return pd.DataFrame({
        "t_s": t,
        "x_ft": ob["x_ft"].to_numpy() + pos[0],
        "y_ft": ob["y_ft"].to_numpy() + pos[1],
        "z_ft": ob["z_ft"].to_numpy() + pos[2],
        "speed_fps": ob["speed_fps"].to_numpy() + speed_noise_fps * rng.standard_normal(n),
        "alpha_t_deg": np.abs(xi),
        "sigma_alpha_deg": sig,
        "phase_deg": np.degrees(np.angle(xi)),
        "roll_deg": (ob["roll_deg"].to_numpy() + roll_noise_deg * rng.standard_normal(n)
                     + 180.0) % 360.0 - 180.0,
        "p_rps": ob["p_rps"].to_numpy() + p_noise_rps * rng.standard_normal(n),
        "n_cameras": ncam, **path,
    }, columns=list(COLUMNS) + list(path))


def fall_cd(sp: SimParams, rng: np.random.Generator, rel_sigma: float = 0.004
            ) -> tuple[float, float]:
    """C_D as the fall would measure it (`forward.cd_from_fall`): the truth's with a relative
    error of rel_sigma (twice the terminal speed's: 0.2 % measured), and that sigma."""
    cd = sp.coeff("CD")
    return cd * (1.0 + rel_sigma * rng.standard_normal()), cd * rel_sigma
