"""What the pipeline returns (`annulus.pipeline.drop`, `annulus.pipeline.campaign`): each
stage's result, and the files written."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Tracked:
    """Stage 1's result for one drop: what fusion takes.

    Attributes
    ----------
    tracks : dict of str to annulus.track.run.ClipTrack
        Each clip read, by camera profile.
    clips : dict of str to Path
        Their folders, by profile.
    inputs : list of [str, dict or str]
        Per clip of the manifest (its path as written there): its track's cache material
        (`annulus.pipeline.stages.track_material`), or "missing", or "error: ..." (the
        fusion's cache key).
    notes, missing : list of str
        Why a clip was not used; the clips not used.
    """

    tracks: dict
    clips: dict
    inputs: list
    notes: list
    missing: list


@dataclass(frozen=True)
class DropResult:
    """One analysed drop: what each stage made, and the files written.

    Attributes
    ----------
    manifest : annulus.footage.manifest.Manifest
    fused : annulus.fuse.FusedDrop
        The fused track (`.table`: fused.csv) and each camera's ClipTrack (`.cameras`:
        tracks/<profile>.csv).
    data : annulus.match.DropData
        What the fit was fitted to.
    fit : annulus.match.FitResult
        The baseline fit (fit.json).
    diagnosis : annulus.diagnose.select.Diagnosis
        The discrepancy diagnosis (diagnosis.json).
    verdict : annulus.report.verdict.Verdict
        The answer (`verdict.text()`).
    speed_fps : float
        The near-terminal speed the diagnosis's body lines use.
    curves : DataFrame
        The paper's view: alpha_t against time for a bracket of C_dyn values
        (`annulus.match.bracket_curves`: t_s, alpha_t_deg, curve).
    folder : Path
        Where the files are; `paths` lists them.
    """

    manifest: object
    fused: object
    data: object
    fit: object
    diagnosis: object
    verdict: object
    speed_fps: float
    curves: object
    folder: Path
    paths: tuple[Path, ...] = ()
    clips: dict[str, Path] = field(default_factory=dict, repr=False)

    @property
    def id(self) -> str:
        return self.manifest.id

    @property
    def model(self):
        return self.manifest.model

    @property
    def nominal_roll_rps(self) -> float:
        return self.manifest.nominal_roll_rps

    @property
    def tracks(self) -> dict:
        """Each camera's track table, by profile."""
        return {p: ct.table for p, ct in self.fused.cameras.items()}


@dataclass(frozen=True)
class CampaignResult:
    """The drops' results (in the order given) and campaign.json's document."""

    drops: tuple[DropResult, ...]
    document: dict
    folder: Path
