"""The answer of one drop, first: the named cause(s), the C_dyn of the model that describes
the drop (the extended model's when a cause is named, else the baseline's) with its sigma,
its residual against the noise floor, and the baseline's failure when it failed.

Built from the JSON of the fit (fit.json: the baseline 6-DOF of WORLD.md, no effect) and of
the diagnosis (diagnosis.json), so the same text comes from a run's objects, from its files
and from small hand-made inputs. annulus-drop and annulus-demo print `Verdict.text()` as
their last block; report.md opens with `Verdict.markdown()`.

    Cause: periodic_forcing. C_dyn = -0.093 +- 0.005 (extended model; the baseline leaves
    56x the noise floor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# the baseline is said to fail when its residual is this many times the noise floor or more
# (the diagnosis's own bar for a model that describes the drop is near 1)
FAIL_RATIO = 1.5


@dataclass(frozen=True)
class Verdict:
    """One drop's answer (see the module docstring).

    Attributes
    ----------
    drop : str
    causes : tuple of str
        The named causes; empty when the diagnosis names none.
    model : str
        "extended" (a cause is named: the baseline extended by it) or "baseline".
    cdyn, cdyn_sigma : float
        C_dyn (per rad) of that model and its 1-sigma.
    rms_deg, noise_floor_deg : float
        That model's residual RMS and the measurement's noise floor (deg).
    baseline_ratio : float
        The baseline's residual over the noise floor.
    baseline_cdyn, baseline_cdyn_sigma : float
        The baseline fit's C_dyn (fit.json), rejected when `baseline_failed`.
    baseline_failed : bool
    baseline_why : tuple of str
        Why the baseline fails: its residual against the noise, its fit's warnings.
    """

    drop: str
    causes: tuple[str, ...]
    model: str
    cdyn: float
    cdyn_sigma: float
    rms_deg: float
    noise_floor_deg: float
    baseline_ratio: float
    baseline_cdyn: float
    baseline_cdyn_sigma: float
    baseline_failed: bool
    baseline_why: tuple[str, ...] = ()

    @property
    def ratio(self) -> float:
        """The describing model's residual over the noise floor."""
        return _ratio(self.rms_deg, self.noise_floor_deg)

    def headline(self) -> str:
        """The answer in one sentence."""
        cd = f"C_dyn = {_pm(self.cdyn, self.cdyn_sigma, 3)}"
        if self.causes:
            tail = (f"; the baseline leaves {_x(self.baseline_ratio)} the noise floor"
                    if math.isfinite(self.baseline_ratio) else "")
            return f"Cause: {', '.join(self.causes)}. {cd} (extended model{tail})."
        return (f"Cause: none named. {cd} (baseline model; its residual is "
                f"{_x(self.baseline_ratio)} the noise floor).")

    def details(self) -> list[str]:
        """What backs the headline: the residual, the rejected baseline and why."""
        out = [(f"Residual {_f(self.rms_deg, 3)} deg RMS against a noise floor of "
               f"{_f(self.noise_floor_deg, 3)} deg ({_x(self.ratio)}).")]
        if self.baseline_failed:
            # the headline already gives the baseline's residual when a cause is named
            why = "; ".join(w for w in self.baseline_why
                            if not (self.causes and w.startswith("it leaves")))
            why = why or ("the named cause describes the drop and the baseline does not"
                          if self.causes else "its residual is far above the noise")
            out.append(f"Rejected: the baseline 6-DOF (no effect), C_dyn = "
                       f"{_pm(self.baseline_cdyn, self.baseline_cdyn_sigma, 4)}: {why}.")
        return out

    def lines(self) -> list[str]:
        return [self.headline(), *self.details()]

    def text(self) -> str:
        """The console's last block."""
        return "\n".join([f"== {self.drop}: verdict ==", *self.lines()]) + "\n"

    def markdown(self) -> list[str]:
        """report.md's first section (lines)."""
        out = ["## Verdict", "", f"**{self.headline()}**", ""]
        for line in self.details():
            out += [line, ""]
        return out

    def to_json(self) -> dict:
        return {"named_causes": list(self.causes), "model": self.model,
                "C_dyn": _num(self.cdyn), "C_dyn_sigma": _num(self.cdyn_sigma),
                "rms_deg": _num(self.rms_deg), "noise_floor_deg": _num(self.noise_floor_deg),
                "rms_over_noise_floor": _num(self.ratio),
                "baseline_rms_over_noise_floor": _num(self.baseline_ratio),
                "baseline_rejected": self.baseline_failed, "headline": self.headline()}


def named_causes(diag: dict) -> tuple[str, ...]:
    """diagnosis.json's `named_causes` list when it has one, else its `named_cause`
    ("none": no cause)."""
    causes = diag.get("named_causes")
    if causes is None:
        one = diag.get("named_cause")
        causes = [] if one in (None, "none") else [one]
    return tuple(str(c) for c in causes if c not in (None, "none"))


def verdict(fit: dict, diag: dict, drop: str = "") -> Verdict:
    """The verdict from fit.json's content (`FitResult.to_json()`) and diagnosis.json's
    (`Diagnosis.to_json()`)."""
    causes = named_causes(diag)
    noise = _val(diag.get("noise_floor_deg"))
    base = diag.get("baseline") or {}
    b_rms = _val(base.get("rms_deg"), _val(fit.get("rms_deg")))
    b_ratio = _ratio(b_rms, noise)
    params = fit.get("params") or {}
    cd = params.get("C_dyn") or params.get("Cdyn") or {}   # fit.json's, or to_json()'s
    b_cd, b_sd = _val(cd.get("value")), _val(cd.get("sigma"))
    ext = diag.get("extended")
    why = []
    if math.isfinite(b_ratio) and b_ratio >= FAIL_RATIO:
        why.append(f"it leaves {_x(b_ratio)} the noise floor")
    # the fit's warnings in short (their detail is in report.md and fit.json)
    why += [str(w).split(" (")[0].split(":")[0] for w in fit.get("warnings") or ()]
    if fit.get("converged") is False and not any("converg" in w for w in why):
        why.append("the fit did not converge")
    failed = bool(causes) or bool(why)
    if causes and ext:
        return Verdict(drop, causes, "extended", _val(ext.get("C_dyn")),
                       _val(ext.get("C_dyn_sigma")), _val(ext.get("rms_deg")), noise,
                       b_ratio, b_cd, b_sd, failed, tuple(why))
    return Verdict(drop, causes, "baseline", b_cd, b_sd, b_rms, noise, b_ratio, b_cd, b_sd,
                   bool(why) or bool(causes), tuple(why))


def of_results(fit, diagnosis, drop: str = "") -> Verdict:
    """The verdict from a `match.FitResult` and a `diagnose.select.Diagnosis`."""
    return verdict(fit.to_json(), diagnosis.to_json(), drop)


def _val(v, default: float = math.nan) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


def _num(v: float):
    return v if math.isfinite(v) else None


def _ratio(a: float, b: float) -> float:
    return a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan


def _f(v: float, digits: int) -> str:
    return f"{v:.{digits}f}" if math.isfinite(v) else "n/a"


def _pm(v: float, sigma: float, least: int) -> str:
    """"v +- sigma" to at least `least` decimals and to the sigma's first significant one
    (a sigma of 6e-5 is not "0.000")."""
    d = least
    if math.isfinite(sigma) and sigma > 0:
        d = min(max(least, -math.floor(math.log10(sigma))), 8)
    return f"{_f(v, d)} +- {_f(sigma, d)}"


def _x(r: float) -> str:
    if not math.isfinite(r):
        return "n/a times"
    return f"{r:.0f}x" if r >= 10 else f"{r:.1f}x"
