"""annulus.cache.wrap.cached: a stage behind the cache is started only on a miss, its result
stored when first asked for and found again by the same material from a fresh cache object;
material None runs it uncached; store/restore carry a result that is not stored as it is."""

from annulus.cache.store import StageCache
from annulus.cache.wrap import cached

CODE = ("errors.py",)


def _stage(calls):
    def start(x, scale=1):
        calls.append(x)
        return lambda: {"y": x * scale}
    return start


def test_a_miss_starts_the_stage_and_a_hit_does_not(tmp_path):
    calls, said = [], []
    c = StageCache(tmp_path / "cache", log=said.append)
    square = cached(c, "sq", CODE, _stage(calls), lambda x, scale=1: {"x": x, "s": scale},
                    label=lambda x, scale=1: f"x={x}")
    later = square(3, scale=2)
    assert calls == [3] and c.misses and not c.hits
    assert later() == {"y": 6} and later() == {"y": 6} and calls == [3]   # once, stored once
    again = cached(StageCache(tmp_path / "cache", log=said.append), "sq", CODE,
                   _stage(calls), lambda x, scale=1: {"x": x, "s": scale},
                   label=lambda x, scale=1: f"x={x}")
    assert again(3, scale=2)() == {"y": 6} and calls == [3]
    assert said == ["annulus-drop: sq (x=3) reused from the cache"]
    assert again(3, scale=3)() == {"y": 9} and calls == [3, 3]   # other material: a miss
    assert len(list((tmp_path / "cache" / "sq").glob("*.json"))) == 2


def test_no_material_or_no_folder_runs_uncached(tmp_path):
    calls = []
    for c, material in ((StageCache(tmp_path / "c"), lambda x: None),
                        (StageCache(None), lambda x: {"x": x})):
        stage = cached(c, "sq", CODE, _stage(calls), material)
        assert stage(2)() == {"y": 2} and stage(2)() == {"y": 2}
    assert calls == [2, 2, 2, 2]
    assert not (tmp_path / "c").exists()


def test_store_and_restore_wrap_the_stored_form(tmp_path):
    calls = []
    kw = {"store": lambda v: {"stored": v["y"]},
          "restore": lambda stored, x: {"y": stored["stored"], "restored_for": x}}
    stage = cached(StageCache(tmp_path), "sq", CODE, _stage(calls), lambda x: x, **kw)
    assert stage(5)() == {"y": 5}   # the computed result itself
    hit = cached(StageCache(tmp_path), "sq", CODE, _stage(calls), lambda x: x, **kw)(5)()
    assert hit == {"y": 5, "restored_for": 5} and calls == [5]
