"""Least squares for the readers' small, well-scaled fits."""

from __future__ import annotations

import numpy as np


def normal_lstsq(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least squares by the normal equations (a few well-scaled columns: coordinates scaled
    to <= 1), by SVD where they are singular."""
    try:
        return np.linalg.solve(A.T @ A, A.T @ y)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, y, rcond=None)[0]
