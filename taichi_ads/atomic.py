"""Writing a file whole or not at all, and checking before long work that an output file can be written.

At the floor so that every layer (the scenario cache, run records, exports, analysis) writes through
one writer. Imports only the standard library and `errors`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import ConfigError

UMASK = os.umask(0)  # the process's umask, read once (files are created 0666 & ~UMASK)
os.umask(UMASK)


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write a whole file or nothing: temp file beside it, fsync, rename over."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~UMASK)  # mkstemp makes 0600; records are ordinary files
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno is not None:  # name the file asked for, not the temp file
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise


def check_output_file(path, key: str = "--out") -> Path:
    """A file a command will write, checked before the work that makes it: a name (not ""), not a
    folder, under a folder that exists or can be made and can be written. ConfigError otherwise."""
    if path is None or str(path).strip() == "":
        raise ConfigError("expected a file name, got ''", key=key)
    path = Path(path)
    if path.is_dir():
        raise ConfigError("is a directory, expected a file name", file=str(path), key=key)
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ConfigError(f"cannot be written: {folder} is a file, not a folder", file=str(path), key=key)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(f"cannot be written: no permission to write in {folder}", file=str(path), key=key)
    return path
