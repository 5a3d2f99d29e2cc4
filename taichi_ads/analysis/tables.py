"""runs.csv (one row per run) and table.md / table.csv (one row per configuration, the thesis's layout:
mean over seeds with a percentile bootstrap CI, and the thesis's own numbers where it reported them).
Imports `methods`, `load` and `resample`; never Taichi.
"""

from __future__ import annotations

import csv
import io

import numpy as np

from .. import methods
from .load import METRICS, Sweep
from .resample import bootstrap_ci

THESIS_PARAMS = ("mutation_chance", "mutation_rate", "network.hidden_layers", "network.neurons_per_layer")
PLATEAU_MARK = "†"


def run_rows(sweep: Sweep, stop_s: dict[str, float] | None = None) -> list[dict]:
    """runs.csv: name, seed, (sweep, scenario when pooled), the swept keys, the metrics, where the best car
    stopped along the route [m] (blank without recordings) and the run directory."""
    rows = []
    for r in sweep.runs:
        row = {"name": r.name, "seed": r.seed}
        if sweep.pooled:
            row.update(sweep=r.sweep, scenario=r.scenario)
        row.update({k: r.params[k] for k in sweep.swept if not (sweep.pooled and k == "scenario")})
        row.update(r.metrics())
        if stop_s is not None:
            row["best_stop_route_m"] = stop_s.get(r.label)
        row["run_dir"] = r.rel
        rows.append(row)
    return rows


def config_table(sweep: Sweep, reference: dict | None = None) -> list[dict]:
    """One row per configuration: mean (and bootstrap CI over seeds) of max and median fitness, the
    thesis's max and median where `reference` has the configuration, then its parameters."""
    out = []
    for name, rs in sweep.configs().items():
        p = rs[0].params
        row = {"configuration": name, "seeds": len(rs)}
        for col, metric in (("max_fitness", "best_max_fitness"), ("median_fitness", "final_median_fitness")):
            v = np.array([r.metrics()[metric] for r in rs])
            lo, hi = bootstrap_ci(v) if len(v) > 1 else (None, None)
            row.update({f"{col}_mean": float(v.mean()), f"{col}_ci_lo": lo, f"{col}_ci_hi": hi})
        if reference is not None:
            rep = reference.get(name)
            row.update(
                thesis_max_fitness=rep.max_fitness if rep else None,
                thesis_median_fitness=rep.median_fitness if rep else None,
            )
        if sweep.pooled:
            row["scenario"] = rs[0].scenario
        row.update(
            {
                "mutation_possibility_pct": p["mutation_chance"],
                "mutation_rate_pct": p["mutation_rate"],
                "layers": p["network.hidden_layers"],
                "neurons": p["network.neurons_per_layer"],
                "selection": p["selection"],
                "random_fraction": p["random_fraction"],
            }
        )
        for k in sweep.swept:
            if k not in THESIS_PARAMS and k not in ("selection", "scenario"):
                row[k] = p[k]
        out.append(row)
    return out


STANDARD = (
    "configuration",
    "seeds",
    "mutation_possibility_pct",
    "mutation_rate_pct",
    "layers",
    "neurons",
    "selection",
    "random_fraction",
    "thesis_max_fitness",
    "thesis_median_fitness",
    "scenario",
)


def extra_columns(table: list[dict]) -> list[str]:
    return [k for k in table[0] if k not in STANDARD and not k.startswith(("max_", "median_"))]


def selection_label(sel: str, random_fraction: float) -> str:
    return methods.SELECTIONS[sel].title(random_fraction)


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _num(v) -> str:
    return "-" if v is None else f"{v:g}"


def table_md(table: list[dict], on_plateau: dict[str, int] | None = None) -> str:
    """The thesis's table layout; a configuration with seeds on a shared plateau is marked with how many
    (`on_plateau`: configuration -> seeds whose best max another run shares)."""
    on_plateau = on_plateau or {}

    def cell(row, col):
        m, lo, hi = row[f"{col}_mean"], row[f"{col}_ci_lo"], row[f"{col}_ci_hi"]
        return f"{m:.1f}" if lo is None else f"{m:.1f} [{lo:.1f}, {hi:.1f}]"

    thesis = "thesis_max_fitness" in table[0]
    pooled = "scenario" in table[0]
    extra = extra_columns(table)
    head = [
        "Simulation",
        *(["Scenario"] if pooled else []),
        "Seeds",
        "Max fitness",
        "Median fitness",
        *(["Thesis max", "Thesis median"] if thesis else []),
        "Mutation possibility [%]",
        "Mutation rate [%]",
        "Layers",
        "Neurons per layer",
        "Selection",
        *extra,
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in table:
        k = on_plateau.get(r["configuration"], 0)
        mark = f" {PLATEAU_MARK} {k}/{r['seeds']}" if k else ""
        cells = [
            r["configuration"],
            *([r["scenario"]] if pooled else []),
            r["seeds"],
            cell(r, "max_fitness") + mark,
            cell(r, "median_fitness"),
            *([_num(r["thesis_max_fitness"]), _num(r["thesis_median_fitness"])] if thesis else []),
            f"{r['mutation_possibility_pct']:g}",
            f"{r['mutation_rate_pct']:g}",
            r["layers"],
            r["neurons"],
            selection_label(r["selection"], r["random_fraction"]),
            *(r[k] for k in extra),
        ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    if on_plateau:
        lines += [
            "",
            f"{PLATEAU_MARK} k/n: k of the configuration's n seeds share their best max fitness with "
            "other runs (a plateau, see Plateaus). Where all seeds do, the CI is the plateau's width, not "
            "precision, and configurations stuck on the same plateau cannot be ranked by it.",
        ]
    return "\n".join(lines) + "\n"


__all__ = ["METRICS", "THESIS_PARAMS", "run_rows", "config_table", "table_md", "to_csv", "selection_label"]
