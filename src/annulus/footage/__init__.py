"""Footage on disk: clip sidecars, drop manifests and frame sources."""
