import math

import numpy as np

from annulus.physics.observables import observables
from annulus.physics.rigid import release_attitude
from annulus.physics.sixdof import SimParams, simulate


def terminal_run(sp: SimParams, alpha_deg: float = 0.5, t_max: float = 20.0):
    """Start sp's body at terminal speed, high up, tilted slightly, spinning: the regime of
    the paper's Eq. (1). Returns the observables table and the path length x (ft)."""
    m = sp.model
    V = m.terminal_speed_fps(sp.density_slug_ft3)
    R = release_attitude(math.radians(alpha_deg), 0.0, 0.0)
    w = R.T @ (2 * math.pi * sp.p_rps * R[:, 0])
    from dataclasses import replace

    sp = replace(sp, start=((0.0, 0.0, 1e5), (0.0, 0.0, -V), R, w), t_max_s=t_max)
    ob = observables(simulate(sp, stop_at_net=False))
    x = np.concatenate([[0.0], np.cumsum(0.5 * (ob.speed_fps[1:].to_numpy()
                                                + ob.speed_fps[:-1].to_numpy())) * sp.dt_s])
    return ob, x


def complex_yaw(ob) -> np.ndarray:
    return np.radians(ob.alpha_t_deg.to_numpy()) * np.exp(1j * np.radians(ob.phase_deg.to_numpy()))


def slow_mode_fit(ob, x, t0: float = 8.0):
    """Precession rate (rad/ft, B-azimuth sense) and growth exponent (1/ft) from a window."""
    s = ob.t_s.to_numpy() > t0
    ph = np.unwrap(np.radians(ob.phase_deg.to_numpy()[s]))
    la = np.log(np.radians(ob.alpha_t_deg.to_numpy()[s]))
    return np.polyfit(x[s], ph, 1)[0], np.polyfit(x[s], la, 1)[0]
