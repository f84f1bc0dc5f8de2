"""Adapter from the frame readers' FrameMeasurement to the track table's columns."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from annulus.track.top.frame import FrameMeasurement, measure_frame
from annulus.track.weave import background_roi, register, unweave

_E = ("cx_px", "cy_px", "a_px", "b_px", "theta_deg")


def measurement_columns(m: FrameMeasurement) -> dict:
    d = {k: getattr(m, k) for k in _E}
    d.update({"sig_" + k: getattr(m, "sigma_" + k) for k in _E})
    d.update({"in_" + k: getattr(m, "inner_" + k) for k in _E})
    d.update({"sig_in_" + k: getattr(m, "sigma_inner_" + k) for k in _E})
    d["light_x_px"], d["light_y_px"] = m.light_x_px, m.light_y_px
    d["sig_light_px"] = math.sqrt(0.5 * (m.sigma_light_x_px**2 + m.sigma_light_y_px**2))
    d["light_saturated"] = m.light_saturated
    d["light_occluded"] = m.light_occluded  # dust on the light: its sigma is widened too
    d["fid_deg"], d["sig_fid_deg"] = m.fiducial_deg, m.sigma_fiducial_deg
    d["edge_blur_px"] = m.edge_blur_px
    d["outer_arc_fraction"] = m.outer_arc_fraction
    return d


_MOVED = ("cx_px", "cy_px", "in_cx_px", "in_cy_px", "light_x_px", "light_y_px", "theta_deg",
          "in_theta_deg", "fid_deg")


def to_mean_gate(raw: pd.DataFrame, principal_point) -> pd.DataFrame:
    """A top clip's positions and angles carried to the gate's mean position.

    Each frame is registered to the clip's first frame and carried back to that frame's
    picture, which is itself weaved. The camera's calibration (its principal point) holds
    for the gate's mean position over the scan: the reference's own weave is then minus the
    mean of the weaves measured against it, and is taken out here. Without it the base
    centre carries a constant offset of up to the weave's amplitude (1.5 px). A frame whose
    weave could not be measured (the registration failed, the background hidden), or whose
    measured weave leaves its neighbours' course (`_weave_outliers`), is carried back by the
    weave interpolated from its neighbours instead: the gate moves smoothly from frame to
    frame."""
    cols = ["weave_dx_px", "weave_dy_px", "weave_deg"]
    keys = [k for k in _MOVED if k in raw]
    if not all(c in raw for c in cols) or len(keys) < len(_MOVED):
        return raw
    w = raw[cols].to_numpy(float)
    have = np.all(np.isfinite(w), axis=1)
    if have.sum() < 20:
        return raw
    fr = raw.frame.to_numpy(float)
    have &= ~_weave_outliers(fr, w, have)
    seen = np.isfinite(raw.cx_px.to_numpy(float)) | np.isfinite(raw.light_x_px.to_numpy(float))
    fix = seen & ~have
    ref = tuple(float(x) for x in -w[have].mean(axis=0))
    order = np.argsort(fr[have])
    wi = np.column_stack([np.interp(fr, fr[have][order], w[have][order, j]) for j in range(3)])
    # carried back by the weave it was measured with (none: 0), now by the interpolated one
    dw = wi - np.nan_to_num(w)
    moved = []
    for k, row in enumerate(raw[keys].itertuples(index=False)):
        c = dict(zip(keys, row))
        if fix[k]:
            c = _unweave_top(c, tuple(dw[k]), principal_point)
        moved.append(_unweave_top(c, ref, principal_point))
    out = raw.assign(**{k: [m[k] for m in moved] for k in keys},
                     sigma_gate_px=_mean_sigma(fr[have], w[have, :2]))
    out.loc[fix, cols] = wi[fix]
    return out


def _mean_sigma(frames: np.ndarray, w: np.ndarray) -> float:
    """1-sigma (px, per axis) of the weave's mean over the frames measured: the standard
    error of a mean of correlated samples, std (tau / n)^½, with tau the lag (frames) at
    which the weave's autocorrelation first falls to zero. A clip's every position carries
    this one offset; over a short scan it is a tenth of a pixel and more."""
    o = np.argsort(frames)
    x = w[o] - w[o].mean(axis=0)
    n = len(x)
    if n < 20:
        return float("nan")
    var = float(np.mean(x ** 2))
    if var <= 0:
        return 0.0
    tau = 1
    for k in range(1, n // 2):
        if float(np.mean(x[:-k] * x[k:])) / var <= 0:
            break
        tau = k + 1
    return float(np.sqrt(var / 2 * tau / n))


def _weave_outliers(frames: np.ndarray, w: np.ndarray, have: np.ndarray,
                    half: int = 5, n_sigma: float = 6.0) -> np.ndarray:
    """Frames whose measured weave (dx, dy, deg) leaves the smooth course of its neighbours'
    (running median over +-half measured frames) by more than n_sigma robust scatters: a
    registration caught by a dust speck or the model's own edge."""
    bad = np.zeros(len(w), bool)
    idx = np.flatnonzero(have)
    idx = idx[np.argsort(frames[idx])]
    if len(idx) < 2 * half + 1:
        return bad
    ws = pd.DataFrame(w[idx])
    res = (ws - ws.rolling(2 * half + 1, center=True, min_periods=3).median()).to_numpy()
    for cols, floor in (([0, 1], 0.05), ([2], 0.005)):
        r = np.sqrt(np.nansum(res[:, cols] ** 2, axis=1))
        scale = 1.4826 * np.nanmedian(r)
        bad[idx] |= r > max(n_sigma * scale, floor)
    return bad


def _unweave_top(cols: dict, shift, pp) -> dict:
    """Carry a top frame's positions and angles back to the reference picture."""
    for x, y in (("cx_px", "cy_px"), ("in_cx_px", "in_cy_px"), ("light_x_px", "light_y_px")):
        if math.isfinite(cols[x]) and math.isfinite(cols[y]):
            cols[x], cols[y] = unweave(cols[x], cols[y], shift, pp)
    for k, period in (("theta_deg", 180.0), ("in_theta_deg", 180.0), ("fid_deg", 360.0)):
        if math.isfinite(cols[k]):
            cols[k] = (cols[k] - shift[2]) % period
    return cols


def _avoid(lamp_xy, m: FrameMeasurement | None, grow: float = 0.0) -> list:
    """Boxes the weave registration keeps clear of: the release lamp and the model."""
    avoid = []
    if lamp_xy is not None:
        avoid.append((lamp_xy[0] - 15, lamp_xy[0] + 15, lamp_xy[1] - 15, lamp_xy[1] + 15))
    if m is not None and math.isfinite(m.cx_px):
        r = 1.1 * m.a_px + 12 + grow
        avoid.append((m.cx_px - r, m.cx_px + r, m.cy_px - r, m.cy_px + r))
    return avoid


def measure_top(image, picture_columns, prior, ref=None, principal_point=(524.0, 376.0),
                lamp_xy=None):
    """(columns, status, prior for the next frame) for one top-camera frame, positions
    carried back through the picture's gate weave when a reference is given.

    With a background in the reference (`weave.with_background`) the weave is registered
    first, clear of where the previous frame had the model, and the outer edge is fitted
    against the background carried through it; a frame without a prior is measured once
    to find the model, then again from that. `prior`: the last call's FrameMeasurement (or
    None), which starts this frame's edge fits.

    Each frame's weave is searched afresh (`register` without a guess). Refined from the
    previous frame's, its error is as large (0.03 px) but follows the previous frame's
    (lag-1 correlation 0.96 against 0.5): the base centre's sigma, scaled to the frame-to-
    frame scatter (`geometry.calibrate_sigma`), came out 7 times too small, and fusion's
    cross-camera check could not make that up (tests/test_sigma_calibration.py)."""
    shift, m = None, None
    if ref is not None and ref.get("background") is not None:
        if prior is None:
            m = measure_frame(image, picture_columns, None, empty=ref.get("background_small"))
        near = prior if prior is not None else (m if m.outer is not None else None)
        if near is not None:
            shift = register(image, ref, _avoid(lamp_xy, near, grow=8.0))
            if shift is not None:
                bg = (lambda box: background_roi(ref, shift, box))
                m = measure_frame(image, picture_columns, near, bg)
    if m is None:
        m = measure_frame(image, picture_columns, prior)
    cols = measurement_columns(m)
    cols.update(weave_dx_px=math.nan, weave_dy_px=math.nan, weave_deg=math.nan)
    if ref is not None and shift is None and (m.outer is not None or m.inner is not None
                                              or m.has_light):
        # (nothing measured, nothing to carry back: no weave for an empty frame)
        shift = register(image, ref, _avoid(lamp_xy, m))
    if shift is not None:
        cols["weave_dx_px"], cols["weave_dy_px"], cols["weave_deg"] = shift
        cols = _unweave_top(cols, shift, principal_point)
    return cols, m.status, (m if m.outer is not None else None)


def warm_up() -> None:
    """Measure a small drawn base twice (found, then from its prior) so that a new worker
    process loads the readers' compiled kernels before its first real frame."""
    from annulus.track.top.artificial import SHAPE, draw_base, tilted_base

    img = draw_base(tilted_base(500.0, 380.0, 120.0, 12.0, 30.0), supersample=2)
    img = (img + np.random.default_rng(0).normal(0.0, 3.0, SHAPE)).astype(np.float32)
    measure_top(img, (24, 1024), measure_top(img, (24, 1024), None)[2])
