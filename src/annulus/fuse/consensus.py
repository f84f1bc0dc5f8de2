"""Checking the overhead cameras against each other, and combining them.

A camera whose real pose differs from its sidecar sees the whole scene turned: every axis it
reports is rotated by about that angle, which for these nearly straight-down views shifts the
complex yaw by a constant vector (a turn about the line of sight rotates it instead). So each
camera's tilt history on the common grid is compared with the median of the others, and the
difference fitted as d(t) = m + eps J a_ref(t) (m: constant offset, eps: turn about the
vertical, J: a quarter turn). The standard errors come from 0.5-s block means of the
residuals, so slow common errors are not mistaken for information. The camera with the most
significant offset above `MIN_BIAS_DEG` is excluded and the check repeated on the rest; with
two cameras left a disagreement is reported but neither can be singled out.

The remaining cameras are combined at each grid time by inverse variance, dropping a camera
whose value lies more than `REJECT_SIGMA` of the combination's error from the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_BIAS_DEG = 0.15
MIN_SIGNIFICANCE = 5.0
BLOCK_S = 0.5
REJECT_SIGMA = 4.0
# the least a camera's stated sigmas are scaled by in `hat_variances` (k^2): their
# frame-to-frame scatter is a floor (a block's pair differences are too few to go below it)
K2_MIN = 1.0


@dataclass(frozen=True)
class CameraBias:
    """One camera against the others' median, on the grid. Angles in degrees."""

    profile: str
    n_grid: int
    offset_deg: float          # |m|, the constant shift of its tilt (complex yaw)
    offset_az_deg: float       # direction of m in B, from +x toward +y
    sigma_offset_deg: float
    significance: float        # |m| / sigma
    turn_deg: float            # eps, turn about the vertical
    sigma_turn_deg: float
    alpha_bias_deg: float      # mean of its alpha_t minus the others' (nearly 0 for a shift)
    alpha_rms_diff_deg: float  # RMS of that difference
    excluded: bool
    reason: str

    def as_dict(self) -> dict:
        return {k: (round(v, 5) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def _median_of(stack: np.ndarray) -> np.ndarray:
    """Per-time median over cameras (axis 0) of (n_cam, n, 2), NaNs ignored."""
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmedian(stack, axis=0)


def compare(profile: str, t: np.ndarray, a: np.ndarray, ref: np.ndarray) -> CameraBias | None:
    """Fit d = a - ref = m + eps J ref over the grid times where both are finite."""
    ok = np.all(np.isfinite(a), 1) & np.all(np.isfinite(ref), 1)
    if ok.sum() < 20:
        return None
    tt, d, rr = t[ok], a[ok] - ref[ok], ref[ok]
    Jr = np.column_stack([-rr[:, 1], rr[:, 0]])
    n = len(tt)
    A = np.zeros((2 * n, 3))
    A[0::2, 0], A[1::2, 1] = 1.0, 1.0
    A[0::2, 2], A[1::2, 2] = Jr[:, 0], Jr[:, 1]
    c, *_ = np.linalg.lstsq(A, d.reshape(-1), rcond=None)
    m, eps = c[:2], float(c[2])
    # standard errors from 0.5-s blocks: block means of the offset, block fits of the turn
    blk = np.floor((tt - tt[0]) / BLOCK_S).astype(int)
    e_m, e_t = [], []
    for k in np.unique(blk):
        s_ = blk == k
        e_m.append((d[s_] - eps * Jr[s_]).mean(0))
        q = float((Jr[s_] ** 2).sum())
        if q > 0:
            e_t.append(float(((d[s_] - m) * Jr[s_]).sum()) / q)
    e_m, e_t = np.array(e_m), np.array(e_t)
    nb = len(e_m)
    mag = float(np.hypot(*m))
    if nb >= 3:
        cov = np.cov(e_m.T) / nb
        u = m / mag if mag > 0 else np.array([1.0, 0.0])
        sig_m = math.sqrt(max(float(u @ cov @ u), 1e-18))
        sig_e = float(np.std(e_t, ddof=1) / math.sqrt(len(e_t))) if len(e_t) >= 3 else math.nan
    else:  # under 1.5 s of overlap: one error per half second, from the scatter itself
        n_eff = max((tt[-1] - tt[0]) / BLOCK_S, 1.0)
        sig_m = float(np.sqrt(np.mean(np.var(d, axis=0))) / math.sqrt(n_eff))
        sig_e = math.nan
    alpha_c = np.degrees(np.arctan(np.hypot(*a[ok].T)))
    alpha_r = np.degrees(np.arctan(np.hypot(*rr.T)))
    da = alpha_c - alpha_r
    return CameraBias(profile, int(n), math.degrees(mag), math.degrees(math.atan2(m[1], m[0])),
                      math.degrees(sig_m), mag / sig_m if sig_m > 0 else math.inf,
                      math.degrees(eps), math.degrees(sig_e), float(da.mean()),
                      float(np.sqrt(np.mean(da ** 2))), False, "")


def check_cameras(t: np.ndarray, tilts: dict[str, np.ndarray]) -> tuple[list[str],
                                                                       dict[str, CameraBias]]:
    """Which cameras to use: repeatedly exclude the most significant offset camera.

    Returns (cameras kept, bias per camera as last measured against the kept others)."""
    active = [c for c, a in tilts.items() if np.isfinite(a).any()]
    excluded: dict[str, CameraBias] = {}
    while True:
        report = {}
        for c in active:
            others = [o for o in active if o != c]
            if not others:
                continue
            ref = _median_of(np.stack([tilts[o] for o in others]))
            b = compare(c, t, tilts[c], ref)
            if b is not None:
                report[c] = b
        bad = [b for b in report.values()
               if b.offset_deg > MIN_BIAS_DEG and b.significance > MIN_SIGNIFICANCE]
        if not bad or len(active) < 3:
            for b in bad:
                report[b.profile] = _replace(b, reason="disagrees with the only other camera: "
                                                       "cannot tell which is off")
            break
        worst = max(bad, key=lambda b: b.significance)
        excluded[worst.profile] = _replace(
            worst, excluded=True, reason=f"tilt offset {worst.offset_deg:.2f} deg "
                                         f"({worst.significance:.0f} sigma) against the others")
        active.remove(worst.profile)
    report.update(excluded)
    return active, report


def _replace(b: CameraBias, **kw) -> CameraBias:
    from dataclasses import replace

    return replace(b, **kw)


def _mean_finite(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else 0.0


def error_scales(t: np.ndarray, values: dict[str, np.ndarray], sigmas: dict[str, np.ndarray],
                 block_s: float = 1.0) -> dict[str, np.ndarray]:
    """Each camera's total error on the grid, stated sigma plus what the cameras' mutual
    differences show (a three-cornered hat per block: the mean square of a - b over a block
    is v_a + v_b, solved for v >= 0 by least squares over all pairs).

    The stated sigmas describe frame-to-frame noise; slowly varying errors (the view's
    geometry, blur at long range) show only against the other cameras. Where a camera has
    no partner (a block it sees alone), its sigma takes the median of the factors its
    blocks with partners gave: its slow error is taken to persist where nothing can check
    it. Returns sigma (n,)."""
    from scipy.optimize import nnls

    cams = list(values)
    out = {c: np.array(sigmas[c], float) for c in cams}
    if len(cams) < 2:
        return out
    blk = np.floor((t - t[0]) / block_s).astype(int)
    factors: dict[str, list[float]] = {c: [] for c in cams}
    alone = []
    for k in np.unique(blk):
        sel = blk == k
        rows, rhs = [], []
        for i in range(len(cams)):
            for j in range(i + 1, len(cams)):
                d = values[cams[i]][sel] - values[cams[j]][sel]
                ok = np.all(np.isfinite(d), axis=1)
                if ok.sum() < 20:
                    continue
                r = np.zeros(len(cams))
                r[i] = r[j] = 1.0
                rows.append(r)
                rhs.append(float(np.mean(d[ok] ** 2)))  # per component
        if not rows:
            alone.append(sel)
            continue
        M, b = np.array(rows), np.array(rhs)
        seen = M.any(axis=0)
        if len(cams) >= 3 and seen.sum() >= 3:
            v, _ = nnls(M[:, seen], b)
            var = np.zeros(len(cams))
            var[seen] = v
        else:  # two cameras: share the difference in proportion to the stated variances
            var = np.zeros(len(cams))
            s2 = np.array([_mean_finite(sigmas[c][sel] ** 2) for c in cams])
            for r, bb in zip(M, b):
                i, j = np.flatnonzero(r)
                tot = s2[i] + s2[j]
                var[i] += bb * s2[i] / tot if tot > 0 else bb / 2
                var[j] += bb * s2[j] / tot if tot > 0 else bb / 2
        for i, c in enumerate(cams):
            st = sigmas[c][sel]
            m2 = _mean_finite(st ** 2)
            extra = max(var[i] - m2, 0.0)
            out[c][sel] = np.sqrt(st ** 2 + extra)
            if M[:, i].any() and m2 > 0:
                factors[c].append(math.sqrt((m2 + extra) / m2))
    for sel in alone:
        for c in cams:
            if factors[c]:
                out[c][sel] = sigmas[c][sel] * float(np.median(factors[c]))
    return out


def hat_variances(t: np.ndarray, values: dict[str, np.ndarray], sigmas: dict[str, np.ndarray],
                  block_s: float = 1.0, across=None) -> dict[str, tuple[float, float]]:
    """Each camera's error variance as a k^2 s^2 + c^2 on its stated sigmas s, from all
    blocks at once: a three-cornered hat (the mean square of a - b over a block is the sum
    of their variances there) solved by least squares over every block and pair, each
    equation scaled by its size, for k^2 >= K2_MIN and c >= 0. k carries an error that grows as the
    stated sigma does (with range), c one that does not (a floor, such as the light's shape
    against the pixel grid). Slow errors leave few independent samples in a block, so a
    solution per block would scatter; two numbers per camera over the drop do not. With two
    cameras the pair's sum is shared in proportion to their stated variances (k alone).
    `across(a, b)`, if given, returns per time the unit direction (n, k) along which the
    pair's difference is compared (one component), for a pair that shares an error in the
    others. Returns {camera: (k, c)}; cameras without a block in common get (1, 0)."""
    from scipy.optimize import nnls

    cams = list(values)
    n = len(cams)
    blk = np.floor((t - t[0]) / block_s).astype(int)
    rows, rhs = [], []
    dirs = {}
    if across is not None:
        dirs = {(i, j): across(cams[i], cams[j]) for i in range(n) for j in range(i + 1, n)}
    for b_ in np.unique(blk):
        sel = blk == b_
        for i in range(n):
            for j in range(i + 1, n):
                d = values[cams[i]][sel] - values[cams[j]][sel]
                if dirs:
                    d = np.einsum("ij,ij->i", d, dirs[i, j][sel])[:, None]
                ok = np.all(np.isfinite(d), axis=1)
                if ok.sum() < 20:
                    continue
                r = np.zeros(2 * n)
                r[i] = _mean_finite(sigmas[cams[i]][sel][ok] ** 2)
                r[j] = _mean_finite(sigmas[cams[j]][sel][ok] ** 2)
                r[n + i] = r[n + j] = 1.0
                w = r[:n].sum()
                if not w > 0:
                    continue
                rows.append(r / w)
                rhs.append(float(np.mean(d[ok] ** 2)) / w)
    out = {c: (1.0, 0.0) for c in cams}
    if not rows:
        return out
    M, b = np.array(rows), np.array(rhs)
    seen = M[:, :n].any(axis=0)
    if seen.sum() >= 3:
        cols = np.concatenate([seen, seen])
        # k^2 = K2_MIN + e, e >= 0
        x, _ = nnls(M[:, cols], b - K2_MIN * M[:, :n].sum(1))
        m = int(seen.sum())
        for q, c in enumerate(np.array(cams)[seen]):
            out[c] = (float(np.sqrt(K2_MIN + x[q])), float(np.sqrt(x[m + q])))
    else:
        k2 = max(float(b.sum() / M[:, :n].sum()), K2_MIN)
        for c in np.array(cams)[seen]:
            out[c] = (float(np.sqrt(k2)), 0.0)
    return out


def combine(values: dict[str, np.ndarray], sigmas: dict[str, np.ndarray]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse-variance combination per grid time of (n, k) values with (n,) sigmas, with
    robust rejection: while three or more cameras are in, the one farthest from the others'
    combination is dropped if it lies beyond REJECT_SIGMA of both errors.
    Returns (combined (n, k), sigma (n,), number used (n,))."""
    cams = list(values)
    V = np.nan_to_num(np.stack([values[c] for c in cams]))      # (m, n, k)
    S = np.stack([sigmas[c] for c in cams])                     # (m, n)
    ok = np.all(np.isfinite(np.stack([values[c] for c in cams])), axis=2) & np.isfinite(S) \
        & (S > 0)
    S = np.where(ok, S, 1.0)
    idx = np.arange(V.shape[1])
    for _ in range(max(len(cams) - 2, 0)):
        W = np.where(ok, 1.0 / S ** 2, 0.0)
        sw = W.sum(0)
        tot = np.einsum("mn,mnk->nk", W, V)
        z = np.zeros(ok.shape)
        for i in range(len(cams)):
            w_o = sw - W[i]
            with np.errstate(invalid="ignore", divide="ignore"):
                m_o = (tot - W[i][:, None] * V[i]) / w_o[:, None]
                z[i] = np.linalg.norm(V[i] - m_o, axis=1) / np.sqrt(S[i] ** 2 + 1.0 / w_o)
        z = np.where(ok & (ok.sum(0) >= 3), np.nan_to_num(z), 0.0)
        worst = np.argmax(z, axis=0)
        drop = z[worst, idx] > REJECT_SIGMA
        if not drop.any():
            break
        ok[worst[drop], idx[drop]] = False
    W = np.where(ok, 1.0 / S ** 2, 0.0)
    sw = W.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.einsum("mn,mnk->nk", W, V) / sw[:, None]
        sig = 1.0 / np.sqrt(sw)
    mean[sw == 0] = np.nan
    sig[sw == 0] = np.nan
    return mean, sig, ok.sum(0)
