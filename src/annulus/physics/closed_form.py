"""The paper's terminal-regime closed form (Jaffe 1971, Eq. 1-2) and its inversion.

At terminal speed the complex yaw ξ obeys ξ'' + (H - iP) ξ' - (M + iPT) ξ = 0 in distance x
(ft), with H = k ζ, T = k [C_Lα + (m d²/I_x) C_mpα], k = ρA/2m. Eq. (1):
ξ = K1 exp(-χ(ζ-ψ) + iφ1 x) + K2 exp(-χ(ζ+ψ) + iφ2 x),  χ = xρA/4m,
ζ = C_Lα - m d² C_dyn / I,  ψ = (C_Lα + m d² C_dyn / I) P / (P² - 4M)^½,
φ1,2' = ½[P ± (P² - 4M)^½],  P = I_x p / (I V),  M = ρ A d C_mα / 2I.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from annulus.world.registry import G_FT_S2, WORLD, Model


@dataclass(frozen=True)
class ClosedForm:
    """Rates in rad/ft; damping exponents per ft (positive: growing)."""

    V_fps: float
    P: float
    M: float
    phi1: float
    phi2: float
    lambda1: float     # fast (nutation) mode growth exponent, -χ(ζ-ψ)/x
    lambda2: float     # slow (precession) mode growth exponent, -χ(ζ+ψ)/x
    zeta: float
    psi: float

    @property
    def ratio(self) -> float:
        return self.phi1 / self.phi2

    def rates_hz(self) -> tuple[float, float]:
        """φ1', φ2' as frequencies in cycles/s at speed V."""
        return self.phi1 * self.V_fps / (2 * math.pi), self.phi2 * self.V_fps / (2 * math.pi)

    def K(self, xi0: complex, dxi0: complex) -> tuple[complex, complex]:
        """K1, K2 from ξ0 (rad) and ξ0' (rad/ft) at terminal onset, damping neglected
        (the paper's approximation): ξ0 = K1 + K2, ξ0' = i(φ1' K1 + φ2' K2)."""
        S = self.phi1 - self.phi2
        return -(1j * dxi0 + self.phi2 * xi0) / S, (1j * dxi0 + self.phi1 * xi0) / S


def closed_form(model: Model, p_rad_s: float, Cdyn: float, Cmalpha: float | None = None,
                CLalpha: float | None = None, V_fps: float | None = None,
                density: float = WORLD.density_slug_ft3, Cmpalpha: float = 0.0) -> ClosedForm:
    """Eq. (1)-(2) of Jaffe 1971 for a model at roll rate p (rad/s), at speed V (terminal)."""
    Cma = model.Cmalpha if Cmalpha is None else Cmalpha
    CLa = model.CLalpha if CLalpha is None else CLalpha
    V = model.terminal_speed_fps(density) if V_fps is None else V_fps
    m, d, A, I, Ix = model.mass_slug, model.d_ft, model.area_ft2, model.I_slug_ft2, model.Ix_slug_ft2
    P = Ix * p_rad_s / (I * V)
    M = density * A * d * Cma / (2 * I)
    S = math.sqrt(P * P - 4 * M)
    md2I = m * d * d / I
    zeta = CLa - md2I * Cdyn
    # Magnus enters through T; at Cmpalpha = 0 this is the paper's ψ.
    CLa_T = CLa + (m * d * d / Ix) * Cmpalpha
    psi = (2 * CLa_T - zeta) * P / S
    chi = density * A / (4 * m)
    return ClosedForm(V, P, M, 0.5 * (P + S), 0.5 * (P - S), -chi * (zeta - psi),
                      -chi * (zeta + psi), zeta, psi)


def linear_modes(model: Model, p_rad_s: float, Cdyn: float, Cmalpha: float | None = None,
                 CLalpha: float | None = None, V_fps: float | None = None,
                 density: float = WORLD.density_slug_ft3, Cmpalpha: float = 0.0,
                 gravity: bool = True) -> np.ndarray:
    """Exponents s = λ + iφ' (per ft) of the simulator's model linearised at speed V.

    State (θ, θ', γ): θ is the axis and γ the flight path, complex angles from the vertical,
    ξ = θ - γ. θ'' = (iP + D) θ' + (M + iM_p) ξ and γ' = k C_Lα ξ - (g/V²) γ. The last term, the
    weight turning the path back to the vertical, is what the paper's Eq. (1) leaves out; with
    gravity=False the two slow/fast roots are those of Eq. (1) up to O(k² C_dyn C_Lα).
    Returns the modes sorted as (slow, fast, path).
    """
    Cma = model.Cmalpha if Cmalpha is None else Cmalpha
    CLa = model.CLalpha if CLalpha is None else CLalpha
    V = model.terminal_speed_fps(density) if V_fps is None else V_fps
    m, d, A, I, Ix = model.mass_slug, model.d_ft, model.area_ft2, model.I_slug_ft2, model.Ix_slug_ft2
    k = density * A / (2 * m)
    P = Ix * p_rad_s / (I * V)
    M = density * A * d * Cma / (2 * I)
    D = k * m * d * d / I * Cdyn
    Mp = k * m * d * d / I * Cmpalpha * p_rad_s / V  # Magnus, i M_p ξ
    gV = G_FT_S2 / V**2 if gravity else 0.0
    Mx = M + 1j * Mp
    J = np.array([[0, 1, 0],
                  [Mx, 1j * P + D, -Mx],
                  [k * CLa, 0, -k * CLa - gV]], dtype=complex)
    s = np.linalg.eigvals(J)
    slow = s[np.argmin(np.abs(s.imag - 0.5 * (P - math.sqrt(P * P - 4 * M))))]
    fast = s[np.argmin(np.abs(s.imag - 0.5 * (P + math.sqrt(P * P - 4 * M))))]
    path = s[np.argmin(np.abs(s.imag))]
    return np.array([slow, fast, path])


def cmalpha_from_precession(model: Model, p_rad_s: float, phi2_rad_ft: float, V_fps: float,
                            density: float = WORLD.density_slug_ft3) -> float:
    """Invert φ2' = ½[P - (P² - 4M)^½] for C_mα: M = φ2'(P - φ2') (Eq. 2)."""
    P = model.Ix_slug_ft2 * p_rad_s / (model.I_slug_ft2 * V_fps)
    M = phi2_rad_ft * (P - phi2_rad_ft)
    return M * 2 * model.I_slug_ft2 / (density * model.area_ft2 * model.d_ft)
