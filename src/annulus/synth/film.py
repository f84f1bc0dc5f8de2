"""The film and the scan: film defects of WORLD.md, the margin with the timing lamp, and the
8/16-bit quantisation. A `FilmPlan` fixes one clip's defect sizes (drawn from the seed, or none,
or the top of WORLD.md's ranges) and its per-frame draws come from the seed, the camera and the
frame number alone, so any frame renders the same in any chunk, window or worker.

Order, as on the real film: lens blur -> vignetting -> gate weave (the optical picture moves
against the film; the margin does not) -> flicker (the picture's exposure gain) -> the margin
(film edge and timing lamp) -> dust and scratch on the film -> grain -> scan quantisation.

Conventions
-----------
- Gate weave: a point at (u, v) of the ideal picture appears at ``M (u, v, 1)`` with
  ``M = cv2.getRotationMatrix2D(principal point, weave_deg, 1)`` plus ``(weave_dx_px,
  weave_dy_px)`` (bilinear resampling). The shift's magnitude is at most the clip's amplitude
  (<= 1.5 px), the turn at most 0.1 deg, both sums of three slow sinusoids of the frame number
  (periods 15-120 frames). The truth table's image positions are the ideal (unweaved) ones;
  its weave columns give M for each frame.
- Grain: additive Gaussian of sigma ``grain_sigma_dn * sqrt(I / 255)`` at brightness I DN.
- Flicker: the picture's gain is ``1 + flicker * u_k`` with u_k uniform in [-1, 1] per frame.
- Vignetting: gain ``1 - vignette * (rho / rho_corner)^2`` about the principal point.
- Timing lamp: the margin box reads ``12 + 228 * overlap / exposure`` DN, overlap the time the
  frame's exposure overlaps a pulse (so 240 DN when a whole exposure falls inside a pulse); the
  rest of the margin is dark film edge at 12 DN.
- Damaged frames: ``truncated`` (the PNG file cut to 20-70 % of its bytes), ``black`` (all 0) or
  ``white`` (all full scale), as at a splice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from annulus.synth.scene import rng_for

EDGE_DN = 12.0
TIMING_LIT_DN = 240.0
DUST_DARK_DN = 15.0
DUST_BRIGHT_DN = 240.0
DAMAGE_KINDS = ("truncated", "black", "white")
_BANK_PAD = 128
_BANK_TILES = 4


@dataclass(frozen=True)
class Scratch:
    k0: int             # first film frame of the run
    k1: int             # last film frame (inclusive)
    x0_px: float        # column at k0
    drift_px: float     # column change per frame
    width_px: float
    amp_dn: float       # signed


@dataclass(frozen=True)
class FilmPlan:
    """One clip's film defects. Sizes are 0 when off."""

    mode: str
    seed: int
    camera: str
    lens_sigma_px: float = 0.0
    grain_sigma_dn: float = 0.0
    flicker: float = 0.0
    weave_px: float = 0.0
    weave_deg: float = 0.0
    weave_terms: tuple[tuple[float, float, float], ...] = ()  # (period_frames, phase, weight)
    vignette: float = 0.0
    dust_max: int = 0
    dust_always_max: bool = False
    scratch: Scratch | None = None
    damaged: tuple[tuple[int, str], ...] = ()

    def sizes(self) -> dict:
        """The defect sizes, for the truth file."""
        d = {"mode": self.mode, "lens_blur_sigma_px": self.lens_sigma_px,
             "grain_sigma_dn": self.grain_sigma_dn, "flicker": self.flicker,
             "weave_px": self.weave_px, "weave_deg": self.weave_deg,
             "vignette": self.vignette, "dust_max_per_frame": self.dust_max,
             "damaged_frames": [k for k, _ in self.damaged],
             "damaged_kinds": [kind for _, kind in self.damaged]}
        if self.scratch is not None:
            s = self.scratch
            d["scratch"] = {"first_frame": s.k0, "last_frame": s.k1, "x0_px": s.x0_px,
                            "drift_px_per_frame": s.drift_px, "width_px": s.width_px,
                            "amp_dn": s.amp_dn}
        return d

    @property
    def damaged_map(self) -> dict[int, str]:
        return dict(self.damaged)

    # ---------------------------------------------------------------- per frame

    def weave(self, k: int) -> tuple[float, float, float]:
        """(dx_px, dy_px, deg) of frame k."""
        if self.weave_px == 0.0 and self.weave_deg == 0.0:
            return 0.0, 0.0, 0.0
        vals = []
        for axis in range(3):
            terms = self.weave_terms[3 * axis:3 * axis + 3]
            wsum = sum(w for _, _, w in terms)
            vals.append(sum(w * math.sin(2 * math.pi * k / p + ph) for p, ph, w in terms) / wsum)
        dx, dy = self.weave_px * vals[0], self.weave_px * vals[1]
        m = math.hypot(dx, dy)
        if m > self.weave_px:
            dx, dy = dx * self.weave_px / m, dy * self.weave_px / m
        return dx, dy, self.weave_deg * vals[2]

    def frame_rng(self, k: int) -> np.random.Generator:
        return rng_for(self.seed, self.camera, "film", k)


def plan_film(mode: str, seed: int, camera: str, data_frames: np.ndarray,
              all_frames: np.ndarray, release_frame: int, picture_columns: tuple[int, int]
              ) -> FilmPlan:
    """Draw one clip's film defects. `data_frames` and `all_frames` are the film frame numbers
    of the full (unwindowed) data segment and of both segments; `release_frame` the frame
    exposed across t = 0 (damage keeps 3 frames clear on either side of it)."""
    if mode == "none":
        return FilmPlan("none", seed, camera)
    g = rng_for(seed, camera, "film-plan")
    mx = mode == "max"

    def pick(lo: float, hi: float) -> float:
        x = float(g.uniform(lo, hi))  # always draw, so both modes use the stream alike
        return hi if mx else x

    lens = pick(0.6, 1.2)
    grain = pick(1.5, 4.0)
    flicker = pick(0.005, 0.03)
    weave_px = pick(0.2, 1.5)
    weave_deg = pick(0.01, 0.1)
    terms = tuple((float(g.uniform(15, 120)), float(g.uniform(0, 2 * math.pi)),
                   float(g.uniform(0.3, 1.0))) for _ in range(9))
    vignette = pick(0.03, 0.15)
    dust_max = 3
    # the scratch: a run of frames inside the data segment
    frames = data_frames if len(data_frames) else all_frames
    n = len(frames)
    run = max(min(n, 10), int(round(g.uniform(0.3, 0.6) * n)))
    i0 = int(g.integers(0, max(n - run, 0) + 1))
    width = pick(1.0, 2.0)
    amp = pick(15.0, 40.0) * (1 if g.random() < 0.5 else -1)
    u0, u1 = picture_columns
    scratch = None
    if n:
        scratch = Scratch(int(frames[i0]), int(frames[min(i0 + run, n) - 1]),
                          float(g.uniform(u0 + 80, u1 - 80)), float(g.uniform(-0.2, 0.2)),
                          width, amp)
    # damaged frames
    nd = int(g.choice([0, 1, 2], p=[0.3, 0.4, 0.3]))
    if mx:
        nd = 2
    cand = np.array([k for k in all_frames if abs(int(k) - release_frame) > 3])
    nd = min(nd, len(cand))
    ks = sorted(int(k) for k in g.choice(cand, size=nd, replace=False)) if nd else []
    kinds = [DAMAGE_KINDS[int(g.integers(0, 3))] for _ in ks]
    return FilmPlan(mode, seed, camera, lens, grain, flicker, weave_px, weave_deg, terms,
                    vignette, dust_max, mx, scratch, tuple(zip(ks, kinds)))


def timing_overlap(t_open: float, t_close: float, period: float, pulse: float) -> float:
    """Seconds of [t_open, t_close] inside pulses [n period, n period + pulse], n any integer."""
    tot = 0.0
    for n in range(math.floor(t_open / period) - 1, math.floor(t_close / period) + 2):
        a, b = n * period, n * period + pulse
        tot += max(0.0, min(b, t_close) - max(a, t_open))
    return tot


class FilmProcess:
    """Applies a FilmPlan to optical pictures of one camera."""

    def __init__(self, plan: FilmPlan, width: int, height: int, principal_point: tuple,
                 picture_columns: tuple[int, int], timing_box: tuple[int, int, int, int],
                 bit_depth: int = 8, vignette_after_weave: bool = False):
        self.plan = plan
        self.vignette_after_weave = vignette_after_weave  # vignetting fixed to the scan
        self.w, self.h = width, height
        self.pp = (float(principal_point[0]), float(principal_point[1]))
        self.u0, self.u1 = picture_columns
        self.box = timing_box
        self.bit_depth = bit_depth
        self._vmap = None
        if plan.vignette > 0:
            u = np.arange(width) - self.pp[0]
            v = np.arange(height) - self.pp[1]
            rho2 = u[None, :] ** 2 + v[:, None] ** 2
            corners = [(self.u0 - self.pp[0]) ** 2, (self.u1 - 1 - self.pp[0]) ** 2]
            rc2 = max(corners) + max(self.pp[1] ** 2, (height - 1 - self.pp[1]) ** 2)
            self._vmap = (1.0 - plan.vignette * rho2 / rc2).astype(np.float32)
        self._bank = None

    def _grain_bank(self) -> np.ndarray:
        if self._bank is None:
            g = rng_for(self.plan.seed, self.plan.camera, "grain-bank")
            self._bank = g.standard_normal(
                (_BANK_TILES, self.h + _BANK_PAD, self.w + _BANK_PAD), dtype=np.float32)
        return self._bank

    def gain(self, k: int) -> float:
        if self.plan.flicker == 0.0:
            return 1.0
        return 1.0 + self.plan.flicker * float(self.plan.frame_rng(k).uniform(-1, 1))

    def develop(self, optical: np.ndarray, k: int, timing_frac: float) -> np.ndarray:
        """Frame k's scan (uint8 or uint16) from its optical picture (float32 DN)."""
        p = self.plan
        g = p.frame_rng(k)
        gain = 1.0 + p.flicker * float(g.uniform(-1, 1)) if p.flicker else 1.0
        img = optical
        if p.lens_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), p.lens_sigma_px, borderType=cv2.BORDER_REFLECT)
        if self._vmap is not None and not self.vignette_after_weave:
            img = img * self._vmap
        dx, dy, deg = p.weave(k)
        if dx or dy or deg:
            M = cv2.getRotationMatrix2D(self.pp, deg, 1.0)
            M[0, 2] += dx
            M[1, 2] += dy
            img = cv2.warpAffine(img, M, (self.w, self.h), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REFLECT)
        if self._vmap is not None and self.vignette_after_weave:
            img = img * self._vmap
        if img is optical:
            img = img.copy()
        if gain != 1.0:
            img *= np.float32(gain)
        # margin: film edge and the timing lamp
        img[:, :self.u0] = EDGE_DN
        img[:, self.u1:] = EDGE_DN
        x0, y0, x1, y1 = self.box
        img[y0:y1, x0:x1] = EDGE_DN + (TIMING_LIT_DN - EDGE_DN) * timing_frac
        # dust: up to dust_max specks, radius 1-4 px, dark or bright, this frame only
        if p.dust_max:
            nd = p.dust_max if p.dust_always_max else int(
                g.choice(4, p=[0.55, 0.25, 0.13, 0.07]))
            for _ in range(nd):
                self._speck(img, g)
        if p.scratch is not None and p.scratch.k0 <= k <= p.scratch.k1:
            self._scratch(img, k)
        if p.grain_sigma_dn > 0:
            bank = self._grain_bank()
            t = int(g.integers(0, _BANK_TILES))
            oy, ox = int(g.integers(0, _BANK_PAD)), int(g.integers(0, _BANK_PAD))
            noise = bank[t, oy:oy + self.h, ox:ox + self.w]
            flip = int(g.integers(0, 4))
            if flip & 1:
                noise = noise[::-1]
            if flip & 2:
                noise = noise[:, ::-1]
            s = np.sqrt(np.maximum(img, 0.0) * np.float32(1.0 / 255.0))
            img += np.float32(p.grain_sigma_dn) * s * noise
        return self.quantize(img)

    def quantize(self, img: np.ndarray) -> np.ndarray:
        if self.bit_depth == 16:
            return np.clip(np.rint(img * 257.0), 0, 65535).astype(np.uint16)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    def damaged_image(self, kind: str) -> np.ndarray:
        full = 65535 if self.bit_depth == 16 else 255
        dt = np.uint16 if self.bit_depth == 16 else np.uint8
        return np.full((self.h, self.w), 0 if kind == "black" else full, dt)

    def _speck(self, img: np.ndarray, g: np.random.Generator) -> None:
        x = float(g.uniform(self.u0 + 4, self.u1 - 4))
        y = float(g.uniform(4, self.h - 4))
        r = float(g.uniform(1.0, 4.0))
        q = float(g.uniform(0.5, 1.0))      # axis ratio
        ang = float(g.uniform(0, math.pi))
        level = DUST_DARK_DN if g.random() < 0.5 else DUST_BRIGHT_DN
        opacity = 1.0 if self.plan.dust_always_max else float(g.uniform(0.6, 1.0))
        u0, u1 = max(int(x - r - 2), 0), min(int(x + r + 3), self.w)
        v0, v1 = max(int(y - r - 2), 0), min(int(y + r + 3), self.h)
        uu, vv = np.meshgrid(np.arange(u0, u1) - x, np.arange(v0, v1) - y)
        c, s = math.cos(ang), math.sin(ang)
        a = uu * c + vv * s
        b = (-uu * s + vv * c) / q
        dist = np.sqrt(a * a + b * b) - r  # ~ px outside the speck's edge
        cov = np.clip(0.5 - dist, 0.0, 1.0) * opacity
        patch = img[v0:v1, u0:u1]
        patch += (cov * (level - patch)).astype(np.float32)

    def _scratch(self, img: np.ndarray, k: int) -> None:
        s = self.plan.scratch
        x = s.x0_px + s.drift_px * (k - s.k0)
        lo, hi = x - 0.5 * s.width_px, x + 0.5 * s.width_px
        for u in range(int(math.floor(lo - 0.5)), int(math.ceil(hi + 0.5)) + 1):
            if not self.u0 <= u < self.u1:
                continue
            cover = max(0.0, min(hi, u + 0.5) - max(lo, u - 0.5))
            if cover > 0:
                img[:, u] += np.float32(s.amp_dn * cover)
