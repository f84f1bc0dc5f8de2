"""What the diagnosis reads: the fused complex yaw and three side channels.

- ``data``: the fused ξ = α_t exp(i·phase) with its sigma (`match.DropData`), and the fused
  roll angle at the same times (a body-fixed direction turns in B as exp(-i·roll)).
- ``p``: the fused roll rate per sample (roll damping shows here first).
- ``optics``: per top camera and frame, the light-derived tilt minus the ellipse-derived one,
  as a complex number in B (deg). The annulus shows the body's true tilt; a light off the
  axis adds a body-fixed vector to the light's estimate only.
- ``cameras``: each top camera's tilt offset against the others' median, from fusion's
  consensus (`fuse.consensus`): offset, sigma, significance, excluded.
- ``aero``: the aerodynamic coefficients the fits hold, {name: (mean, sigma)}: C_D from the
  fall (`aero.measured_aero`); empty: the table's. C_Lα is measured by every fit from the
  c.g.'s swerve where the drop has a path (`xifit.clalpha_prior`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from annulus.fuse.axes import GOOD
from annulus.fuse.overhead import AXIS_HALF_S
from annulus.match.forward import DropData, drop_data
from annulus.world.registry import WORLD, Model
from annulus.world.registry import model as lookup_model

OPTICS_MIN_ALPHA_DEG = 0.5  # below this the tilt's azimuth, hence the complex tilt, is noise


@dataclass(frozen=True)
class Optics:
    """Light-minus-ellipse tilt samples, all top cameras stacked."""

    t_s: np.ndarray
    delta_deg: np.ndarray      # complex, deg
    roll_rad: np.ndarray
    camera: np.ndarray         # camera index per sample

    @property
    def n(self) -> int:
        return len(self.t_s)


@dataclass(frozen=True)
class DiagnosisInput:
    data: DropData
    roll_rad: np.ndarray                      # unwrapped fused roll at data.t_s
    p_t_s: np.ndarray
    p_rps: np.ndarray
    optics: Optics | None = None
    cameras: dict[str, dict] = field(default_factory=dict)
    light_share: np.ndarray | None = None     # the light's weight in the fused tilt, at t_s
    # each top camera's own complex tilt (deg) at its frame times, (t_s, tilt): the camera
    # channel's held-out check
    camera_tilts: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    aero: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def model(self) -> Model:
        return self.data.model


def _unwrapped_roll(t: np.ndarray, roll_deg: np.ndarray, at: np.ndarray) -> np.ndarray:
    ok = np.isfinite(roll_deg) & np.isfinite(t)
    r = np.unwrap(np.radians(roll_deg[ok]))
    return np.interp(at, t[ok], r)


def complex_tilt(alpha_deg, phase_deg) -> np.ndarray:
    return np.asarray(alpha_deg, float) * np.exp(1j * np.radians(np.asarray(phase_deg, float)))


def optics_from_tracks(tables: dict[str, pd.DataFrame]) -> Optics | None:
    """Light-minus-ellipse samples from top-camera track tables (annulus-track's columns)."""
    need = ("t_s", "alpha_light_deg", "alpha_ellipse_deg", "phase_light_deg",
            "phase_ellipse_deg", "roll_deg")
    parts = []
    for k, (_, tab) in enumerate(sorted(tables.items())):
        if not all(c in tab for c in need):
            continue
        x = tab[list(need)].to_numpy(float)
        ok = np.all(np.isfinite(x), axis=1) & (x[:, 1] > OPTICS_MIN_ALPHA_DEG) \
            & (x[:, 2] > OPTICS_MIN_ALPHA_DEG)
        if "status" in tab:
            ok &= tab["status"].to_numpy() == "ok"
        x = x[ok]
        if len(x) < 20:
            continue
        d = complex_tilt(x[:, 1], x[:, 3]) - complex_tilt(x[:, 2], x[:, 4])
        parts.append((x[:, 0], d, np.unwrap(np.radians(x[:, 5])), np.full(len(x), k)))
    if not parts:
        return None
    t, d, r, c = (np.concatenate(z) for z in zip(*parts))
    return Optics(t, d, r, c)


def camera_tilts(tables: dict[str, pd.DataFrame]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each top camera's complex tilt (deg) at its good frames, from its track table."""
    out = {}
    for prof, tab in tables.items():
        if not all(c in tab for c in ("t_s", "alpha_t_deg", "phase_deg")):
            continue
        if "status" in tab:
            tab = tab[tab.status.isin(GOOD)]
        x = tab[["t_s", "alpha_t_deg", "phase_deg"]].to_numpy(float)
        x = x[np.all(np.isfinite(x), axis=1)]
        if len(x) >= 20:
            x = x[np.argsort(x[:, 0])]
            out[prof] = (x[:, 0], complex_tilt(x[:, 1], x[:, 2]))
    return out


def light_share(tables: dict[str, pd.DataFrame], t: np.ndarray) -> np.ndarray | None:
    """The light's share of the fused tilt at times t: per camera w_L/(w_L + w_E) from the
    two estimates' per-frame sigmas, averaged over the cameras by their combined inverse variance
    (as fusion weights them). A light offset shows in the fused tilt scaled by it."""
    num = np.zeros_like(t)
    den = np.zeros_like(t)
    for tab in tables.values():
        # fusion combines each frame's unsmoothed estimates by these sigmas (fuse.axes)
        cols = next((c for c in (("sig_nl_rad", "sig_ne_rad"),
                                 ("sigma_light_deg", "sigma_ellipse_deg"))
                     if all(k in tab for k in c)), None)
        if cols is None or "t_s" not in tab:
            continue
        if "status" in tab:   # the frames fusion uses (fuse.axes.GOOD)
            tab = tab[tab.status.isin(GOOD)]
        x = tab[["t_s", *cols]].to_numpy(float)
        x = x[np.all(np.isfinite(x), axis=1) & (x[:, 1] > 0) & (x[:, 2] > 0)]
        if len(x) < 20:
            continue
        x = x[np.argsort(x[:, 0])]
        wl, we = 1 / x[:, 1] ** 2, 1 / x[:, 2] ** 2
        inside = (t >= x[0, 0]) & (t <= x[-1, 0])
        # as fusion's local fit of each camera's axis weighs the frames (+-AXIS_HALF_S, by
        # 1 / (w_L + w_E)'s inverse): the weighted running mean of the per-frame shares
        half = max(int(round(AXIS_HALF_S / np.median(np.diff(x[:, 0])))), 1)
        k = np.ones(2 * half + 1)
        wsum = np.convolve(wl + we, k, mode="same")
        share = np.interp(t, x[:, 0], np.convolve(wl, k, mode="same") / wsum)
        w = np.interp(t, x[:, 0], wl + we) * inside
        num += w * share
        den += w
    if not np.any(den > 0):
        return None
    return np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)


def from_tables(fused: pd.DataFrame, model: str | Model, tracks: dict[str, pd.DataFrame]
                | None = None, cameras: dict[str, dict] | None = None,
                data: DropData | None = None) -> DiagnosisInput:
    """A diagnosis input from a fused table (fused.csv's columns), the top cameras' track
    tables and fusion's per-camera consensus (bias.json's ``consensus`` entries); `data`: the
    table's DropData if already made (with the fall's C_D)."""
    m = lookup_model(model) if isinstance(model, str) else model
    data = DropData.from_track(fused, m) if data is None else data
    t = fused["t_s"].to_numpy(float)
    roll = _unwrapped_roll(t, fused["roll_deg"].to_numpy(float), data.t_s)
    p = fused["p_rps"].to_numpy(float)
    ok = np.isfinite(p) & np.isfinite(t)
    share = light_share(tracks or {}, data.t_s)
    if share is not None:
        share = np.where(np.isfinite(share), share, np.nanmedian(share))
    return DiagnosisInput(data, roll, t[ok], p[ok], optics_from_tracks(tracks or {}),
                          dict(cameras or {}), share, camera_tilts(tracks or {}))


def from_fused(fd, model: str | Model, density: float = WORLD.density_slug_ft3
               ) -> DiagnosisInput:
    """From fusion's `FusedDrop`: its track with the c.g.'s path and the fall's C_D, as the
    match fit has them (`match.forward.drop_data`)."""
    m = lookup_model(model) if isinstance(model, str) else model
    tops = {p: ct.table for p, ct in fd.cameras.items() if ct.spec.kind == "top"}
    cams = {p: b["consensus"] for p, b in fd.bias.items()
            if isinstance(b, dict) and isinstance(b.get("consensus"), dict)}
    return from_tables(fd.table, m, tops, cams, drop_data(fd, m, density))
