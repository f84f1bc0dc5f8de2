"""Shared geometry: the pinhole camera of WORLD.md and rotations."""
