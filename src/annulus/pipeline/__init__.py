"""The pipeline, said once: a drop's stages in order (`drop`: track every clip, fuse, fit
alongside the diagnosis, write the report and the recording) and a campaign's (`campaign`:
every drop, then each model's campaign fit). The command line, the Python API and the Dask
path all call these; `stages` puts the cache around each stage and `executor` says where
its parallel work runs (docs/architecture.md)."""

from annulus.pipeline.campaign import run_campaign
from annulus.pipeline.drop import run_drop
from annulus.pipeline.result import CampaignResult, DropResult

__all__ = ["CampaignResult", "DropResult", "run_campaign", "run_drop"]
