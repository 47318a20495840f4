"""python -m footsteps.compare over two smoke-trained runs (simple and locomotion)."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest
from PIL import Image

from footsteps.evaluation.comparison import compare_runs
from footsteps.evaluation.joints import TABLE_JOINTS
from footsteps.evaluation.runs import RunError, find_sweep_runs
from footsteps.evaluation.schema import CompareConfig, EvaluateConfig
from footsteps.testing import smoke_run

ARCHS = ("simple", "locomotion")


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A multirun-like folder of two runs that have no evaluation yet."""
    trained = tmp_path_factory.getbasetemp() / "eval_runs"  # shared with test_evaluate
    root = tmp_path_factory.mktemp("multirun")
    for arch in ARCHS:
        run = smoke_run(trained / arch, arch)
        job = shutil.copytree(run, root / f"arch={arch},seed=0", ignore=shutil.ignore_patterns("eval"))
        (job / ".hydra").mkdir(exist_ok=True)
        (job / ".hydra" / "config.yaml").write_text("# hydra's own copy, not a run\n")
    return root


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def evaluate_settings():
    return EvaluateConfig(run="", modes=["forward", "lateral"], episodes=1, max_steps=20, video=False, wandb=False)


def test_compare_two_runs(sweep, tmp_path):
    runs = find_sweep_runs(sweep)
    assert [r.name for r in runs] == ["arch=locomotion,seed=0", "arch=simple,seed=0"]
    assert not any((r / "eval").exists() for r in runs)

    summary = compare_runs(
        CompareConfig(runs=[str(r) for r in runs], out_dir=str(tmp_path / "cmp"), evaluate=evaluate_settings())
    )
    out = tmp_path / "cmp"
    # runs without an evaluation were evaluated into their own eval/ folders
    assert all((r / "eval" / "metrics.json").is_file() for r in runs)
    assert summary["archs"] == ["locomotion", "simple"]  # the thesis's order: General, Locomotion, None
    assert summary["modes"] == ["forward", "lateral"]

    # Table 8.1: one block per architecture, torque then speed, left and right legs
    table = rows(out / "table8_1.csv")
    assert [(r["quantity"], r["low_level_policy"], r["leg"]) for r in table] == [
        (q, arch, leg) for q in ("torque", "speed") for arch in ("Locomotion", "None") for leg in ("Left", "Right")
    ]
    for r in table:
        assert all(np.isfinite(float(r[label])) for label, _ in TABLE_JOINTS)
    assert len(rows(out / "table8_1_runs.csv")) == 8
    spread = rows(out / "table8_1_spread.csv")  # one run per arch: no spread yet, but its rows
    assert [(r["low_level_policy"], r["runs"]) for r in spread][:2] == [("Locomotion", "1"), ("Locomotion", "1")]
    assert all(float(r[label]) == 0.0 for r in spread for label, _ in TABLE_JOINTS)

    # success per mode, per run and per arch
    success = rows(out / "success.csv")
    assert {(r["arch"], r["mode"]) for r in success} == {(a, m) for a in ARCHS for m in ("forward", "lateral")}
    for r in success:
        assert 0 <= float(r["plan_fraction"]) <= 1 and 0 <= float(r["fall_rate"]) <= 1
    assert len(rows(out / "success_by_arch.csv")) == 4

    html = (out / "compare.html").read_text()
    for png in ("learning_curves.png", "success.png"):
        with Image.open(out / png) as img:
            assert (
                img.format == "PNG" and (np.asarray(img.convert("RGB")) != np.asarray(img.convert("RGB"))[0, 0]).any()
            )
        assert f'href="{png}"' in html
    assert "Table 8.1" in html and "Locomotion" in html and "None" in html
    assert "Locomotion (thesis)" in html and "None (thesis)" in html and "140.13" in html  # beside ours
    assert "Locomotion (ours, 1 run)" in html and " ± " in html
    for run in runs:  # each run's own Figs 8.3 / 8.4, from its eval folder
        assert f"{run.name}/eval/plots/fig8_4_foot_phases.png" in html
    assert json.loads((out / "compare.json").read_text())["report"] == "compare.html"


def test_compare_sweep_reads_existing_evaluations(sweep, tmp_path):
    # After test_compare_two_runs (or on its own) every run has or gets an evaluation; the
    # sweep form reads them from <run>/eval/metrics.json and writes to <sweep>/compare.
    for run in find_sweep_runs(sweep):
        if not (run / "eval" / "metrics.json").exists():
            compare_runs(CompareConfig(runs=[str(run)], out_dir=str(tmp_path / run.name), evaluate=evaluate_settings()))
    stamps = {r: (r / "eval" / "metrics.json").stat().st_mtime_ns for r in find_sweep_runs(sweep)}
    summary = compare_runs(
        CompareConfig(sweep=str(sweep), evaluate=evaluate_settings(), curves="seeds", smoothing_window=2)
    )
    assert summary["out_dir"] == str(sweep / "compare")
    assert "line style by seed" in (sweep / "compare" / "compare.html").read_text()
    assert (sweep / "compare" / "compare.html").is_file()
    assert {r["arch"] for r in summary["runs"]} == set(ARCHS)
    assert stamps == {r: (r / "eval" / "metrics.json").stat().st_mtime_ns for r in stamps}  # not re-run


def test_compare_bad_input(tmp_path):
    with pytest.raises(RunError, match="nothing to compare"):
        compare_runs(CompareConfig())
    with pytest.raises(RunError, match="holds no run folders"):
        compare_runs(CompareConfig(sweep=str(tmp_path)))
    (tmp_path / "job").mkdir()
    (tmp_path / "job" / "config.yaml").write_text("arch: {name: simple}\n")
    with pytest.raises(RunError, match=r"job is not a training run folder: missing checkpoints/checkpoint.pt"):
        compare_runs(CompareConfig(sweep=str(tmp_path)))
    with pytest.raises(RunError, match="no complete runs"):
        compare_runs(CompareConfig(sweep=str(tmp_path), skip_incomplete=True))
    with pytest.raises(ValueError, match="curves must be one of"):
        compare_runs(CompareConfig(runs=[str(tmp_path / "job")], curves="bands"))
    with pytest.raises(ValueError, match="smoothing_window must be >= 1"):
        compare_runs(CompareConfig(runs=[str(tmp_path / "job")], smoothing_window=0))
