"""Fusion of a drop's six clips into one track: timeline, speed and distance, the four
overhead cameras combined and checked against each other, and the paper's quantities."""

from annulus.fuse.fuse import FUSED_COLUMNS, FusedDrop, bias_report, fuse_tracks

__all__ = ["FUSED_COLUMNS", "FusedDrop", "bias_report", "fuse_tracks"]
