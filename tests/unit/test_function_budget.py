"""Functions have a length budget, modules none: a module is one concept at whatever length.

A function's length is the lines of its code after the docstring (the signature, whose
typer options or keyword arguments are declarations, and the docstring, which is
documentation, do not count); nested functions count in their parent and on their own.
Past :data:`BUDGET` lines a function is usually two jobs: cut it into named steps. The
few exceptions are named below, each with its reason; the test also fails when an
exception is back within budget, so that it leaves the list.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "cascadesweep"
BUDGET = 80

#: "module path::qualified name" -> why it stays longer than the budget.
OVER_BUDGET: dict[str, str] = {
    "kernels/vicsek.py::run_chunk": (
        "the kernel's main loop, one Numba-compiled pass per step: a call per stage would "
        "cost the hot path and hide where the time goes (the module docstring says where)"
    ),
}


def _code_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    body = fn.body
    first = body[0]
    is_doc = (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
    )
    if is_doc and len(body) > 1:
        body = body[1:]
    assert fn.end_lineno is not None
    return fn.end_lineno - body[0].lineno + 1


def _walk(node: ast.AST, prefix: str) -> Iterator[tuple[str, int]]:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
            yield f"{prefix}{child.name}", _code_lines(child)
            yield from _walk(child, f"{prefix}{child.name}.")
        elif isinstance(child, ast.ClassDef):
            yield from _walk(child, f"{prefix}{child.name}.")


def function_lengths() -> Iterator[tuple[str, int]]:
    """``("module path::qualified name", code lines)`` of every function in the package."""
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        for name, n in _walk(ast.parse(path.read_text(), filename=str(path)), ""):
            yield f"{rel}::{name}", n


def test_no_function_is_over_its_budget():
    lengths = dict(function_lengths())
    over = {f: n for f, n in lengths.items() if n > BUDGET and f not in OVER_BUDGET}
    assert not over, f"functions over {BUDGET} lines of code (cut into named steps): {over}"
    stale = {f: lengths.get(f) for f in OVER_BUDGET if lengths.get(f, 0) <= BUDGET}
    assert not stale, f"within {BUDGET} lines now (or gone), drop from OVER_BUDGET: {stale}"


def test_the_budget_reader_counts_code_not_the_docstring():
    """The check above could not fail if the reader mismeasured: a known function, by hand."""
    src = 'def f(\n    a,\n):\n    """Doc.\n\n    More.\n    """\n    x = a\n\n    return x\n'
    fn = ast.parse(src).body[0]
    assert isinstance(fn, ast.FunctionDef) and _code_lines(fn) == 3
    assert dict(function_lengths())["kernels/vicsek.py::run_chunk"] > BUDGET
