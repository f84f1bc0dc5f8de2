"""Wrap named functions of modules (or classes) for the length of a `with` block: the stage
clocks of track_speed.py and scale.py."""

from __future__ import annotations

import contextlib
import importlib


@contextlib.contextmanager
def patched(targets, wrap):
    """`targets`: (label, module, class or None, names); each function is replaced by
    wrap(function, label) inside the block and put back after it."""
    undo = []
    for label, mod, cls, names in targets:
        owner = importlib.import_module(mod)
        owner = getattr(owner, cls) if cls else owner
        for n in (names,) if isinstance(names, str) else names:
            undo.append((owner, n, getattr(owner, n)))
            setattr(owner, n, wrap(getattr(owner, n), label))
    try:
        yield
    finally:
        for owner, n, f in reversed(undo):
            setattr(owner, n, f)
