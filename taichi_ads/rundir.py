"""`taichi_ads.rundir.RunDir`: a public path the README's Python example uses; it lives in `files.rundir`."""

from .files.rundir import RunDir

__all__ = ["RunDir"]
