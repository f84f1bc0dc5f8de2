"""One side-camera frame to the track table's columns: the silhouette, carried back through
the picture's gate weave."""

from __future__ import annotations

import math

from annulus.track.side.silhouette import measure_silhouette
from annulus.track.weave import register, unweave


def measure_side(image, picture_columns, ref, principal_point, guess=None):
    """(columns, status) for one side-camera frame: the silhouette (`annulus.track.side.silhouette`),
    its centroid carried back through the picture's gate weave when a reference is given
    (`annulus.track.weave`; `guess`: the frame before's weave, where the search starts);
    the raw centroid stays in cu_raw_px, cv_raw_px."""
    s = measure_silhouette(image, picture_columns)
    cols = s.columns()
    status = cols.pop("status")
    cols.update(cu_raw_px=s.cu_px, cv_raw_px=s.cv_px, weave_dx_px=math.nan,
                weave_dy_px=math.nan, weave_deg=math.nan)
    if status in ("ok", "partial") and ref is not None:
        box = (s.left_u_px - 12, s.right_u_px + 12, s.top_v_px - 12, s.bottom_v_px + 12)
        shift = register(image, ref, box, guess)
        if shift is not None:
            cols["weave_dx_px"], cols["weave_dy_px"], cols["weave_deg"] = shift
            cols["cu_px"], cols["cv_px"] = unweave(s.cu_px, s.cv_px, shift, principal_point)
    return cols, status
