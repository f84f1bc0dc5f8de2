"""The paper's campaign in one command: render the 13 drops of Jaffe (1971) whose footage is
missing, then run annulus-drop on all 13 manifests.

    python pipelines/paper/run.py [--out out/paper] [--workers 2] [--cameras LIST]
                                  [--window T0:T1] [--drops drop15,drop23] [--rerun]

Footage goes to OUT/footage/<drop id>/ (annulus-synth; a drop whose manifest is there, rendered
with the same description, cameras and window, is not rendered again; a drop's own window in
campaign.toml wins over --window), the analysis to
OUT/results/ (annulus-drop: one folder per drop, campaign.json, cdyn_vs_roll.png,
campaign.md; its stage cache in OUT/results/.cache makes a re-run after an interruption pick
up where it stopped). OUT/results/paper_comparison.md sets the fitted C_dyn beside the
paper's and the descriptions' true values.

The whole campaign (six cameras, whole drops) renders in about 3 minutes a drop and analyses
in 1-2 more on two workers: about an hour. `--cameras mitchel10,milliken6 --window 2:8` is
a quicker look (two top cameras, speed and distance from their ranges).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
try:
    import annulus  # noqa: F401
except ImportError:  # run from a checkout without pip install -e .
    sys.path.insert(0, str(HERE.parents[1] / "src"))


def load_campaign(path: Path = HERE / "campaign.toml") -> list[dict]:
    with open(path, "rb") as f:
        drops = tomllib.load(f)["drop"]
    for d in drops:
        d["path"] = path.parent / d["description"]
    return drops


def _window(own: list[float] | None, given: tuple[float, float] | None):
    """The drop's own window (campaign.toml: what the paper could read) or else the one given
    on the command line."""
    return (float(own[0]), float(own[1])) if own is not None else given


def render(desc: Path, folder: Path, cameras: str | None, window, workers: int) -> Path:
    """Render the drop into folder unless the same render is there; returns the manifest."""
    from annulus.cli.synth import main as synth

    stamp = {"description_sha256": hashlib.sha256(desc.read_bytes()).hexdigest(),
             "cameras": cameras, "window": list(window) if window else None}
    manifest, stamp_file = folder / "manifest.toml", folder / "render.json"
    if manifest.is_file():
        old = json.loads(stamp_file.read_text()) if stamp_file.is_file() else None
        if old == stamp:
            print(f"run.py: {folder.name}: footage found", file=sys.stderr)
            return manifest
        raise SystemExit(f"run.py: {folder} holds a different render ({old} against {stamp}): "
                         "remove it or choose another --out")
    args = [str(desc), "--out", str(folder), "--workers", str(workers)]
    if cameras:
        args += ["--cameras", cameras]
    if window:
        args += ["--window", f"{window[0]}:{window[1]}"]
    print(f"run.py: rendering {desc.name} to {folder}", file=sys.stderr)
    if synth(args) != 0:
        raise SystemExit(f"run.py: rendering {desc} failed")
    from annulus.footage.atomic import write_text

    write_text(stamp_file, json.dumps(stamp, indent=2) + "\n")
    return manifest


def comparison(drops: list[dict], results: Path) -> str:
    """Markdown table: the paper's C_dyn, the fit's, and the description's (the truth)."""
    from annulus.synth.description import load_description

    doc = json.loads((results / "campaign.json").read_text())
    fitted = {r["drop"]: r for r in doc["cdyn_vs_roll"]}
    intro = ("C_dyn per drop: the paper's reading (by eye, C_Lalpha at the table value), this "
             "analysis's single-drop fit and the same with C_Lalpha held at the table value, "
             "and the rendered truth with its effect (the descriptions in pipelines/paper/).")
    head = ("| drop | fig. | model | p (rps) | paper | fit | fit, C_Lalpha at table | truth | "
            "effect |")
    lines = ["# The paper's campaign against Jaffe (1971)", "", intro, "", head,
             "|---|---|---|---|---|---|---|---|---|"]
    for d in drops:
        desc = load_description(d["path"])
        r = fitted.get(desc.id)
        fit = f"{r['C_dyn']:.3f} +- {r['sigma']:.3f}" if r else "not analysed"
        cond = (f"{r['C_dyn_given_C_Lalpha']['value']:.3f}" if r else "")
        eff = desc.effect + (" " + ", ".join(f"{k} {v:g}" for k, v in desc.params.items())
                             if desc.params else "")
        pr = f"{r['p_rps']:.3f}" if r else f"{desc.roll_rps:.2f} (true)"
        lines.append(f"| {desc.id} | {d['figure']} | {desc.model.id} | {pr} | {d['paper']} | "
                     f"{fit} | {cond} | {desc.Cdyn:.3f} | {eff} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/paper")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--cameras", help="comma-separated profiles (default: all six)")
    p.add_argument("--window", help="T0:T1, render only this part of each data segment")
    p.add_argument("--drops", help="comma-separated drop ids (default: all 13)")
    p.add_argument("--rerun", action="store_true", help="also write each drop's drop.rrd")
    a = p.parse_args(argv)
    from annulus.cli.drop import main as drop
    from annulus.cli.synth import parse_window
    from annulus.synth.description import load_description

    given = parse_window(a.window) if a.window else None
    drops = load_campaign()
    if a.drops:
        want = {s.strip() for s in a.drops.split(",") if s.strip()}
        drops = [d for d in drops if load_description(d["path"]).id in want]
        if not drops:
            raise SystemExit(f"run.py: none of {sorted(want)} in the campaign")
    out = Path(a.out)
    manifests = []
    for d in drops:
        did = load_description(d["path"]).id
        manifests.append(render(d["path"], out / "footage" / did, a.cameras,
                                _window(d.get("window"), given), a.workers))
    results = out / "results"
    args = [str(m) for m in manifests] + ["--out", str(results), "--workers", str(a.workers)]
    rc = drop(args + (["--rerun"] if a.rerun else []))
    if rc != 0:
        return rc
    if len(manifests) > 1:
        from annulus.footage.atomic import write_text

        write_text(results / "paper_comparison.md", comparison(drops, results))
        print(f"run.py: {results / 'campaign.md'}, {results / 'paper_comparison.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
