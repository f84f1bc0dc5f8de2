"""Discrepancy diagnosis: where the fitted baseline simulation fails, which of WORLD.md's
effects causes it, the model extended by that effect, and the gain (docs/diagnosis.md)."""

from annulus.diagnose.inputs import DiagnosisInput
from annulus.diagnose.select import Diagnosis, diagnose

__all__ = ["Diagnosis", "DiagnosisInput", "diagnose"]
