"""No function in footsteps/ is over 50 lines: a long function does several things, and each of
them reads better as a named step. A line counts from the `def` to the function's last line,
its docstring left out (documenting a function never makes it too long)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 50


def function_lengths(source: str, filename: str = "<source>") -> list[tuple[str, int, int]]:
    """(qualified name, first line, length) of every function in `source`, docstrings left out."""
    found = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = child.end_lineno - child.lineno + 1
                if ast.get_docstring(child, clean=False) is not None:
                    length -= child.body[0].end_lineno - child.body[0].lineno + 1
                found.append((f"{prefix}{child.name}", child.lineno, length))
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source, filename), "")
    return found


def test_no_function_in_the_package_is_over_50_lines():
    long = [
        f"{path.relative_to(ROOT)}:{line} {name} ({length} lines)"
        for path in sorted((ROOT / "footsteps").rglob("*.py"))
        for name, line, length in function_lengths(path.read_text(), str(path))
        if length > MAX_LINES
    ]
    assert not long, f"split these into named steps (at most {MAX_LINES} lines each):\n" + "\n".join(long)


@pytest.mark.parametrize("body_lines, too_long", [(49, False), (50, True)])
def test_the_count_catches_a_long_function_and_skips_docstrings(body_lines, too_long):
    """def + body_lines statements: 50 lines is the limit; a docstring of any length is free."""
    source = 'def f():\n    """A\n    long\n    docstring."""\n' + "    x = 1\n" * body_lines
    ((name, line, length),) = function_lengths(source)
    assert (name, line, length) == ("f", 1, body_lines + 1)
    assert (length > MAX_LINES) is too_long


def test_methods_and_nested_functions_are_counted():
    source = "class A:\n    def m(self):\n        def inner():\n            return 1\n        return inner\n"
    assert [(n, length) for n, _, length in function_lengths(source)] == [("A.m", 4), ("A.m.inner", 2)]
