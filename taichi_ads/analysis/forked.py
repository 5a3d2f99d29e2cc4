"""`Forked`: part of the analysis computed in a forked child on a second core, meanwhile this process
does the rest.

A sweep's analysis is mostly single-threaded matplotlib drawing and rank statistics over independent
sections; two cores halve what a thesis suite waits for after its runs. Only an optimisation: where
`fork` is missing, another thread runs in this process (a Dask client's, whose locks a child could
inherit held), a single core, or the child fails or hangs, the part runs here, so the files and the
report are the same either way (each section seeds its own resampling).
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import threading
import time
from typing import Any, Callable

CHILD_TIMEOUT_S = 900.0  # a child not done by then is ended and its part done here (a lock it inherited held)


def can_fork() -> bool:
    return hasattr(os, "fork") and threading.active_count() == 1 and (os.cpu_count() or 1) > 1


class Forked:
    """fn() started in a child now (or later here); `result()` returns its value."""

    def __init__(self, fn: Callable[[], Any]):
        self.fn = fn
        self.pid = None
        if not can_fork():
            return
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: compute, send, leave without running the parent's cleanup
            code = 1
            try:
                os.close(read)
                signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl-C ends it; the parent handles its own
                data = pickle.dumps(fn())
                with os.fdopen(write, "wb") as pipe:
                    pipe.write(data)
                code = 0
            finally:
                os._exit(code)
        os.close(write)
        self.pid, self.read = pid, read

    def result(self) -> Any:
        if self.pid is None:
            return self.fn()
        chunks, deadline = [], time.monotonic() + CHILD_TIMEOUT_S
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.read], [], [], left)[0]:
                self.close()
                return self.fn()
            chunk = os.read(self.read, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
        data = b"".join(chunks)
        os.close(self.read)
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        if os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
            return pickle.loads(data)
        return self.fn()  # the child failed: the same work here, raising here if it must

    def close(self) -> None:
        """End a child whose result is no longer wanted (the analysis failed or was interrupted)."""
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
            except OSError:
                pass
            os.close(self.read)
            self.pid = None
