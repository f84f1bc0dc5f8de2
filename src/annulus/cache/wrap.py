"""The cache around a stage, as `joblib.Memory.cache` wraps a function: the stage does not
know it is cached.

A wrapped stage is a *starter*: called with the stage's arguments it starts the work (on an
executor, or not at all yet) and returns a thunk that waits for the result. The wrapper
looks the result up first, by the key of what `material(*args, **kw)` says the result
depends on (with the digest of the `code` packages, `annulus.cache.store`), and stores it
when the thunk is first called; a hit starts nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from annulus.cache.store import StageCache, code_digest, key_of

Starter = Callable[..., Callable[[], Any]]


def _key(stage: str, material: Any, code: tuple[str, ...]) -> str:
    return key_of({"stage": stage, "code": code_digest(code), "material": material})


def cached(cache: StageCache, stage: str, code: tuple[str, ...], start: Starter,
           material: Callable[..., Any], store: Callable[[Any], Any] | None = None,
           restore: Callable[..., Any] | None = None,
           about: Callable[..., dict] | None = None,
           label: Callable[..., str] | None = None) -> Starter:
    """`start` behind `cache` under `stage`.

    Parameters
    ----------
    material : callable
        (the stage's arguments) -> what the result depends on (codec-ready), or None when
        it cannot be keyed (the stage then runs uncached).
    store, restore : callable, optional
        The result to its stored form, and back (``restore(stored, *args, **kw)``).
    about : callable, optional
        (the stage's arguments) -> a dict stored beside the entry.
    label : callable, optional
        (the stage's arguments) -> what the "reused" message names (a camera, a drop).
    """
    def starter(*args, **kw) -> Callable[[], Any]:
        mat = material(*args, **kw) if cache.enabled else None
        key = None if mat is None else _key(stage, mat, code)
        info = about(*args, **kw) if about is not None else {}
        if key is not None:
            hit = cache.get(stage, key)
            if hit is not None:
                name = label(*args, **kw) if label is not None else ""
                cache.log(f"annulus-drop: {stage}{f' ({name})' if name else ''} reused from "
                          "the cache")
                value = restore(hit, *args, **kw) if restore is not None else hit
                return lambda: value
        finish = start(*args, **kw)
        done: list = []

        def result():
            if not done:
                done.append(finish())
                if key is not None:
                    cache.put(stage, key, store(done[0]) if store else done[0], info)
            return done[0]
        return result
    return starter
