"""A least-squares problem over one drop: which parameters are free, the priors, and the
residual and Jacobian functions that scipy.optimize.least_squares calls."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from annulus.match.forward import NAMES, DropData, all_residuals, jacobian

# x_scale for the optimiser: a typical change of each parameter during a fit.
SCALE = {"Cdyn": 0.01, "Cmalpha": 0.002, "CLalpha": 0.05, "CD": 0.01, "alpha0_x_deg": 0.5,
         "alpha0_y_deg": 0.5, "cone_x_deg": 0.5, "cone_y_deg": 0.5}


@dataclass
class Problem:
    """Residuals of one drop over the `free` parameters; the others keep their `theta` values.

    `prior` holds Gaussian priors {name: (mean, sigma)} (a bare (mean, sigma) is C_Lα's);
    each free parameter with one adds the residual (value - mean)/sigma. The last residual
    vector and Jacobian are cached, since least_squares asks for the residuals and then the
    Jacobian at the same point.
    """

    data: DropData
    theta: dict[str, float]
    free: list[str]
    prior: dict[str, tuple[float, float]] | tuple[float, float] | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        unknown = set(self.free) - set(NAMES)
        if unknown:
            raise ValueError(f"unknown parameters {sorted(unknown)}")
        self.theta = dict(self.theta)
        if self.prior is None:
            self.prior = {}
        elif isinstance(self.prior, tuple):
            self.prior = {"CLalpha": self.prior}

    def _priored(self) -> list[str]:
        return [k for k in self.free if k in self.prior]

    def x0(self) -> np.ndarray:
        return np.array([self.theta[k] for k in self.free])

    def unpack(self, x: np.ndarray) -> dict[str, float]:
        th = dict(self.theta)
        th.update(zip(self.free, map(float, x)))
        return th

    def data_residuals(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if self._cache.get("key") != key:
            self._cache = {"key": key, "r": all_residuals(self.data, self.unpack(x))}
        return self._cache["r"]

    def _prior_rows(self, x: np.ndarray) -> np.ndarray:
        return np.array([(x[self.free.index(k)] - self.prior[k][0]) / self.prior[k][1]
                         for k in self._priored()])

    def fun(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([self.data_residuals(x), self._prior_rows(x)])

    def jac(self, x: np.ndarray) -> np.ndarray:
        _, J = jacobian(self.data, self.unpack(x), self.free, self.data_residuals(x))
        rows = np.zeros((len(self._priored()), len(self.free)))
        for i, k in enumerate(self._priored()):
            rows[i, self.free.index(k)] = 1.0 / self.prior[k][1]
        return np.vstack([J, rows])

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
