"""Speed and distance flown: a 1-D drag model fitted through every camera's view of the fall.

The body falls from rest at the release height with constant drag, dV/dt = g - k V², so

    V(t) = V_t tanh(g (t - t0) / V_t),   x(t) = (V_t² / g) ln cosh(g (t - t0) / V_t)

(x is the distance flown, the height is z = z_release - x; the path's small lateral wander
changes x by under 0.02 ft over the drop). V_t = sqrt(g / k) is the terminal speed and
k = ρ C_D A / 2m; t0 allows a small offset between the release lamp and the release.

Data: each side camera's station (c.g. height and speed at the middle of its pass, the
strongest constraints), the release height, and each top camera's c.g. height track. A top
camera's height comes from its range to the base, and a range is only as good as the circle's
image size, so each top camera carries its own range scale (1 + eps) and a term that grows
with the range, eta r / R0: z_meas = C_z - r (1 + eps + eta r / R0), r = C_z - z its range,
C_z the camera's height. The second term is what a bias of the edges' image radius by a
fixed fraction of a pixel does (the circle's radius in pixels falls as 1/r, so the range's
relative error grows with r); without it the top tracks' curvature would claim the terminal
speed to a few parts per million, and a bias of 0.01 px would pull it by 50 times that.
eta's prior is `RANGE_BIAS` (the relative range error at R0 of a 0.02-px radius bias). Without
side cameras both are held at zero. The
top tracks' sigmas are their measured scatter, inflated by the square root of the frames per
0.5 s (their errors are correlated frame to frame); a soft-L1 loss keeps outliers weak.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from annulus.world.registry import G_FT_S2

BLOCK_S = 0.5
R0_FT = 300.0       # the reference range of eta
RANGE_BIAS = 1e-3   # relative range error at R0 of a 0.02-px bias of a 19-px image radius


def speed(t, vt: float, t0: float) -> np.ndarray:
    s = np.clip(np.asarray(t, float) - t0, 0.0, None)
    return vt * np.tanh(G_FT_S2 * s / vt)


def distance(t, vt: float, t0: float) -> np.ndarray:
    s = np.clip(np.asarray(t, float) - t0, 0.0, None)
    u = G_FT_S2 * s / vt
    # ln cosh u = u + log1p(exp(-2u)) - ln 2, stable for large u
    return (vt * vt / G_FT_S2) * (u + np.log1p(np.exp(-2 * u)) - math.log(2.0))


@dataclass(frozen=True)
class HeightTrack:
    """A top camera's c.g. heights (ft) at its frame times, and the camera's height."""

    profile: str
    t_s: np.ndarray
    z_ft: np.ndarray
    camera_z_ft: float


@dataclass(frozen=True)
class TrajectoryFit:
    """The fitted fall. `cov` is the covariance of (V_t, t0)."""

    vt_fps: float
    t0_s: float
    z_release_ft: float
    cov: np.ndarray
    range_scale: dict[str, float]
    residuals: dict[str, dict] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def speed(self, t) -> np.ndarray:
        return speed(t, self.vt_fps, self.t0_s)

    def distance(self, t) -> np.ndarray:
        return distance(t, self.vt_fps, self.t0_s)

    def height(self, t) -> np.ndarray:
        return self.z_release_ft - self.distance(t)

    def _sigma(self, f, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        h = np.array([1e-3 * self.vt_fps, 1e-4])
        J = np.stack([(f(t, self.vt_fps + h[0], self.t0_s) - f(t, self.vt_fps - h[0], self.t0_s))
                      / (2 * h[0]),
                      (f(t, self.vt_fps, self.t0_s + h[1]) - f(t, self.vt_fps, self.t0_s - h[1]))
                      / (2 * h[1])], axis=-1)
        return np.sqrt(np.einsum("ni,ij,nj->n", J, self.cov, J))

    def sigma_speed(self, t) -> np.ndarray:
        return self._sigma(speed, t)

    def sigma_distance(self, t) -> np.ndarray:
        return self._sigma(distance, t)

    def drag_coefficient(self, mass_slug: float, area_ft2: float, density: float) -> float:
        """C_D from the terminal speed: k = g / V_t² = ρ C_D A / 2m."""
        return 2 * mass_slug * G_FT_S2 / (density * area_ft2 * self.vt_fps ** 2)


def _top_sigma(t: np.ndarray, z: np.ndarray) -> tuple[float, float]:
    """(per-frame scatter ft, frames per block) of a height track about a local quadratic."""
    from annulus.fuse.axes import noise_scale

    if len(t) < 10:
        return 1.0, 1.0
    s = noise_scale(t, z, np.ones_like(z), half_s=0.1)
    rate = len(t) / max(t.max() - t.min(), 1e-3)
    return max(s, 0.01), max(1.0, rate * BLOCK_S)


def fit_trajectory(stations: list, tracks: list[HeightTrack], z_release_ft: float,
                   vt_guess: float = 65.0) -> TrajectoryFit:
    """Least-squares fit of V_t, t0 and the top cameras' range scales (see module notes).

    Parameters
    ----------
    stations : list of `annulus.track.side.silhouette.Station`
        Side-camera passes (profile, t_s, z_ft, sigma_z_ft, speed_fps, sigma_speed_fps).
    tracks : list of HeightTrack
        Top cameras' c.g. heights.
    z_release_ft : float
        The c.g.'s height at release (the manifest's release height).
    """
    notes = []
    scale_free = len(stations) > 0
    if not stations and not tracks:
        raise ValueError("no side stations and no top-camera heights to fit")
    if not scale_free:
        notes.append("no side-camera stations: speed and distance from the top cameras' "
                     "ranges alone (their range scale unchecked)")
    tr_sig = []
    for tr in tracks:
        s, nb = _top_sigma(tr.t_s, tr.z_ft)
        tr_sig.append(s * math.sqrt(nb))
    nt = len(tracks)

    def unpack(x):
        if not scale_free:
            return x[0], x[1], np.zeros(nt), np.zeros(nt)
        return x[0], x[1], x[2:2 + nt], x[2 + nt:2 + 2 * nt]

    def fun(x):
        vt, t0, eps, eta = unpack(x)
        r = []
        for st in stations:
            z = z_release_ft - distance(st.t_s, vt, t0)
            r.append((st.z_ft - z) / st.sigma_z_ft)
            r.append((st.speed_fps - speed(st.t_s, vt, t0)) / st.sigma_speed_fps)
        for tr, s, e, h in zip(tracks, tr_sig, eps, eta):
            z = z_release_ft - distance(tr.t_s, vt, t0)
            rng = tr.camera_z_ft - z
            zm = tr.camera_z_ft - rng * (1 + e + h * rng / R0_FT)
            r.append((tr.z_ft - zm) / s)
        r.append(np.array([x[1] / 0.05]))  # t0 prior: the lamp marks release to ~0.05 s
        if scale_free:
            r.append(eps / 0.02)    # range scales within a few percent
            r.append(eta / RANGE_BIAS)
        return np.concatenate([np.atleast_1d(np.asarray(v, float)) for v in r])

    x0 = np.concatenate([[vt_guess, 0.0], np.zeros(2 * nt if scale_free else 0)])
    res = least_squares(fun, x0, loss="soft_l1", f_scale=3.0,
                        x_scale=np.concatenate([[1.0, 0.01], np.full(len(x0) - 2, 1e-3)]))
    J = res.jac
    dof = max(len(res.fun) - len(x0), 1)
    s2 = max(1.0, float(np.sum(res.fun ** 2)) / dof)
    cov_full = np.linalg.pinv(J.T @ J) * s2
    vt, t0, eps, _ = unpack(res.x)
    resid: dict[str, dict] = {}
    for st in stations:
        resid[st.profile] = {
            "kind": "side", "t_s": st.t_s,
            "z_residual_ft": float(st.z_ft - (z_release_ft - distance(st.t_s, vt, t0))),
            "speed_residual_pct": float(100 * (st.speed_fps / speed(st.t_s, vt, t0) - 1)),
            "time_offset_ms": float(1e3 * (st.z_ft - (z_release_ft - distance(st.t_s, vt, t0)))
                                    / max(speed(st.t_s, vt, t0), 1e-6)),
        }
    for tr, e in zip(tracks, eps):
        resid[tr.profile] = _track_check(tr, vt, t0, z_release_ft, float(e))
    return TrajectoryFit(float(vt), float(t0), z_release_ft, cov_full[:2, :2],
                         {tr.profile: float(e) for tr, e in zip(tracks, eps)}, resid,
                         tuple(notes))


def _track_check(tr: HeightTrack, vt: float, t0: float, z_release: float, eps: float) -> dict:
    """A top camera's height residuals, and its clock offset and range scale fitted to them:
    r = V delta - range eps'. A clock reading late by delta sees the body higher by V delta."""
    z = z_release - distance(tr.t_s, vt, t0)
    r = tr.z_ft - z
    V = speed(tr.t_s, vt, t0)
    rng = tr.camera_z_ft - z
    A = np.column_stack([V, -rng])
    c, *_ = np.linalg.lstsq(A, r, rcond=None)
    fit_r = r - A @ c
    return {"kind": "top", "n": len(r), "rms_residual_ft": float(np.sqrt(np.mean(r ** 2))),
            "range_scale_pct": 100 * eps, "time_offset_ms": float(1e3 * c[0]),
            "range_scale_alone_pct": float(100 * c[1]),
            "rms_after_offset_ft": float(np.sqrt(np.mean(fit_r ** 2)))}
