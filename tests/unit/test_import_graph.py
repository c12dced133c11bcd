"""The package's import graph, read from the source with ``ast``: layers run downhill, no cycles.

README, "Layout": cli -> jobs -> sweep -> summary -> analysis -> model -> kernels, with
storage and tracking beside: kernels stay pure (Numba only there), analysis stays pure
(no store, no files, no MLflow: it never imports sweep, jobs, plots or the CLI; the sweep
service may use its pure functions, e.g. the avalanche selection), storage never imports
analysis (a run's summary arrives ready), MLflow stays in ``tracking/``, figures
(matplotlib) in ``plots/``. Every
import counts, at module level or inside a function (lazy imports are
dependencies too), ``if TYPE_CHECKING:`` blocks included.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "cascadesweep"

# The layers, bottom up, and which layers each may import (itself included).
LAYER_OF_TOP = {
    "__init__": "core",
    "errors": "core",
    "locations": "core",
    "preflight": "core",
    "choices": "core",
    "provenance": "core",
    "messages": "core",
    "credentials": "core",
    "drift": "core",
    "kernels": "kernels",
    "params": "model",
    "model": "model",
    "catalogue": "model",
    "io": "io",
    "recording": "recording",
    "analysis": "analysis",
    "storage": "storage",
    "tracking": "tracking",
    "summary": "summary",
    "sweep": "sweep",
    "plots": "plots",
    "jobs": "jobs",
    "cli": "cli",
    "__main__": "cli",
}
_BELOW_JOBS = (
    "core",
    "kernels",
    "model",
    "io",
    "recording",
    "analysis",
    "storage",
    "summary",
    "tracking",
    "sweep",
    "plots",
)
MAY_IMPORT = {
    "core": {"core"},
    "kernels": {"core", "kernels"},
    "model": {"core", "kernels", "model"},
    "io": {"core", "io"},
    "recording": {"core", "kernels", "model", "io", "recording"},  # model runs -> movement files
    "analysis": {"core", "kernels", "model", "io", "analysis"},
    # files, markers and leases only: a run's summary arrives ready (never analysis code)
    "storage": {"core", "kernels", "model", "io", "storage"},
    # a run's summary, computed from its catalogue (pure analysis) in the marker's format
    "summary": {"core", "kernels", "model", "io", "analysis", "storage", "summary"},
    "tracking": {"core", "tracking"},  # MLflow: no sweep file, no store
    # e.g. selection counts
    "sweep": {
        "core",
        "kernels",
        "model",
        "io",
        "analysis",
        "storage",
        "summary",
        "tracking",
        "sweep",
    },
    "plots": {"core", "kernels", "model", "io", "analysis", "plots"},
    # the jobs and the CLI above them may import every layer below
    "jobs": {*_BELOW_JOBS, "jobs"},
    "cli": {*_BELOW_JOBS, "jobs", "cli"},
}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer(module: str) -> str:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else "__init__"
    if top not in LAYER_OF_TOP:
        pytest.fail(f"module {module} is in no layer: add cascadesweep.{top} to LAYER_OF_TOP")
    return LAYER_OF_TOP[top]


def imports(path: Path) -> Iterator[tuple[str, int]]:
    """Every module named by an import statement in ``path``: ``(name, line)``."""
    here = module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative import
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            yield base, node.lineno
            for alias in node.names:  # "from pkg import submodule"
                if f"{base}.{alias.name}" in MODULES:
                    yield f"{base}.{alias.name}", node.lineno


def internal_edges() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for mod, path in MODULES.items():
        for name, _ in imports(path):
            if name in MODULES and name != mod:
                graph[mod].add(name)
    return graph


def test_no_import_cycles():
    graph = internal_edges()
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append([*stack[stack.index(n) :], n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_imports_run_downhill():
    upward = []
    for mod, path in MODULES.items():
        for name, line in imports(path):
            if name.split(".")[0] != "cascadesweep" or name not in MODULES:
                continue
            if layer(name) not in MAY_IMPORT[layer(mod)]:
                upward.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {mod} imports {name}")
    assert not upward, "imports against the layers:\n" + "\n".join(upward)


def _imports_from(package: str, modules: tuple[str, ...], libraries: tuple[str, ...]) -> list[str]:
    """``path:line: name`` of every import in ``package`` of one of ``modules`` (a prefix of
    the name) or of one of the third-party ``libraries`` (the name's top level)."""
    return [
        f"{path.relative_to(PACKAGE.parent)}:{line}: {name}"
        for mod, path in MODULES.items()
        if mod.startswith(package)
        for name, line in imports(path)
        if name.startswith(modules) or name.split(".")[0] in libraries
    ]


def test_analysis_imports_no_store_no_jobs_no_plots_no_cli():
    found = _imports_from(
        "cascadesweep.analysis",
        ("cascadesweep.sweep", "cascadesweep.jobs", "cascadesweep.plots", "cascadesweep.cli"),
        ("mlflow", "zarr", "matplotlib", "dask", "distributed"),
    )
    assert not found, "analysis must stay pure:\n" + "\n".join(found)


def test_storage_imports_no_analysis_no_sweep_no_jobs_no_cli():
    """The store writes and checks bytes; what a run's summary says is computed above it."""
    found = _imports_from(
        "cascadesweep.storage",
        (
            "cascadesweep.analysis",
            "cascadesweep.summary",
            "cascadesweep.sweep",
            "cascadesweep.jobs",
            "cascadesweep.plots",
            "cascadesweep.cli",
        ),
        ("mlflow", "matplotlib", "dask", "distributed"),
    )
    assert not found, "storage must stay below analysis and the services:\n" + "\n".join(found)


@pytest.mark.parametrize(
    ("library", "allowed"),
    [
        ("numba", "cascadesweep.kernels"),
        ("mlflow", "cascadesweep.tracking"),
        ("matplotlib", "cascadesweep.plots"),
    ],
)
def test_heavy_libraries_stay_in_their_module(library: str, allowed: str):
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{line}: {name}"
        for mod, path in MODULES.items()
        if not (mod == allowed or mod.startswith(allowed + "."))
        for name, line in imports(path)
        if name.split(".")[0] == library
    ]
    assert not found, f"only {allowed} may import {library}:\n" + "\n".join(found)


def test_no_private_names_imported_across_modules():
    found = []
    for path in MODULES.values():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cascadesweep"):
                found += [
                    f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {node.module}.{a.name}"
                    for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")
                ]
    assert not found, "make these public (with a docstring) or move them:\n" + "\n".join(found)


def test_the_graph_reader_sees_lazy_and_type_checking_imports():
    """The checks above could not fail if the reader missed imports: it must see these."""
    seen = {name for name, _ in imports(MODULES["cascadesweep.jobs.aggregate"])}
    assert "cascadesweep.storage.store" in seen  # imported inside run_aggregate
    assert "cascadesweep.plots.scaling" in seen  # imported inside a helper
    assert "numba" in {name for name, _ in imports(MODULES["cascadesweep.kernels.cells"])}
    edges = internal_edges()
    assert "cascadesweep.analysis.finite_size" in edges["cascadesweep.plots.scaling"]
