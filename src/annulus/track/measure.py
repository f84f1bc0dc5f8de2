"""Adapter from the frame readers' FrameMeasurement to the track table's columns."""

from __future__ import annotations

import math

from annulus.track.frame import FrameMeasurement, measure_frame

_E = ("cx_px", "cy_px", "a_px", "b_px", "theta_deg")


def measurement_columns(m: FrameMeasurement) -> dict:
    d = {k: getattr(m, k) for k in _E}
    d.update({"sig_" + k: getattr(m, "sigma_" + k) for k in _E})
    d.update({"in_" + k: getattr(m, "inner_" + k) for k in _E})
    d.update({"sig_in_" + k: getattr(m, "sigma_inner_" + k) for k in _E})
    d["light_x_px"], d["light_y_px"] = m.light_x_px, m.light_y_px
    d["sig_light_px"] = math.sqrt(0.5 * (m.sigma_light_x_px**2 + m.sigma_light_y_px**2))
    d["light_saturated"] = m.light_saturated
    d["fid_deg"], d["sig_fid_deg"] = m.fiducial_deg, m.sigma_fiducial_deg
    d["edge_blur_px"] = m.edge_blur_px
    d["outer_arc_fraction"] = m.outer_arc_fraction
    return d


def measure_top(image, picture_columns, prior):
    """(columns, status, prior for the next frame) for one top-camera frame."""
    m = measure_frame(image, picture_columns, prior)
    return measurement_columns(m), m.status, (m if m.outer is not None else None)
