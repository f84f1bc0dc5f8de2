"""A campaign: several drops, each through the drop's stages (`annulus.pipeline.drop`) into
OUT/<drop id>/, then each model's campaign fit (`annulus.match.fit_campaign`, cached) and
campaign.json, cdyn_vs_roll.png and campaign.md (`annulus.report.campaign`).

Every clip of every drop is started before any drop waits for its tracks, so the executor's
workers stay busy across drops.
"""

from __future__ import annotations

from pathlib import Path

import annulus.pipeline.executor as ex
from annulus.pipeline import drop
from annulus.pipeline.result import CampaignResult
from annulus.pipeline.stages import Stages


def analyse(manifests: list, out: Path, st: Stages, rerun: bool = False) -> CampaignResult:
    """Drops of `manifests` (read manifests) into out/<drop id>/ and the campaign in out."""
    from annulus.report.campaign import write_campaign
    from annulus.report.drop import json_text

    started = [drop.start_tracks(m, st) for m in manifests]
    results = []
    for m, tracked in zip(manifests, started):
        results.append(drop.analyse(m, out / m.id, st, tracked, rerun))
        st.say(f"annulus-drop: {m.id}: report in {out / m.id / 'report.md'}")
    doc = write_campaign(out, results, lambda datas: st.campaign(datas)(), json_text)
    return CampaignResult(tuple(results), doc, out)


def run_campaign(manifest_paths: list, out: str | Path, *, workers: int = 2,
                 cache_dir: str | Path | None = None, rerun: bool = False, client=None,
                 progress: bool = True) -> CampaignResult:
    """`analyse` with the cache in `cache_dir` (None: none) and the executor of `workers`
    and `client` (a `distributed.Client`)."""
    from annulus.cache.store import StageCache

    st = Stages(StageCache(cache_dir), ex.executor_for(workers, client), workers, progress)
    return analyse([drop.read(p) for p in manifest_paths], Path(out), st, rerun)
