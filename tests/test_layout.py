"""The package's layers, read from its source with `ast` (imports inside functions count too).

Imports point one way: the floor -> files/ -> scenario/ -> sim/ | ga/ -> run/ -> sweep/ | view/ | analysis/
-> the command line. Three rules a newcomer can keep in mind: only run/ (and the layers above it) joins
sim/ and ga/; files/ never imports Taichi; the floor imports nothing above it. Every layer writes files
through the floor's `atomic.write_atomic`. The README's Python example imports three old paths, kept as re-exports that nothing inside the package uses.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "taichi_ads"

FLOOR = {
    "__init__",
    "atomic",
    "config",
    "ends",
    "errors",
    "fitness_kinds",
    "methods",
    "rng",
    "runtime",
    "interrupts",
}  # top-level modules
TOP = {"cli", "entry", "__main__"}  # the command line: `entry` imports `cli`, which imports every layer
SHIMS = {"evolve": "run.evolve", "reporters": "run.reporters", "rundir": "files.rundir"}  # the README's paths
SUBPACKAGES = {"files", "scenario", "sim", "ga", "run", "sweep", "view", "analysis"}
RANK = {
    "floor": 0,
    "files": 1,
    "scenario": 2,
    "sim": 3,
    "ga": 3,
    "run": 4,
    "sweep": 5,
    "view": 5,
    "analysis": 5,
    "top": 6,
}
SIDEWAYS = {  # imports between layers of one rank, each with its reason; sim/ and ga/ never import each other
    ("sweep", "analysis"): "the sweep command analyses its runs when they are done",
    ("view", "analysis"): "replay's background frame is analysis.figures.replay_frame",
}
JOINERS = {"run", "sweep", "view", "top"}  # the layers that may import sim/ and ga/ both
TAICHI_FREE = {"files", "scenario", "view", "analysis"}  # files/ by the rule; the others as their docstrings say


def package_sources() -> dict[str, str]:
    """{dotted module name: its source} for every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path.read_text()
    return out


def layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "floor"  # the package's own __init__
    if len(parts) == 2 and parts[1] in FLOOR:
        return "floor"
    if len(parts) == 2 and (parts[1] in TOP or parts[1] in SHIMS):
        return "top"
    if parts[1] in SUBPACKAGES:
        return parts[1]
    raise AssertionError(f"{module} is in no layer: put it in a subpackage or name it in tests/test_layout.py")


def imports(sources: dict[str, str]) -> dict[str, list[tuple[str, int]]]:
    """{module: [(imported name, line)]}: package modules by their dotted name, others by their top name."""
    out: dict[str, list[tuple[str, int]]] = {}
    for module, src in sources.items():
        is_pkg = any(m.startswith(module + ".") for m in sources) or module == "taichi_ads"
        package = module if is_pkg else module.rsplit(".", 1)[0]
        found = out.setdefault(module, [])
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.Import):
                found += [(a.name, node.lineno) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    frm = ".".join(base + ([node.module] if node.module else []))
                else:
                    frm = node.module
                for a in node.names:  # `from pkg import module` imports that module
                    found.append((f"{frm}.{a.name}" if f"{frm}.{a.name}" in sources else frm, node.lineno))
    return out


def in_package(name: str) -> bool:
    return name == "taichi_ads" or name.startswith("taichi_ads.")


def upward_imports(sources: dict[str, str]) -> list[str]:
    bad = []
    for module, found in imports(sources).items():
        here = layer(module)
        for name, line in found:
            if not in_package(name):
                continue
            there = layer(name)
            if RANK[there] > RANK[here] or (
                RANK[there] == RANK[here] and there != here and (here, there) not in SIDEWAYS
            ):
                bad.append(f"{module}:{line} ({here}) imports {name} ({there})")
    return bad


def floor_imports(sources: dict[str, str]) -> list[str]:
    return [
        f"{module}:{line} imports {name}"
        for module, found in imports(sources).items()
        if layer(module) == "floor"
        for name, line in found
        if in_package(name) and layer(name) != "floor"
    ]


def joins(sources: dict[str, str]) -> dict[str, str]:
    """{module that imports both sim/ and ga/: its layer}."""
    out = {}
    for module, found in imports(sources).items():
        layers = {layer(name) for name, _ in found if in_package(name)}
        if {"sim", "ga"} <= layers:
            out[module] = layer(module)
    return out


def taichi_importers(sources: dict[str, str], layers: set[str]) -> list[str]:
    """Modules of `layers` that import Taichi themselves or through any package module they import."""
    graph = imports(sources)
    bad = []
    for module in graph:
        if layer(module) not in layers:
            continue
        seen, todo = set(), [module]
        while todo:
            m = todo.pop()
            if m in seen:
                continue
            seen.add(m)
            for name, line in graph.get(m, []):
                if name == "taichi" or name.startswith("taichi."):
                    through = "" if m == module else f" through {m}"
                    bad.append(f"{module} imports Taichi{through} (line {line})")
                elif in_package(name):
                    todo.append(name)
    return bad


def test_every_module_is_in_a_layer():
    sources = package_sources()
    assert {"taichi_ads.run.evolve", "taichi_ads.files.rundir", "taichi_ads.sim.rollout"} <= set(sources)
    for module in sources:
        layer(module)


def test_no_module_imports_a_layer_above_its_own():
    assert upward_imports(package_sources()) == []


def test_the_floor_imports_nothing_above_the_floor():
    assert floor_imports(package_sources()) == []


def test_only_the_run_layer_and_above_joins_sim_and_ga():
    found = joins(package_sources())
    assert "taichi_ads.run.evolve" in found  # the check sees the loop that does join them
    assert {module: where for module, where in found.items() if where not in JOINERS} == {}


def test_files_and_the_layers_that_read_them_never_import_taichi():
    assert taichi_importers(package_sources(), TAICHI_FREE) == []


def test_the_checks_catch_each_violation():
    """Each rule, broken in a copy of the sources, is reported."""
    sources = package_sources()
    broken = dict(sources)
    broken["taichi_ads.errors"] += "\n\ndef f():\n    from .run import evolve\n"
    broken["taichi_ads.files.records"] += "\nimport taichi as ti\n"
    broken["taichi_ads.files.recordings"] += "\nfrom .. import runtime\n"  # Taichi through a floor module
    broken["taichi_ads.analysis.joined"] = "from ..sim import policy\nfrom ..ga import population\n"
    broken["taichi_ads.sim.bred"] = "from ..ga import population\n"
    up = upward_imports(broken)
    assert any(b.startswith("taichi_ads.errors:") and "taichi_ads.run.evolve" in b for b in up)
    assert any(b.startswith("taichi_ads.sim.bred:") for b in up)  # sim/ and ga/ are siblings
    assert [b for b in floor_imports(broken) if b.startswith("taichi_ads.errors:")]
    assert joins(broken)["taichi_ads.analysis.joined"] == "analysis"
    bad = taichi_importers(broken, TAICHI_FREE)
    assert any(b.startswith("taichi_ads.files.records imports Taichi (") for b in bad)
    assert any("through taichi_ads.runtime" in b for b in bad if b.startswith("taichi_ads.files.recordings"))


def test_nothing_in_the_package_imports_through_the_readme_shims():
    shims = {f"taichi_ads.{name}" for name in SHIMS}
    assert [
        f"{module}:{line} imports {name}"
        for module, found in imports(package_sources()).items()
        for name, line in found
        if name in shims
    ] == []


def test_the_readme_shims_only_re_export():
    sources = package_sources()
    for name, home in SHIMS.items():
        body = ast.parse(sources[f"taichi_ads.{name}"]).body
        doc, imported, listed = body
        assert isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant)
        assert isinstance(imported, ast.ImportFrom) and imported.level == 1 and imported.module == home
        assert isinstance(listed, ast.Assign) and listed.targets[0].id == "__all__"
        assert ast.literal_eval(listed.value) == [a.name for a in imported.names]


def test_the_readme_python_example_imports_the_package_objects():
    readme = (PACKAGE.parent / "README.md").read_text()
    example = re.search(r"```python\n(.*?)```", readme[readme.index("Your own, from Python") :], re.S).group(1)
    lines = [ln for ln in example.splitlines() if ln.startswith(("from ", "import "))]
    assert "from taichi_ads.evolve import evolve" in lines and "from taichi_ads.rundir import RunDir" in lines
    names: dict = {}
    exec("\n".join(lines), names)
    from taichi_ads.files.rundir import RunDir
    from taichi_ads.run.evolve import evolve
    from taichi_ads.run.reporters import Reporter

    assert (names["evolve"], names["Reporter"], names["RunDir"]) == (evolve, Reporter, RunDir)
