"""The lint gate (`make lint`, which `make test` and so CI run first): ruff with the project's
pyproject.toml passes on the repository and fails on a file with a lint or format error."""

from __future__ import annotations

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
