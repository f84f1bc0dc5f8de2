"""Per-frame image measurement of the model's base: locate the annulus, fit its outer and inner
edges to subpixel accuracy, centroid the light and read the roll fiducial.

Pixel convention everywhere in this package: (x, y) = (column, row) with the origin at the
centre of pixel (0, 0) (OpenCV's convention), y pointing down. Entry point:
`annulus.track.top.frame.measure_frame`; `annulus.track.top.artificial` draws test images of known
geometry.
"""

import sys as _sys
import types as _types


class _TrackModule(_types.ModuleType):
    """`annulus.track(clip, camera=...)` is the Python API's `annulus.api.track` although
    `annulus.track` is also this package (importing it makes it the attribute)."""

    def __call__(self, clip, camera=None, **kw):
        from annulus.api import track

        return track(clip, camera, **kw)


_sys.modules[__name__].__class__ = _TrackModule
