"""Ctrl-C and SIGTERM as this process saw them, even where a library swallowed the KeyboardInterrupt.

Taichi's import and kernel compilation, and some class bodies, catch every exception; a signal that
lands there raises KeyboardInterrupt into a handler that drops it. The command line installs
`on_signal` before any heavy import; long loops call `check()` at safe points (after Taichi starts,
once a generation), so a swallowed interrupt still stops the work. Stdlib only.
"""

from __future__ import annotations

import signal
import sys
import threading

SEEN: list[int] = []  # signal numbers received since install()


def on_signal(signum, frame):
    SEEN.append(signum)
    raise KeyboardInterrupt


def install() -> None:
    """Ctrl-C and SIGTERM raise KeyboardInterrupt and are remembered (only the main thread may
    install handlers; elsewhere, as in a dask worker's task thread, nothing changes). An interrupt
    that lands where Python cannot raise it (a finalizer, a weakref callback) is remembered, not
    printed as "Exception ignored"."""
    SEEN.clear()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, on_signal)
        if sys.unraisablehook is not _quiet_unraisable:
            _quiet_unraisable.default = sys.unraisablehook
            sys.unraisablehook = _quiet_unraisable


def _quiet_unraisable(info) -> None:
    if isinstance(info.exc_value, KeyboardInterrupt) and SEEN:
        return  # ours: check() raises it at the next safe point
    _quiet_unraisable.default(info)


_quiet_unraisable.default = sys.__unraisablehook__


def forget_unhandled() -> None:
    """Clear CPython's "a KeyboardInterrupt went unhandled" flag once we have handled it.

    A KeyboardInterrupt that leaves a string `exec` (dataclasses and namedtuple build methods that
    way while modules import) sets that flag even when a caller catches it, and under `python -m`
    the interpreter then dies by SIGINT (exit -2) instead of exiting 130. Every string eval resets
    the flag when it starts, so an empty one clears it.
    """
    exec("", {})


def check() -> None:
    """KeyboardInterrupt if a signal arrived since install(), whoever swallowed it."""
    if SEEN:
        raise KeyboardInterrupt


__all__ = ["SEEN", "check", "forget_unhandled", "install", "on_signal"]
