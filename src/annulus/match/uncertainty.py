"""Uncertainty of an output-error fit: covariance scaled for correlated residuals, the
change to reported (polar) parameters, and the statements of what a drop does not identify.

Covariance
----------
With weighted residuals r = (ξ_obs - ξ_sim)/σ and their Jacobian J at the optimum, the
Gauss-Newton covariance (JᵀJ)⁻¹ holds for independent residuals of unit variance. Fused film
readings are neither: the fusion smooths over neighbouring frames and the model error of a real
drop is slow. Two factors correct it:

- s² = Σr²/(N - k), the reduced chi-square (Birge ratio): the noise level the residuals show;
- τ, the integrated autocorrelation time of the residual series (in frames). N residuals
  with correlation time τ carry the information of N/τ independent ones, so the data's
  Fisher information is JᵀJ/(s² τ). τ is the larger of two estimates: Geyer's initial
  positive sequence (sums the autocorrelation; catches slow, structured misfit) and the
  zero-frequency spectrum of an autoregressive model fitted to the residuals (efficient for
  short-memory noise, and much less biased by the fit's removal of slow residual power,
  which makes the summed autocorrelation come out some 8% low for 50-ms AR(1) noise).

This is exact for a location parameter and a good approximation when the Jacobian's columns
vary slowly against the noise's correlation time (here the precession, ~0.5 Hz, against a
correlation of a few frames at 100 fps). A block bootstrap would cover the same ground at
about a hundred refits per drop; the effective-sample-size rule costs nothing and its
calibration is what tests/test_match_coverage.py checks.

A Gaussian prior (on C_Lα) adds its precision to the data's; it is not scaled.
"""

from __future__ import annotations

import math

import numpy as np


def integrated_time(series: np.ndarray, max_lag: int | None = None) -> float:
    """Integrated autocorrelation time τ = 1 + 2 Σ ρ_k (frames) of residual series.

    Parameters
    ----------
    series : ndarray, shape (m, n) or (n,)
        One or more residual series of equal length; their autocorrelations are averaged.
    max_lag : int, optional
        Largest lag considered (default n // 4).

    Notes
    -----
    Geyer's (1992) initial positive sequence: with Γ_j = ρ_2j + ρ_2j+1 (ρ_0 = 1), sum Γ_j
    while it stays positive, forced monotone non-increasing; τ = 2 ΣΓ_j - 1. White noise
    gives τ ≈ 1, AR(1) noise with lag-1 correlation φ gives (1 + φ)/(1 - φ).
    """
    x = np.atleast_2d(np.asarray(series, float))
    x = x - x.mean(axis=1, keepdims=True)
    n = x.shape[1]
    max_lag = min(n - 2, max_lag or n // 4)
    nfft = 1 << math.ceil(math.log2(2 * n))
    f = np.fft.rfft(x, nfft, axis=1)
    acov = np.fft.irfft(np.abs(f) ** 2, nfft, axis=1)[:, : max_lag + 2].mean(axis=0)
    if acov[0] <= 0:
        return 1.0
    rho = acov / acov[0]
    tau, prev = -1.0, np.inf
    for j in range((max_lag + 1) // 2):
        g = rho[2 * j] + rho[2 * j + 1]
        if g <= 0:
            break
        prev = min(prev, g)
        tau += 2 * prev
    return max(tau, 1.0)


def ar_time(series: np.ndarray, max_order: int = 8) -> float:
    """τ from an autoregressive fit: S(0)/γ0 = σ_e² / (γ0 (1 - Σφ_k)²).

    Yule-Walker AR(p) on the (averaged) autocovariance, p <= max_order chosen by AIC.
    """
    x = np.atleast_2d(np.asarray(series, float))
    x = x - x.mean(axis=1, keepdims=True)
    n = x.shape[1]
    acov = np.array([np.mean([np.dot(xi[: n - k], xi[k:]) / n for xi in x])
                     for k in range(max_order + 1)])
    if acov[0] <= 0:
        return 1.0
    nn = n * x.shape[0]
    best, best_aic = 1.0, nn * np.log(acov[0])
    for p in range(1, max_order + 1):
        R = acov[np.abs(np.subtract.outer(np.arange(p), np.arange(p)))]
        phi = np.linalg.solve(R, acov[1:p + 1])
        s2e = acov[0] - phi @ acov[1:p + 1]
        if s2e <= 0:
            break
        aic = nn * np.log(s2e) + 2 * p
        if aic < best_aic:
            best_aic, best = aic, s2e / (acov[0] * (1 - phi.sum()) ** 2)
    return float(max(best, 1.0))


def scaled_information(J: np.ndarray, r: np.ndarray, n_par: int, n_series: int = 2
                       ) -> tuple[np.ndarray, float, float]:
    """The data's Fisher information JᵀJ / (s² τ), with s² and τ from the residuals.

    Parameters
    ----------
    J, r : ndarray
        Jacobian (N, k) and residuals (N,) of the weighted data residuals at the optimum,
        stacked as `n_series` equal-length series (the Re and Im parts of ξ).
    n_par : int
        Number of fitted parameters (for the degrees of freedom of s²).

    Returns
    -------
    info : ndarray (k, k)
    s2 : float
        Reduced chi-square.
    tau : float
        Integrated autocorrelation time, frames (the larger of `integrated_time` and
        `ar_time`).
    """
    N = len(r)
    s2 = float(r @ r) / max(N - n_par, 1)
    series = r.reshape(n_series, -1)
    tau = max(integrated_time(series), ar_time(series))
    return J.T @ J / (s2 * tau), s2, tau


def safe_inverse(F: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric information matrix, by scaling to unit diagonal first (so a
    badly scaled but well-posed matrix inverts accurately); singular directions get inf."""
    d = np.sqrt(np.clip(np.diag(F), 1e-300, None))
    C = F / np.outer(d, d)
    w, V = np.linalg.eigh(C)
    winv = np.where(w > 1e-14 * w.max(), 1.0 / np.where(w > 0, w, 1.0), np.inf)
    with np.errstate(invalid="ignore"):
        Ci = (V * winv) @ V.T
    return Ci / np.outer(d, d)


def condition(F: np.ndarray) -> float:
    """Condition number of the information matrix scaled to unit diagonal (the correlation
    form of the Hessian): ~1 for independent parameters, ~2/(1-ρ) for a pair correlated ρ."""
    d = np.sqrt(np.clip(np.diag(F), 1e-300, None))
    w = np.linalg.eigvalsh(F / np.outer(d, d))
    return float(w.max() / max(w.min(), 1e-300))


def correlation(cov: np.ndarray) -> np.ndarray:
    s = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        c = cov / np.outer(s, s)
    np.fill_diagonal(c, 1.0)
    return c


def polar_transform(x: float, y: float) -> np.ndarray:
    """d(magnitude, azimuth_deg)/d(x, y) for a Cartesian pair in deg (rows: mag, az)."""
    r2 = x * x + y * y
    if r2 == 0.0:
        return np.array([[1.0, 0.0], [np.nan, np.nan]])
    r = math.sqrt(r2)
    k = 180.0 / math.pi
    return np.array([[x / r, y / r], [-k * y / r2, k * x / r2]])
