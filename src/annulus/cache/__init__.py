"""Stage cache of annulus-drop: results keyed by the content of their inputs, stored as JSON
under DIR/.cache/ (`store`: the store and the keys), with a lossless JSON codec for the
stages' objects (`codec`, `diagnosis` for the diagnosis's stored form) and the wrapper that
puts the cache around a stage (`wrap.cached`). The stages live in `annulus.pipeline`."""

from annulus.cache.store import StageCache, clip_digest, code_digest, key_of
from annulus.cache.wrap import cached

__all__ = ["StageCache", "cached", "clip_digest", "code_digest", "key_of"]
