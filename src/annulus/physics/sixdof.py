"""Six-degree-of-freedom simulation of a drop, from release at rest to the net.

Rigid body, quaternion attitude (body -> B), full inertia tensor in body axes, fixed-step RK4
compiled with numba. Aerodynamics, with q = ½ρV²  and V the air-relative speed (docs/physics.md):

- drag          F = -q A C_D v̂
- lift          F = q A C_Lα (x_e - (x_e·v̂) v̂)           (C_L = C_Lα sin α)
- static        M = q A d C_mα(α) (v̂ × x_e)               (restoring for C_mα < 0)
- damping       M = q A d C_dyn(α) (d/V) ω⊥                (C_dyn = C_mq + C_mα̇, Jaffe 1971)
- Magnus        M = q A d C_mpα (p d/V) (v̂ - (x_b·v̂) x_b)
- roll damping  M = q A d C_lp (p d/V) x_b
- trim          x_e is a body-fixed direction at the trim angle from x_b (x_e = x_b without trim)
- forcing       M = q A d C_f cos(2π f t + φ) ê, ê horizontal and fixed in B

C_dyn(α) = C_dyn + c2 α², C_mα(α) = C_mα + k2 α². Linearised about terminal speed these give the
paper's Eq. (1) exactly (up to a term of order (ρA/2m)² C_dyn C_Lα); see closed_form.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from annulus.physics.rigid import (
    axis_angle_matrix,
    matrix_to_quat,
    quat_to_matrix,
    release_attitude,
)
from annulus.world.registry import G_FT_S2, WORLD, Model

# Layout of the packed parameter vector handed to the compiled core.
_P = {"m": 0, "g": 1, "rho": 2, "A": 3, "d": 4, "CD": 5, "CLa": 6, "Cma": 7, "Cdyn": 8, "Cmpa": 9, "Clp": 10, "cdyn2": 11,
          "cma2": 12, "xe": 13, "wind": 16, "famp": 19, "ffreq": 20, "fphase": 21, "faxis": 22, "zstop": 25}
_NP = 26


RELEASE_RATE_MAX = 0.04   # rad/s, WORLD.md: every release leaves a transverse rate below this


def release_cone_deg(model: Model, p_rps: float, rate_rad_s: float) -> float:
    """The release coning (SimParams.cone_deg) of a transverse rate at release: a free top
    with roll rate p cones by atan(I w / (I_x p)) about its angular momentum."""
    return math.degrees(math.atan(model.I_slug_ft2 * rate_rad_s
                                  / (model.Ix_slug_ft2 * 2 * math.pi * abs(p_rps))))


@dataclass(frozen=True)
class SimParams:
    """Everything a simulated drop depends on. Angles in degrees, rates in rps."""

    model: Model
    p_rps: float
    Cdyn: float
    Cmalpha: float | None = None          # None: the model's
    CLalpha: float | None = None
    CD: float | None = None
    alpha0_deg: float = 4.0
    phase0_deg: float = 0.0
    roll0_deg: float = 0.0
    cone_deg: float = 0.0                # nutation: axis off the angular momentum at release
    cone_az_deg: float = 0.0             # toward this azimuth in B, about the momentum
    trim_deg: float = 0.0                # aero_trim
    trim_az_deg: float = 0.0
    mass_tilt_deg: float = 0.0           # mass_asymmetry: principal axis tilt
    mass_az_deg: float = 0.0
    cdyn2: float = 0.0                   # nonlinear_damping, per rad²
    cma2: float = 0.0                    # nonlinear_static, per rad²
    Clp: float = 0.0                     # roll_decay
    Cmpalpha: float = 0.0                # magnus
    wind_fps: tuple[float, float, float] = (0.0, 0.0, 0.0)  # air_current
    forcing_cm: float = 0.0              # periodic_forcing amplitude
    forcing_hz: float = 0.0
    forcing_phase_deg: float = 0.0
    forcing_az_deg: float = 0.0          # azimuth in B of the moment axis
    release_height_ft: float = WORLD.release_point_ft[2]
    net_height_ft: float = WORLD.net_height_ft
    density_slug_ft3: float = WORLD.density_slug_ft3
    dt_s: float = 1.0e-3
    t_max_s: float = 40.0
    aero: bool = True                    # False: gravity and rigid-body motion only
    start: tuple | None = field(default=None, compare=False)  # (r, v, R, omega_b) override

    def coeff(self, name: str) -> float:
        v = getattr(self, name)
        return getattr(self.model, name) if v is None else v

    def inertia_body(self) -> np.ndarray:
        m = self.model
        I = np.diag([m.Ix_slug_ft2, m.I_slug_ft2, m.I_slug_ft2])
        if self.mass_tilt_deg:
            az = math.radians(self.mass_az_deg)
            Q = axis_angle_matrix([0.0, -math.sin(az), math.cos(az)],
                                  math.radians(self.mass_tilt_deg))
            I = Q @ I @ Q.T
        return I


def pack(sp: SimParams) -> np.ndarray:
    m = sp.model
    a = np.zeros(_NP)
    a[_P["m"]] = m.mass_slug
    a[_P["g"]] = G_FT_S2
    a[_P["rho"]] = sp.density_slug_ft3 if sp.aero else 0.0
    a[_P["A"]] = m.area_ft2
    a[_P["d"]] = m.d_ft
    a[_P["CD"]] = sp.coeff("CD")
    a[_P["CLa"]] = sp.coeff("CLalpha")
    a[_P["Cma"]] = sp.coeff("Cmalpha")
    a[_P["Cdyn"]] = sp.Cdyn
    a[_P["Cmpa"]] = sp.Cmpalpha
    a[_P["Clp"]] = sp.Clp
    a[_P["cdyn2"]] = sp.cdyn2
    a[_P["cma2"]] = sp.cma2
    tr, taz = math.radians(sp.trim_deg), math.radians(sp.trim_az_deg)
    a[13:16] = [math.cos(tr), math.sin(tr) * math.cos(taz), math.sin(tr) * math.sin(taz)]
    a[16:19] = sp.wind_fps
    a[_P["famp"]] = sp.forcing_cm
    a[_P["ffreq"]] = sp.forcing_hz
    a[_P["fphase"]] = math.radians(sp.forcing_phase_deg)
    faz = math.radians(sp.forcing_az_deg)
    a[22:25] = [math.cos(faz), math.sin(faz), 0.0]
    a[_P["zstop"]] = sp.net_height_ft
    return a


def initial_state(sp: SimParams) -> np.ndarray:
    y = np.zeros(13)
    if sp.start is not None:
        r, v, R, w = sp.start
        y[0:3], y[3:6], y[6:10], y[10:13] = r, v, matrix_to_quat(np.asarray(R)), w
        return y
    a0, f0 = math.radians(sp.alpha0_deg), math.radians(sp.phase0_deg)
    p = 2 * math.pi * sp.p_rps
    y[0:3] = (WORLD.release_point_ft[0], WORLD.release_point_ft[1], sp.release_height_ft)
    y[10] = p
    if sp.cone_deg == 0.0:
        R = release_attitude(a0, f0, math.radians(sp.roll0_deg))
    else:
        # The angular momentum keeps the baseline's release direction h; the axis is released
        # cone_deg off it, with the transverse rate that makes a free top cone about h.
        R0 = release_attitude(a0, f0, 0.0)
        h = R0[:, 0]
        az = math.radians(sp.cone_az_deg)
        e = np.array([math.cos(az), math.sin(az), 0.0])
        e -= e.dot(h) * h
        e /= np.linalg.norm(e)
        c = math.radians(sp.cone_deg)
        R = axis_angle_matrix(np.cross(h, e), c) @ R0
        R = R @ axis_angle_matrix([1.0, 0.0, 0.0], math.radians(sp.roll0_deg))
        xb = R[:, 0]
        eperp = (h - math.cos(c) * xb) / math.sin(c)
        wperp = sp.model.Ix_slug_ft2 * p * math.tan(c) / sp.model.I_slug_ft2 * eperp
        y[10:13] = R.T @ (p * xb + wperp)
    y[6:10] = matrix_to_quat(R)
    return y


@nb.njit(cache=True, fastmath=False)
def _rhs(t, y, a, I, Iinv, out):
    # attitude
    w, x, yy, z = y[6], y[7], y[8], y[9]
    n = math.sqrt(w * w + x * x + yy * yy + z * z)
    w /= n; x /= n; yy /= n; z /= n
    R00 = 1 - 2 * (yy * yy + z * z); R01 = 2 * (x * yy - w * z); R02 = 2 * (x * z + w * yy)
    R10 = 2 * (x * yy + w * z); R11 = 1 - 2 * (x * x + z * z); R12 = 2 * (yy * z - w * x)
    R20 = 2 * (x * z - w * yy); R21 = 2 * (yy * z + w * x); R22 = 1 - 2 * (x * x + yy * yy)
    ox, oy, oz = y[10], y[11], y[12]
    # air-relative velocity in body axes
    vx = y[3] - a[16]; vy = y[4] - a[17]; vz = y[5] - a[18]
    ub = R00 * vx + R10 * vy + R20 * vz
    vb = R01 * vx + R11 * vy + R21 * vz
    wb = R02 * vx + R12 * vy + R22 * vz
    V2 = ub * ub + vb * vb + wb * wb
    V = math.sqrt(V2)
    rho, A, d = a[2], a[3], a[4]
    h = 0.5 * rho * A  # q = h V²
    Fx = 0.0; Fy = 0.0; Fz = 0.0  # body axes
    Mx = 0.0; My = 0.0; Mz = 0.0
    if V > 1e-12 and rho > 0.0:
        # total angle of attack of the symmetry axis
        al = math.atan2(math.sqrt(vb * vb + wb * wb), ub)
        # drag
        Fx -= h * a[5] * V * ub; Fy -= h * a[5] * V * vb; Fz -= h * a[5] * V * wb
        # lift and static moment on the aerodynamic axis x_e
        ex, ey, ez = a[13], a[14], a[15]
        ev = ex * ub + ey * vb + ez * wb
        Fx += h * a[6] * (V2 * ex - ev * ub)
        Fy += h * a[6] * (V2 * ey - ev * vb)
        Fz += h * a[6] * (V2 * ez - ev * wb)
        cx_ = vb * ez - wb * ey; cy_ = wb * ex - ub * ez; cz_ = ub * ey - vb * ex  # v × x_e
        ae = math.atan2(math.sqrt(cx_ * cx_ + cy_ * cy_ + cz_ * cz_), ev)
        cma = a[7] + a[12] * ae * ae
        k = h * d * cma * V
        Mx += k * cx_; My += k * cy_; Mz += k * cz_
        # pitch damping on the transverse rate
        cdyn = a[8] + a[11] * al * al
        k = h * d * d * cdyn * V
        My += k * oy; Mz += k * oz
        # Magnus: q A d C_mpα (p d / V)(v̂ - (x_b·v̂) x_b), V-scalings folded
        k = h * d * d * a[9] * ox
        My += k * vb; Mz += k * wb
        # roll damping
        Mx += h * d * d * a[10] * V * ox
        # periodic side moment, axis fixed in B
        if a[19] != 0.0:
            k = h * V2 * d * a[19] * math.cos(2 * math.pi * a[20] * t + a[21])
            Mx += k * (R00 * a[22] + R10 * a[23] + R20 * a[24])
            My += k * (R01 * a[22] + R11 * a[23] + R21 * a[24])
            Mz += k * (R02 * a[22] + R12 * a[23] + R22 * a[24])
    m = a[0]
    out[0] = y[3]; out[1] = y[4]; out[2] = y[5]
    out[3] = (R00 * Fx + R01 * Fy + R02 * Fz) / m
    out[4] = (R10 * Fx + R11 * Fy + R12 * Fz) / m
    out[5] = (R20 * Fx + R21 * Fy + R22 * Fz) / m - a[1]
    # quaternion kinematics, q̇ = ½ q ⊗ (0, ω)
    _qdot1(y[6], y[7], y[8], y[9], ox, oy, oz, 1.0, out[6:10])
    # Euler: I ω̇ = M - ω × I ω
    hx = I[0, 0] * ox + I[0, 1] * oy + I[0, 2] * oz
    hy = I[1, 0] * ox + I[1, 1] * oy + I[1, 2] * oz
    hz = I[2, 0] * ox + I[2, 1] * oy + I[2, 2] * oz
    tx = Mx - (oy * hz - oz * hy)
    ty = My - (oz * hx - ox * hz)
    tz = Mz - (ox * hy - oy * hx)
    out[10] = Iinv[0, 0] * tx + Iinv[0, 1] * ty + Iinv[0, 2] * tz
    out[11] = Iinv[1, 0] * tx + Iinv[1, 1] * ty + Iinv[1, 2] * tz
    out[12] = Iinv[2, 0] * tx + Iinv[2, 1] * ty + Iinv[2, 2] * tz


@nb.njit(cache=True)
def _integrate(y0, a, I, Iinv, dt, nmax, stop):
    Y = np.empty((nmax, 13))
    Y[0] = y0
    y = y0.copy()
    k1 = np.empty(13); k2 = np.empty(13); k3 = np.empty(13); k4 = np.empty(13)
    tmp = np.empty(13)
    n = 1
    t = 0.0
    while n < nmax:
        _rhs(t, y, a, I, Iinv, k1)
        for i in range(13):
            tmp[i] = y[i] + 0.5 * dt * k1[i]
        _rhs(t + 0.5 * dt, tmp, a, I, Iinv, k2)
        for i in range(13):
            tmp[i] = y[i] + 0.5 * dt * k2[i]
        _rhs(t + 0.5 * dt, tmp, a, I, Iinv, k3)
        for i in range(13):
            tmp[i] = y[i] + dt * k3[i]
        _rhs(t + dt, tmp, a, I, Iinv, k4)
        for i in range(13):
            y[i] += dt / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
        qn = math.sqrt(y[6] ** 2 + y[7] ** 2 + y[8] ** 2 + y[9] ** 2)
        for i in range(6, 10):
            y[i] /= qn
        t += dt
        Y[n] = y
        n += 1
        if stop and y[2] <= a[25]:
            break
    return Y[:n]


@dataclass(frozen=True)
class Trajectory:
    """States on a uniform grid t = k dt: r (ft), v (ft/s), q (body -> B), omega_b (rad/s)."""

    params: SimParams
    t: np.ndarray
    y: np.ndarray
    t_net_s: float

    @property
    def r(self) -> np.ndarray:
        return self.y[:, 0:3]

    @property
    def v(self) -> np.ndarray:
        return self.y[:, 3:6]

    @property
    def R(self) -> np.ndarray:
        return quat_to_matrix(self.y[:, 6:10])

    @property
    def omega_b(self) -> np.ndarray:
        return self.y[:, 10:13]

    def states_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Interpolated (r, v, R, omega_b) at the given times (1-D; clipped to the run).
        Positions by cubic Hermite (v is r's derivative), attitude by cubic Hermite on the
        quaternion (q' = ½ q ⊗ ω_b), normalised: a lerp would err by ~(ω dt)²/8 at the spin
        rates here, a visible 1e-3 deg at 4 ms. Compiled: a fit's every trial calls it
        twice."""
        times = np.ascontiguousarray(times, float).reshape(-1)
        m = len(times)
        r, v, w, q = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 4))
        _states_at(self.y, self.t, self.params.dt_s, times, r, v, q, w)
        return r, v, quat_to_matrix(q), w


@nb.njit(cache=True)
def _states_at(y, t, dt, times, r, v, Q, w):
    n = y.shape[0]
    t0, t1 = t[0], t[n - 1]
    q = np.empty(4)
    d0 = np.empty(4)
    d1 = np.empty(4)
    for k in range(times.shape[0]):
        tk = min(max(times[k], t0), t1)
        i = min(int(tk / dt), n - 2)
        s = (tk - t[i]) / dt
        s2, s3 = s * s, s * s * s
        h00, h10 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s
        h01, h11 = -2 * s3 + 3 * s2, s3 - s2
        a, b = y[i], y[i + 1]
        for j in range(3):
            r[k, j] = h00 * a[j] + h10 * dt * a[3 + j] + h01 * b[j] + h11 * dt * b[3 + j]
            v[k, j] = (1 - s) * a[3 + j] + s * b[3 + j]
            w[k, j] = (1 - s) * a[10 + j] + s * b[10 + j]
        dot = a[6] * b[6] + a[7] * b[7] + a[8] * b[8] + a[9] * b[9]
        sgn = 1.0 if dot > 0 else (-1.0 if dot < 0 else 0.0)
        _qdot1(a[6], a[7], a[8], a[9], a[10], a[11], a[12], 1.0, d0)
        _qdot1(b[6], b[7], b[8], b[9], b[10], b[11], b[12], sgn, d1)
        for j in range(4):
            q[j] = h00 * a[6 + j] + h10 * dt * d0[j] + h01 * sgn * b[6 + j] + h11 * dt * d1[j]
        qn = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        for j in range(4):
            Q[k, j] = q[j] / qn


@nb.njit(cache=True)
def _qdot1(qw, qx, qy, qz, ox, oy, oz, sgn, out):
    """q' = ½ (sgn q) ⊗ (0, ω_b) for one (w, x, y, z) quaternion (the integrator's right
    side, and the interpolation's end slopes)."""
    qw, qx, qy, qz = sgn * qw, sgn * qx, sgn * qy, sgn * qz
    out[0] = 0.5 * (-qx * ox - qy * oy - qz * oz)
    out[1] = 0.5 * (qw * ox + qy * oz - qz * oy)
    out[2] = 0.5 * (qw * oy + qz * ox - qx * oz)
    out[3] = 0.5 * (qw * oz + qx * oy - qy * ox)


def simulate(sp: SimParams, stop_at_net: bool = True) -> Trajectory:
    """Run one drop. Stops at the first step at or below the net (or at t_max_s)."""
    I = sp.inertia_body()
    Iinv = np.linalg.inv(I)
    nmax = int(round(sp.t_max_s / sp.dt_s)) + 1
    Y = _integrate(initial_state(sp), pack(sp), I, Iinv, sp.dt_s, nmax, stop_at_net)
    t = np.arange(len(Y)) * sp.dt_s
    t_net = float("nan")
    if stop_at_net and Y[-1, 2] <= sp.net_height_ft and len(Y) > 1:
        z0, z1 = Y[-2, 2], Y[-1, 2]
        t_net = t[-2] + sp.dt_s * (z0 - sp.net_height_ft) / (z0 - z1)
    return Trajectory(sp, t, Y, t_net)
