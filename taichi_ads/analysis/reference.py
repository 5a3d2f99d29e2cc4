"""The thesis's reported numbers (configs/thesis/reference.yaml) beside a thesis suite's own.

Only the ranking is compared: the project's routes and map extracts are not the thesis's, so absolute
fitness values are not comparable, and the thesis ran one seed per configuration. Kendall's tau between
the two orders of a city's configurations says whether the project ranks them as the thesis did.
Imports `errors` and `stats`; never Taichi.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..errors import ConfigError
from . import stats

DEFAULT_REFERENCE = Path(__file__).resolve().parents[2] / "configs" / "thesis" / "reference.yaml"
ENTRY_KEYS = ("scenario", "table", "max_fitness", "median_fitness")


@dataclass(frozen=True)
class Reported:
    name: str  # the thesis's run name, e.g. TSim2
    scenario: str
    table: str
    max_fitness: float
    median_fitness: float


def load_reference(path: Path | None = None) -> dict[str, Reported]:
    """name -> Reported; a malformed file is a ConfigError naming the file and key."""
    path = Path(path or DEFAULT_REFERENCE)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read it ({exc.strerror})", file=str(path)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"malformed YAML: {' '.join(str(exc).split())}", file=str(path)) from None
    runs = data.get("runs") if isinstance(data, dict) else None
    if not isinstance(runs, dict) or not runs:
        raise ConfigError(
            "expected runs: {NAME: {scenario, table, max_fitness, median_fitness}}", file=str(path), key="runs"
        )
    out = {}
    for name, entry in runs.items():
        key = f"runs.{name}"
        if not isinstance(entry, dict):
            raise ConfigError(f"expected a mapping with {', '.join(ENTRY_KEYS)}", file=str(path), key=key)
        for k in entry:
            if k not in ENTRY_KEYS:
                raise ConfigError(f"unknown key (allowed: {', '.join(ENTRY_KEYS)})", file=str(path), key=f"{key}.{k}")
        for k in ENTRY_KEYS:
            if k not in entry:
                raise ConfigError("is missing", file=str(path), key=f"{key}.{k}")
        for k in ("max_fitness", "median_fitness"):
            v = entry[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"expected a number, got {v!r}", file=str(path), key=f"{key}.{k}")
        out[str(name)] = Reported(
            str(name),
            str(entry["scenario"]),
            str(entry["table"]),
            float(entry["max_fitness"]),
            float(entry["median_fitness"]),
        )
    return out


@dataclass
class CityComparison:
    scenario: str
    tables: list[str]
    names: list[str]  # configurations in both, in the sweep's order
    ours_max: list[float]  # mean over seeds of the best max fitness
    ours_median: list[float]  # mean over seeds of the final median fitness
    thesis_max: list[float]
    thesis_median: list[float]
    max_tau: stats.RankTest | None
    median_tau: stats.RankTest | None
    seeds: list[int]


def compare(configs: dict[str, list], reference: dict[str, Reported]) -> list[CityComparison]:
    """Per city (the reference's scenario), Kendall's tau of this sweep's configuration means against
    the thesis's numbers, for max and for median fitness. `configs`: name -> runs (with .metrics())."""
    out = []
    cities = list(dict.fromkeys(reference[n].scenario for n in configs if n in reference))
    for city in cities:
        names = [n for n in configs if n in reference and reference[n].scenario == city]
        ours_max = [float(np.mean([r.metrics()["best_max_fitness"] for r in configs[n]])) for n in names]
        ours_med = [float(np.mean([r.metrics()["final_median_fitness"] for r in configs[n]])) for n in names]
        taus = []
        for ours, col in ((ours_max, "max_fitness"), (ours_med, "median_fitness")):
            theirs = [getattr(reference[n], col) for n in names]
            ok = len(names) >= 3 and len(set(ours)) > 1 and len(set(theirs)) > 1
            taus.append(stats.kendall(ours, theirs) if ok else None)
        out.append(
            CityComparison(
                city,
                sorted({reference[n].table for n in names}),
                names,
                ours_max,
                ours_med,
                [reference[n].max_fitness for n in names],
                [reference[n].median_fitness for n in names],
                taus[0],
                taus[1],
                [len(configs[n]) for n in names],
            )
        )
    return out
