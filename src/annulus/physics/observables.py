"""What WORLD.md calls alpha_t, phase, roll and p, computed from body attitude and velocity."""

from __future__ import annotations

import numpy as np
import pandas as pd

from annulus.physics.rigid import roll_angle
from annulus.physics.sixdof import Trajectory


def attitude_angles(R: np.ndarray, v_air: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """alpha_t (angle from x_b to the air-relative velocity) and phase (azimuth in B of the
    part of x_b normal to that velocity, atan2(n_y, n_x)), radians."""
    xb = R[..., :, 0]
    speed = np.linalg.norm(v_air, axis=-1, keepdims=True)
    # At release in still air there is no airflow yet: measure from straight down.
    down = np.broadcast_to([0.0, 0.0, -1.0], v_air.shape)
    vhat = np.where(speed > 1e-9, v_air / np.where(speed > 1e-9, speed, 1.0), down)
    c = np.einsum("...i,...i->...", xb, vhat)
    n = xb - c[..., None] * vhat
    alpha = np.arctan2(np.linalg.norm(n, axis=-1), c)
    return alpha, np.arctan2(n[..., 1], n[..., 0])


def observables(traj: Trajectory, times: np.ndarray | None = None, *,
                air_relative: bool = True) -> pd.DataFrame:
    """Table of t_s, z_ft, speed_fps, alpha_t_deg, phase_deg, roll_deg, p_rps, x_ft, y_ft.

    alpha_t and phase are WORLD.md's (against the air-relative velocity); with
    ``air_relative=False`` they are what the cameras measure, against the c.g.'s path over
    the ground (the same in still air)."""
    if times is None:
        r, v, R, w = traj.r, traj.v, traj.R, traj.omega_b
        times = traj.t
    else:
        r, v, R, w = traj.states_at(times)
    v_air = v - np.asarray(traj.params.wind_fps) if air_relative else v
    alpha, phase = attitude_angles(R, v_air)
    return pd.DataFrame({
        "t_s": times,
        "x_ft": r[:, 0], "y_ft": r[:, 1], "z_ft": r[:, 2],
        "speed_fps": np.linalg.norm(v, axis=-1),
        "alpha_t_deg": np.degrees(alpha),
        "phase_deg": np.degrees(phase),
        "roll_deg": np.degrees(roll_angle(R)),
        "p_rps": w[:, 0] / (2 * np.pi),
    })
