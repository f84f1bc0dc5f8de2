"""Per-frame image measurement of the model's base: locate the annulus, fit its outer and inner
edges to subpixel accuracy, centroid the light and read the roll fiducial.

Pixel convention everywhere in this package: (x, y) = (column, row) with the origin at the
centre of pixel (0, 0) (OpenCV's convention), y pointing down. Entry point:
`annulus.track.frame.measure_frame`; `annulus.track.artificial` draws test images of known
geometry.
"""
