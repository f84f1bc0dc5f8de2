"""What every command shares: bad input is one line on stderr and exit code 2, never a
traceback; ^C is exit 130. A fault of the system rather than of the input (a read-only
output folder, a full disk, a file that vanished: any OSError) is also one line, naming the
path and the OS's reason, and also exit 2. Outputs are written atomically
(`annulus.footage.atomic`), so after such a fault an earlier output file is still whole."""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable

from annulus.errors import InputError


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are InputErrors (one line, exit 2)."""

    def error(self, message: str):
        raise InputError(message)


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """--help with every option's default (where it has one) and the description and
    example as written."""

    def _get_help_string(self, action):
        if action.default in (None, False, [], argparse.SUPPRESS) or action.required:
            return action.help
        return super()._get_help_string(action)


def make_parser(prog: str, description: str, example: str) -> Parser:
    """A command's parser: `--version`, defaults in --help and one example after it."""
    from annulus import __version__

    p = Parser(prog=prog, description=description.strip(), formatter_class=_Formatter,
               epilog=f"example:\n  {example}")
    p.add_argument("--version", action="version", version=f"{prog} (annulus) {__version__}")
    return p


def _one_line(text: str) -> str:
    return text.replace("\r", " ").replace("\n", " ")


def guarded(prog: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    def wrap(fn: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(fn)
        def main(argv: list[str] | None = None) -> int:
            try:
                return fn(argv)
            except InputError as e:
                print(f"{prog}: error: {_one_line(str(e))}", file=sys.stderr)
                return e.exit_code
            except KeyboardInterrupt:
                print(f"{prog}: interrupted", file=sys.stderr)
                return 130
            except BrokenPipeError:
                return 0
            except OSError as e:
                where = f"{e.filename}: " if getattr(e, "filename", None) else ""
                if getattr(e, "filename2", None):
                    where += f"{e.filename2}: "
                print(f"{prog}: error: {_one_line(f'{where}{e.strerror or e}')}",
                      file=sys.stderr)
                return 2
        return main
    return wrap
