"""`taichi_ads.reporters.Reporter`: a public path the README's Python example uses; it lives in `run.reporters`."""

from .run.reporters import Reporter

__all__ = ["Reporter"]
