"""The lint gate (`make lint`, which `make test` and so CI run first): ruff and import-linter with
the project's pyproject.toml pass on the repository, and fail on a file with a lint or format
error and on an import that goes up the layers."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def ruff(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    exe = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if exe is None:
        pytest.fail("ruff is not installed: pip install -e '.[test]' (the lint gate needs it)")
    return subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True, timeout=120)


def test_the_repository_passes_the_gate():
    check = ruff("check", ".")
    assert check.returncode == 0, check.stdout[-3000:]
    fmt = ruff("format", "--check", ".")
    assert fmt.returncode == 0, fmt.stdout[-3000:]


@pytest.mark.parametrize(
    "source, command, rule",
    [
        ("import os\n\n\ndef f():\n    return 1\n", "check", "F401"),  # an unused import
        ("def f( x ):\n    return x\n", "format", "would be reformatted"),  # not ruff-formatted
    ],
)
def test_the_gate_fails_on_an_error(tmp_path, source, command, rule):
    """The same configuration (pyproject.toml's [tool.ruff]) applied to a bad file fails."""
    bad = tmp_path / "bad.py"
    bad.write_text(source)
    args = (
        ["check", "--config", str(ROOT / "pyproject.toml"), str(bad)]
        if command == "check"
        else ["format", "--check", "--config", str(ROOT / "pyproject.toml"), str(bad)]
    )
    result = ruff(*args, cwd=tmp_path)
    assert result.returncode != 0
    assert rule in result.stdout + result.stderr


def lint_imports(cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which("lint-imports")
    if exe is None:
        pytest.fail("import-linter is not installed: pip install -e '.[test]' (the lint gate needs it)")
    return subprocess.run([exe], cwd=cwd, capture_output=True, text=True, timeout=300, env=env)


def test_the_layers_contract_holds():
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout[-3000:]
    assert "footsteps layers KEPT" in result.stdout


def test_the_layers_contract_fails_on_an_upward_import(tmp_path):
    """A copy of the package where the physics (footsteps.sim, near the bottom) imports the
    trainer: the same contract (pyproject.toml) is broken, and the report names the import."""
    shutil.copytree(ROOT / "footsteps", tmp_path / "footsteps", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    model = tmp_path / "footsteps" / "sim" / "model.py"
    model.write_text(model.read_text() + "\n\ndef _upward():\n    import footsteps.training.loop  # noqa: F401\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}  # the copy, not the installed package
    result = lint_imports(tmp_path, env)
    assert result.returncode != 0
    assert "BROKEN" in result.stdout and "footsteps.sim.model -> footsteps.training.loop" in result.stdout
