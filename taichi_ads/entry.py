"""The `taichi-ads` command's first lines: Ctrl-C and SIGTERM are ours before anything heavy imports.

A signal in the first tenths of a second landed in Python's own handler while `cli` imported and
printed a traceback (exit -2 or 1). Here the handler is installed first (stdlib only), and an
interrupt during the import is one line and exit 130. Both `python -m taichi_ads` and the console
script start here.
"""

from __future__ import annotations

import sys

from . import interrupts

EXIT_INTERRUPTED = 130


def main() -> int:
    interrupts.install()
    try:
        from .cli import main as cli_main
    except Exception:  # a class body mid-import may wrap the KeyboardInterrupt in another error
        if not interrupts.SEEN:
            raise
        return _interrupted()
    except KeyboardInterrupt:
        return _interrupted()
    if interrupts.SEEN:  # arrived during the import and swallowed there
        return _interrupted()
    return cli_main()


def _interrupted() -> int:
    interrupts.forget_unhandled()
    print("taichi-ads: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


__all__ = ["main"]
