"""Where scenario data lives: the shipped scenarios/ folder and the user cache."""

from __future__ import annotations

import os
from pathlib import Path

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"


def cache_dir() -> Path:
    """$TAICHI_ADS_CACHE, else $XDG_CACHE_HOME/taichi-ads, else ~/.cache/taichi-ads."""
    if os.environ.get("TAICHI_ADS_CACHE"):
        return Path(os.environ["TAICHI_ADS_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "taichi-ads"
