"""Stage cache of annulus-drop: results keyed by the content of their inputs, stored as JSON
under DIR/.cache/ (`store`), with a lossless JSON codec for the stages' objects (`codec`) and
the cached stages themselves (`stages`)."""

from annulus.cache.stages import DropStages
from annulus.cache.store import StageCache, clip_digest, code_digest, key_of

__all__ = ["DropStages", "StageCache", "clip_digest", "code_digest", "key_of"]
