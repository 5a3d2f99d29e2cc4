"""A picture of a scenario, to check a map by eye: road surface, walls, route, spawn, credits.

Uses matplotlib's object API on an Agg canvas, so it never touches the global backend.
Imports numpy, matplotlib and `scenario.core`; no Taichi.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from .core import Scenario


def draw_scenario(scenario: Scenario, out_png, label_every: int = 10) -> Path:
    """Write a PNG of the scenario; every `label_every`-th waypoint carries its index."""
    xmin, ymin, xmax, ymax = scenario.bounds
    span = max(xmax - xmin, ymax - ymin, 1.0)
    aspect = (ymax - ymin + 0.1 * span) / (xmax - xmin + 0.1 * span)
    fig = Figure(figsize=(10.0, float(np.clip(10.0 * aspect, 4.0, 14.0)) + 0.6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)

    tri = scenario.vertices[scenario.faces][:, :, :2]
    ax.add_collection(PolyCollection(tri, facecolors="0.78", edgecolors="0.78", linewidths=0.2, zorder=1))
    walls = scenario.walls[:, :4].reshape(-1, 2, 2)
    ax.add_collection(LineCollection(walls, colors="0.15", linewidths=1.0, zorder=2))

    route = scenario.route[:, :2]
    line = np.vstack([route, route[:1]]) if scenario.route_closed else route
    ax.plot(line[:, 0], line[:, 1], color="tab:blue", lw=1.2, zorder=3, label="route")
    ax.plot(route[:, 0], route[:, 1], ".", color="tab:blue", ms=3, zorder=3)
    for n in range(0, len(route), label_every):
        ax.annotate(str(n), route[n], xytext=(3, 3), textcoords="offset points", fontsize=7,
                    color="tab:blue", zorder=5)

    arrow = 0.04 * span
    for x, y, _, h in scenario.spawns:
        ax.annotate("", xy=(x + arrow * np.cos(h), y + arrow * np.sin(h)), xytext=(x, y), zorder=6,
                    arrowprops=dict(arrowstyle="-|>", color="tab:red", lw=2.0))
    ax.plot(scenario.spawns[:, 0], scenario.spawns[:, 1], "o", color="tab:red", ms=5, zorder=6,
            label="spawn")

    pad = 0.05 * span
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    loop = "loop" if scenario.route_closed else "open"
    ax.set_title(f"{scenario.name}: route {scenario.route_length_m:.0f} m ({loop}, "
                 f"{len(route)} waypoints), {len(scenario.walls)} walls")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, color="0.9", lw=0.5, zorder=0)
    credits = scenario.metadata.get("credits")
    if credits:
        fig.text(0.01, 0.01, str(credits), fontsize=7, color="0.3", ha="left", va="bottom")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
