"""The wheel: built from the sources, installed into a fresh venv, used from outside the checkout.

The wheel is built (`pip wheel --no-deps --no-build-isolation`) from a copy of the files it is
made of, so the build leaves nothing in the checkout, and installed with `--no-deps` into a venv
that sees this interpreter's site-packages through a .pth path entry (a plain path: the editable
install's finder there is not loaded, so `footsteps` can only come from the wheel). Every command
runs in a folder outside the checkout without PYTHONPATH, through the console scripts.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONSOLE_SCRIPTS = ("footsteps-train", "footsteps-evaluate", "footsteps-compare", "footsteps-decoders")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(wheel, venv bin dir, env, a working folder outside the checkout)."""
    tmp = tmp_path_factory.mktemp("wheel")
    source = tmp / "source"
    source.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("footsteps", "conf"):
        shutil.copytree(ROOT / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    dist = tmp / "dist"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    # A PYTHONPATH holding the checkout makes pip see footsteps installed and skip the wheel.
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist), str(source)],
        check=True,
        capture_output=True,
        text=True,
        cwd=tmp,
        env=env,
    )
    (wheel,) = dist.glob("footsteps-*.whl")

    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", "--system-site-packages", str(venv)], check=True)
    purelib = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(purelib, "shared-site-packages.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    subprocess.run(
        [*pip, "--python", str(venv / "bin" / "python"), "install", "--no-deps", "--no-index", "-q", str(wheel)],
        check=True,
        capture_output=True,
        text=True,
        cwd=tmp,
        env=env,
    )

    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["WANDB_MODE"] = "offline"
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    return wheel, venv / "bin", env, elsewhere


def run(installed, *command: str, **kwargs) -> subprocess.CompletedProcess:
    _, _, env, elsewhere = installed
    return subprocess.run(
        command,
        capture_output=True,
        text=True,
        env={**env, **kwargs.pop("env", {})},
        cwd=elsewhere,
        timeout=300,
        **kwargs,
    )


def test_wheel_ships_every_config_and_the_console_scripts(installed):
    wheel, bin_dir, _, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    shipped = {name.removeprefix("footsteps/conf/") for name in names if name.startswith("footsteps/conf/")}
    source = {str(path.relative_to(ROOT / "conf")) for path in (ROOT / "conf").rglob("*.yaml")}
    assert source and shipped == source
    entry_points = next(name for name in names if name.endswith(".dist-info/entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    for script in CONSOLE_SCRIPTS:
        assert f"{script} = " in text
        assert (bin_dir / script).is_file()


def test_installed_package_reads_its_own_configs(installed):
    _, bin_dir, _, _ = installed
    out = run(
        installed,
        str(bin_dir / "python"),
        "-c",
        "import footsteps, footsteps.conf_dir as c; print(footsteps.__file__); print(c.conf_dir())",
    )
    assert out.returncode == 0, out.stderr
    module, conf = out.stdout.split()
    venv = bin_dir.parent
    assert Path(module).is_relative_to(venv) and Path(conf) == Path(module).parent / "conf"
    assert (Path(conf) / "config.yaml").is_file()


def test_train_composes_from_the_wheel_with_a_user_config_dir(installed, tmp_path):
    # A user's experiment in a config dir of their own, on top of the shipped `smoke`.
    (tmp_path / "experiment").mkdir()
    (tmp_path / "experiment" / "mine.yaml").write_text("# @package _global_\ndefaults:\n  - smoke\nseed: 7\n")
    out = run(installed, "footsteps-train", "--cfg", "job", f"hydra.searchpath=[file://{tmp_path}]", "experiment=mine")
    assert out.returncode == 0, out.stderr
    assert "\nseed: 7\n" in out.stdout and "experiment: smoke" in out.stdout
    assert "total_frames: 2048" in out.stdout  # from the shipped conf/experiment/smoke.yaml


@pytest.mark.parametrize(
    "script, args, expect",
    [
        ("footsteps-evaluate", ["--cfg", "job", "run=/some/run"], "run: /some/run"),
        ("footsteps-compare", ["--cfg", "job"], "runs: []"),
        ("footsteps-decoders", ["--help"], "usage: footsteps-decoders"),
    ],
)
def test_other_console_scripts_run_from_the_wheel(installed, script, args, expect):
    out = run(installed, script, *args)
    assert out.returncode == 0, out.stderr
    assert expect in out.stdout


def test_bash_tab_completion_through_the_console_script(installed):
    """Hydra's own bash completion function, as `footsteps-train -sc install=bash` installs it."""
    script = run(installed, "footsteps-train", "-sc", "install=bash")
    assert script.returncode == 0, script.stderr
    assert "complete -o nospace -o default -F hydra_bash_completion footsteps-train" in script.stdout
    line = "footsteps-train arch=lo"
    complete = (
        f'{script.stdout}\nCOMP_LINE="{line}"; COMP_POINT={len(line)}; '
        'COMP_WORDS=($COMP_LINE); COMP_CWORD=1; hydra_bash_completion; printf "%s\\n" "${COMPREPLY[@]}"'
    )
    out = run(installed, "bash", "-c", complete)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["arch=locomotion"]
