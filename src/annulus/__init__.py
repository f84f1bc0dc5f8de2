"""annulus: film footage of free-flight drop tests to flight-dynamics knowledge.

The Python API (`annulus.api`, imported on first use so `import annulus` stays quick):
`annulus.track(clip, camera=...)` and `annulus.simulate(...)` return DataFrames,
`annulus.analyse(manifest, out=None)` an `Analysis` (tracks, fused, fit, diagnosis, verdict,
report_path).
"""

__version__ = "0.1.0"
__all__ = ["__version__", "analyse", "simulate", "track"]


def __getattr__(name: str):
    if name in ("analyse", "simulate", "track", "Analysis"):
        from annulus import api

        return getattr(api, name)
    raise AttributeError(f"module 'annulus' has no attribute {name!r}")
