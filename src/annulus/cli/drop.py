"""annulus-drop: from footage to report in one command.

    annulus-drop MANIFEST.toml [MORE.toml ...] --out DIR [--rerun] [--workers N]
                 [--no-cache] [--scheduler ADDRESS]

For each drop: track every clip, fuse, fit the 6-DOF, and write tracks/<profile>.csv,
fused.csv, bias.json, fit.json, report.md with figures (and drop.rrd with --rerun). With one
manifest the files go straight into DIR; with several, each drop into DIR/<drop id>/, plus
the campaign (`annulus.report.campaign`): campaign.json (each model's campaign fit, C_dyn
against roll rate), cdyn_vs_roll.png and campaign.md.

Finished stages are kept in DIR/.cache (`annulus.cache`: keyed by the content of the clips
and the code) and reused on a re-run, so an interrupted run loses nothing finished;
--no-cache runs everything again.

With --scheduler, the work runs on that Dask cluster (`annulus.cluster`): every clip of
every drop split into runs of frames, and the fits; the results are those of a local run.
The stages themselves are `annulus.pipeline`'s.
"""

from __future__ import annotations

import sys
from pathlib import Path

from annulus.cli.common import cap_workers, guarded, make_parser
from annulus.errors import InputError
from annulus.footage.safe_io import check_drop_outputs, file_status, input_path


def _manifests(paths: list[str]) -> list[Path]:
    """The manifests, read and checked before any work: two clips of one camera, or two
    drops of one id in a campaign, would collide."""
    from annulus.footage.manifest import check_profiles, read_manifest

    ids: dict[str, Path] = {}
    for mf in map(Path, paths):
        if file_status(mf) is None:  # (a FIFO or a device: load_toml says so, never opens it)
            raise InputError("manifest not found", mf)
        man = read_manifest(mf, check_clips=False)
        check_profiles(man)
        if man.id in ids and len(paths) > 1:
            raise InputError(f"drop id {man.id!r} also in {ids[man.id]}", mf, field="drop.id")
        ids[man.id] = mf
    return list(ids.values())


@guarded("annulus-drop")
def main(argv: list[str] | None = None) -> int:
    p = make_parser("annulus-drop", __doc__.split("\n\n")[0],
                    "annulus-drop out/demo/manifest.toml --out out/demo/results --rerun")
    p.add_argument("manifests", nargs="+", help="drop manifest(s)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--rerun", action="store_true", help="write drop.rrd")
    p.add_argument("--workers", type=int, default=2, help="worker processes")
    p.add_argument("--no-cache", action="store_true",
                   help="run every stage (else: reuse finished ones from DIR/.cache)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on this Dask scheduler (e.g. tcp://host:8786); none: local "
                        "processes")
    a = p.parse_args(argv)
    a.workers = cap_workers(a.workers)
    out = input_path(a.out, "--out")
    manifests = _manifests(a.manifests)
    check_drop_outputs(out, manifests)
    client = None
    if a.scheduler is not None:
        from annulus.cluster import connect

        print(f"annulus-drop: connecting to the Dask scheduler at {a.scheduler}",
              file=sys.stderr)
        client = connect(a.scheduler)
    try:
        results = _run(a, manifests, out, client)
    finally:
        if client is not None:
            client.close()
    print(f"report: {out}")
    for r in results:  # the answer last
        print()
        print(r.verdict.text(), end="")
    return 0


def _run(a, manifests: list[Path], out: Path, client) -> tuple:
    from annulus.pipeline import run_campaign, run_drop

    how = {"workers": a.workers, "cache_dir": None if a.no_cache else out / ".cache",
           "rerun": a.rerun, "client": client, "progress": True}
    if len(manifests) == 1:
        r = run_drop(manifests[0], out, **how)
        print(f"annulus-drop: {r.id}: report in {out / 'report.md'}", file=sys.stderr)
        return (r,)
    camp = run_campaign(manifests, out, **how)
    print(f"annulus-drop: campaign of {len(camp.drops)} drops: {out / 'campaign.md'}",
          file=sys.stderr)
    return camp.drops
