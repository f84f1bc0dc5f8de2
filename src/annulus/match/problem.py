"""A least-squares problem over one drop: which parameters are free, the prior, and the
residual and Jacobian functions that scipy.optimize.least_squares calls."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from annulus.match.forward import NAMES, DropData, jacobian, predict, residuals

# x_scale for the optimiser: a typical change of each parameter during a fit.
SCALE = {"Cdyn": 0.01, "Cmalpha": 0.002, "CLalpha": 0.05, "alpha0_x_deg": 0.5,
         "alpha0_y_deg": 0.5, "cone_x_deg": 0.5, "cone_y_deg": 0.5}


@dataclass
class Problem:
    """Residuals of one drop over the `free` parameters; the others keep their `theta` values.

    A Gaussian prior (mean, sigma) on C_Lα adds the residual (C_Lα - mean)/sigma when C_Lα is
    free. The last residual vector and Jacobian are cached, since least_squares asks for the
    residuals and then the Jacobian at the same point.
    """

    data: DropData
    theta: dict[str, float]
    free: list[str]
    prior: tuple[float, float] | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        unknown = set(self.free) - set(NAMES)
        if unknown:
            raise ValueError(f"unknown parameters {sorted(unknown)}")
        self.theta = dict(self.theta)

    @property
    def has_prior(self) -> bool:
        return self.prior is not None and "CLalpha" in self.free

    def x0(self) -> np.ndarray:
        return np.array([self.theta[k] for k in self.free])

    def unpack(self, x: np.ndarray) -> dict[str, float]:
        th = dict(self.theta)
        th.update(zip(self.free, map(float, x)))
        return th

    def data_residuals(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if self._cache.get("key") != key:
            self._cache = {"key": key, "r": residuals(self.data, predict(self.data,
                                                                        self.unpack(x)))}
        return self._cache["r"]

    def _prior_rows(self, x: np.ndarray) -> np.ndarray:
        if not self.has_prior:
            return np.empty(0)
        mu, sig = self.prior
        return np.array([(x[self.free.index("CLalpha")] - mu) / sig])

    def fun(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([self.data_residuals(x), self._prior_rows(x)])

    def jac(self, x: np.ndarray) -> np.ndarray:
        _, J = jacobian(self.data, self.unpack(x), self.free, self.data_residuals(x))
        if self.has_prior:
            row = np.zeros((1, len(self.free)))
            row[0, self.free.index("CLalpha")] = 1.0 / self.prior[1]
            J = np.vstack([J, row])
        return J

    def chi2(self, x: np.ndarray) -> tuple[float, float]:
        """(data chi-square, prior chi-square) at x."""
        r = self.data_residuals(x)
        p = self._prior_rows(x)
        return float(r @ r), float(p @ p)

    def solve(self, max_nfev: int = 40):
        """Levenberg-Marquardt from the current theta; returns scipy's OptimizeResult."""
        if not self.free:
            raise ValueError("nothing to fit")
        return least_squares(self.fun, self.x0(), jac=self.jac, method="lm",
                             x_scale=np.array([SCALE[k] for k in self.free]),
                             ftol=1e-6, xtol=1e-6, gtol=1e-10, max_nfev=max_nfev)
