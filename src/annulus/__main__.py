"""python -m annulus COMMAND [ARGS]: the console scripts as subcommands (drop, demo, track,
sim, synth: `python -m annulus drop ...` is `annulus-drop ...`)."""

from __future__ import annotations

import importlib
import sys

COMMANDS = {"drop": "annulus-drop: a drop (or campaign) from footage to report",
            "demo": "annulus-demo: render and analyse the demo drop",
            "track": "annulus-track: one camera's clip to a per-frame table",
            "sim": "annulus-sim: one simulated drop as CSV",
            "synth": "annulus-synth: render a drop description to footage"}


def main(argv: list[str] | None = None) -> int:
    from annulus import __version__

    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m annulus COMMAND [ARGS] (COMMAND --help for its options)\n")
        print("\n".join(f"  {k:6s} {v}" for k, v in COMMANDS.items()))
        print("\nexample:\n  python -m annulus demo --out out/demo")
        return 0 if argv else 2
    if argv[0] == "--version":
        print(f"annulus {__version__}")
        return 0
    cmd = argv[0].removeprefix("annulus-")
    if cmd not in COMMANDS:
        print(f"annulus: error: unknown command {argv[0]!r} (one of {', '.join(COMMANDS)})",
              file=sys.stderr)
        return 2
    return importlib.import_module(f"annulus.cli.{cmd}").main(argv[1:])


if __name__ == "__main__":
    raise SystemExit(main())
