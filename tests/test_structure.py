"""The package's layering: no import circles, and the run folder's file names in one module."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "footsteps"


def _modules() -> dict[str, Path]:
    mods = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def import_graph() -> dict[str, set[str]]:
    """module -> the footsteps modules it imports, at module level or inside a function."""
    mods = _modules()

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph = {m: set() for m in mods}
    for module, path in mods.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                names = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for name in names:
                target = resolve(name) if name.startswith("footsteps") else None
                if target and target != module:
                    graph[module].add(target)
    return graph


def import_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return circles


def test_the_circle_finder_finds_a_circle():
    assert import_circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circles():
    graph = import_graph()
    assert "footsteps.training.collectors" in graph["footsteps.training.loop"]  # the graph is real
    assert import_circles(graph) == []


def test_run_folder_names_are_not_written_out_elsewhere():
    """config.yaml, metrics.csv, checkpoints/, status.json and wandb_run_id: footsteps.run_folder."""
    literal = re.compile(r"""["'](config\.yaml|checkpoints|checkpoint\.pt|status\.json|wandb_run_id)["']""")
    offenders = [
        f"{path.relative_to(ROOT)}:{i}"
        for path in PACKAGE.rglob("*.py")
        if path.name != "run_folder.py"
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if literal.search(line)
    ]
    assert offenders == []


def test_nothing_outside_the_env_reads_its_internals():
    """Evaluation, training and the transforms read the env's outputs (the published task state,
    footsteps.envs.task_state) and its public API, never its physics, task or reward objects."""
    internals = re.compile(
        r"\b(?:base|env|base_env)\.(?:physics|episode|hm|rewards|reward_cfg|stand|clock|starts|cfg|task|task_cfg"
        r"|_\w+)\b"
    )
    offenders = [
        f"{path.relative_to(ROOT)}:{i}: {line.strip()}"
        for path in PACKAGE.rglob("*.py")
        if path.name != "footstep_env.py"
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if internals.search(line.split("#")[0])
    ]
    assert offenders == []
