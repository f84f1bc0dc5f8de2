"""What every command shares: bad input is one line on stderr and exit code 2, never a
traceback; ^C is exit 130. A fault of the system rather than of the input (a read-only
output folder, a full disk, a file that vanished: any OSError) is also one line, naming the
path and the OS's reason, and also exit 2. Outputs are written atomically
(`annulus.footage.atomic`), so after such a fault an earlier output file is still whole.
SIGTERM is handled as ^C (every pool shut down and its workers ended; exit 143); a closed
stderr does not stop a command (docs/robustness.md)."""

from __future__ import annotations

import argparse
import functools
import os
import signal
import sys
import threading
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
    """One printable line: line breaks as spaces, other control characters (and the
    undecodable bytes of a non-UTF-8 name) as escapes."""
    text = text.replace("\r", " ").replace("\n", " ")
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like ^C, so that every `finally` and every
    pool's clean-up runs and no worker process outlives the command."""


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def _on_sigterm():
    """Install the SIGTERM handler (main thread, default handler only); the old one."""
    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return None
    if signal.getsignal(signal.SIGHUP) is signal.SIG_DFL:  # a closed terminal: the same
        signal.signal(signal.SIGHUP, _raise_terminated)
    return signal.signal(signal.SIGTERM, _raise_terminated)


def _end_pools() -> None:
    """The worker pool's processes ended at once (not left to finish their frames)."""
    executor = sys.modules.get("annulus.pipeline.executor")
    if executor is not None:
        executor.end_pools()


def guarded(prog: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    def wrap(fn: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(fn)
        def main(argv: list[str] | None = None) -> int:
            if sys.stderr is None:  # started with stderr closed: the command still runs
                sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (for the process's life)
            old = _on_sigterm()
            try:
                return fn(argv)
            except InputError as e:
                print(f"{prog}: error: {_one_line(str(e))}", file=sys.stderr)
                return e.exit_code
            except Terminated as e:
                _end_pools()
                print(f"{prog}: terminated", file=sys.stderr)
                return 128 + int(e.args[0] if e.args else signal.SIGTERM)
            except KeyboardInterrupt:
                _end_pools()
                print(f"{prog}: interrupted", file=sys.stderr)
                return 130
            except RecursionError:
                print(f"{prog}: error: input nested too deeply", file=sys.stderr)
                return 2
            except BrokenPipeError:
                return 0
            except OSError as e:
                where = f"{e.filename}: " if getattr(e, "filename", None) else ""
                if getattr(e, "filename2", None):
                    where += f"{e.filename2}: "
                print(f"{prog}: error: {_one_line(f'{where}{e.strerror or e}')}",
                      file=sys.stderr)
                return 2
            finally:
                if old is not None:
                    signal.signal(signal.SIGTERM, old)
                    if signal.getsignal(signal.SIGHUP) is _raise_terminated:
                        signal.signal(signal.SIGHUP, signal.SIG_DFL)
        return main
    return wrap


def cap_workers(n: int, field: str = "--workers") -> int:
    """--workers checked (>= 1) and capped at the cores: more processes than cores only
    cost memory and start-up."""
    if n < 1:
        raise InputError(f"must be >= 1, got {n}", field=field)
    return max(1, min(n, os.cpu_count() or 1))
