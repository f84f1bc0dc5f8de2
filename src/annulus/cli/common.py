"""What every command shares: bad input is one line on stderr and exit code 2, never a
traceback; ^C is exit 130."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable

from annulus.errors import InputError


def guarded(prog: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    def wrap(fn: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(fn)
        def main(argv: list[str] | None = None) -> int:
            try:
                return fn(argv)
            except InputError as e:
                print(f"{prog}: error: {e}", file=sys.stderr)
                return e.exit_code
            except KeyboardInterrupt:
                print(f"{prog}: interrupted", file=sys.stderr)
                return 130
            except BrokenPipeError:
                return 0
            except OSError as e:
                where = f"{e.filename}: " if getattr(e, "filename", None) else ""
                print(f"{prog}: error: {where}{e.strerror or e}", file=sys.stderr)
                return 2
        return main
    return wrap
