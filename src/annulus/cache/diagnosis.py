"""The diagnosis stage's stored form: a `Diagnosis` with each fit's extension by its name
(an Extension holds the simulator's setter, a function, which a JSON entry cannot carry) and
without its input (the stage's key is the input, so the caller has it)."""

from __future__ import annotations

from dataclasses import replace

from annulus.diagnose.extensions import extension
from annulus.diagnose.select import Candidate, Diagnosis, Step
from annulus.diagnose.xifit import XiFit


def _fit(f: XiFit | None, ext) -> XiFit | None:
    return None if f is None else replace(f, ext=ext(f.ext))


def _cand(c: Candidate | None, ext) -> Candidate | None:
    return None if c is None else replace(c, fit=_fit(c.fit, ext))


def _step(s: Step, ext) -> Step:
    return replace(s, cause=_cand(s.cause, ext), before=_fit(s.before, ext))


def _map(d: Diagnosis, ext, inp) -> Diagnosis:
    return replace(d, baseline=_fit(d.baseline, ext), extended=_cand(d.extended, ext),
                   candidates=tuple(_cand(c, ext) for c in d.candidates),
                   steps=tuple(_step(s, ext) for s in d.steps),
                   second_candidates=tuple(_cand(c, ext) for c in d.second_candidates),
                   input=inp)


def storable(d: Diagnosis) -> Diagnosis:
    """`d` ready for the codec."""
    return _map(d, lambda e: e.effect, None)


def restore(d: Diagnosis, inp) -> Diagnosis:
    """The Diagnosis `storable` made, with its extensions and its input `inp` back."""
    return _map(d, extension, inp)
