"""Every file a run reads is untrusted, and a folder is ours only once we made it (issue 19).

Each hostile or damaged file a reliability probe found is built here and its outcome asserted:
refused with a message that names the file and the fix, or recovered with the reason logged;
nothing leaked, overwritten or hung. Bad overrides are refused early, naming the key, with exit
status 2 and no traceback. None of these tests trains: checkpoints are built by hand.
"""

from __future__ import annotations

import base64
import csv
import errno
import json
import logging
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from footsteps.checkpoint import (
    CheckpointError,
    checkpoint_path,
    load_checkpoint,
    load_state_checked,
    rng_state,
    save_checkpoint,
)
from footsteps.config_checks import ConfigError, config_problems, unknown_keys
from footsteps.run_folder import LOCK_FILE as LOCK_NAME
from footsteps.run_folder import MARKER_FILE, RunFolderError, claim_run_folder
from footsteps.safe_files import UnsafeFileError, confined_path, load_yaml_bounded, read_csv_table
from footsteps.testing import compose_train_config
from footsteps.training.run_lock import RunFolderBusyError, RunLock

ROOT = Path(__file__).resolve().parents[1]
FAST = 5.0  # seconds: what "fails at once" means here, on a loaded machine
SMALL = [
    "experiment=smoke",
    "logger=csv",
    "env.num_envs=2",
    "algo.frames_per_batch=64",
    "algo.minibatch_size=32",
    "algo.total_frames=128",
    "algo.hidden_sizes=[8]",
]


@pytest.fixture(scope="module")
def cfg():
    return compose_train_config(SMALL)


def config_dict(cfg) -> dict:
    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)


def checkpoint_state(cfg, frames: int = 128, **changes) -> dict:
    """What a Trainer saves, by hand: the common entries and a learner's."""
    state = {
        "arch": cfg.arch.name,
        "policy": {"net.weight": torch.ones(2, 3), "net.bias": torch.zeros(2)},
        "frames": frames,
        "updates": 2,
        "rng": rng_state(),
        "env_rng": [],
        "config": config_dict(cfg),
        "learner": {"critic": {"w": torch.ones(3)}, "optimizer": {"state": {}, "param_groups": []}},
    }
    state.update(changes)
    return state


def make_run(path: Path, cfg, frames: int = 128, status: dict | None = None, **changes) -> Path:
    """A run folder as footsteps leaves it: marker, config.yaml, checkpoint, metrics, status."""
    claim_run_folder(path)
    (path / "config.yaml").write_text(OmegaConf.to_yaml(config_dict(cfg)))
    save_checkpoint(checkpoint_path(path), checkpoint_state(cfg, frames, **changes))
    (path / "metrics.csv").write_text("step,train/episode_reward,train/episode_length\n64,0.1,10\n128,0.2,12\n")
    if status is not None:
        (path / "status.json").write_text(json.dumps(status))
    return path


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def cli(module: str, *args: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    environment = {**os.environ, "PYTHONPATH": str(ROOT), "WANDB_MODE": "offline"}
    environment.pop("HYDRA_FULL_ERROR", None)
    environment.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", module, *args], env=environment, cwd=cwd, capture_output=True, text=True, timeout=300
    )


# -- 1. paths read from a run's files stay inside the run ----------------------------------------


PNG = b"\x89PNG\r\n\x1a\n" + b"secret-bytes-" * 20


def test_plot_paths_never_leave_the_run(tmp_path, cfg, caplog):
    from footsteps.evaluation.comparison import _per_run_figures

    secret = tmp_path / "home" / "id_rsa.png"
    secret.parent.mkdir()
    secret.write_bytes(PNG)  # a PNG, so only the path decides
    run = make_run(tmp_path / "run", cfg)
    plots = run / "eval" / "plots"
    plots.mkdir(parents=True)
    (plots / "link.png").symlink_to(secret)
    (plots / "own.png").write_bytes(PNG.replace(b"secret", b"public"))
    metrics = {
        "plots": {
            "fig8_3a_foot_speeds": str(secret),  # absolute
            "fig8_3b_foot_forces": "../../home/id_rsa.png",  # climbs out
            "fig8_4_foot_phases": "plots/link.png",
        }
    }  # a link out
    out = tmp_path / "compare"
    out.mkdir()
    started = time.monotonic()
    with caplog.at_level(logging.WARNING):
        html = _per_run_figures([{"run": str(run), "label": "simple/seed0", "metrics": metrics}], out)
    assert time.monotonic() - started < FAST
    assert base64.b64encode(PNG).decode()[:40] not in html and "secret" not in html
    assert caplog.text.count("leads outside") == 3, caplog.text
    html = _per_run_figures(
        [{"run": str(run), "label": "a", "metrics": {"plots": {"fig8_3a_foot_speeds": "plots/own.png"}}}], out
    )
    assert base64.b64encode(PNG.replace(b"secret", b"public")).decode()[:40] in html

    with pytest.raises(UnsafeFileError, match="leads outside"):
        confined_path(run, "/etc/passwd", "plot")
    assert confined_path(run, "eval/plots/own.png", "plot") == (plots / "own.png").resolve()


def test_an_evaluation_never_redirects_whose_run_it_is(tmp_path, cfg, caplog):
    from footsteps.evaluation.comparison import _metrics_for
    from footsteps.evaluation.schema import CompareConfig

    ours, other = make_run(tmp_path / "ours", cfg), make_run(tmp_path / "other", cfg)
    (ours / "eval").mkdir()
    (ours / "eval" / "metrics.json").write_text(
        json.dumps({"run": str(other), "arch": "simple", "modes": {}, "table_8_1": {}, "plots": {}})
    )
    with caplog.at_level(logging.WARNING):
        run_dir, metrics = _metrics_for(ours, CompareConfig(runs=[str(ours)]))
    assert run_dir == ours and metrics["run"] == str(ours)
    assert "names another run" in caplog.text


# -- 2. a folder is ours only once we made it ----------------------------------------------------


def test_a_foreign_folder_is_refused_untouched(tmp_path, cfg):
    from footsteps.training.jobs import train_job

    mine = tmp_path / "my_project"
    mine.mkdir()
    (mine / "config.yaml").write_text("my: own settings\n")
    (mine / "metrics.csv").write_text("date,revenue\n2024-01-01,100\n")
    before = files_of(mine)
    with pytest.raises(RunFolderError) as err:
        train_job(cfg, mine)
    message = str(err.value)
    assert "config.yaml" in message and "metrics.csv" in message and str(mine) in message
    assert "another run_dir" in message and "resume=force" in message
    assert files_of(mine) == before and sorted(p.name for p in mine.iterdir()) == ["config.yaml", "metrics.csv"]


def test_claiming_folders(tmp_path):
    new = claim_run_folder(tmp_path / "a" / "b")
    assert (new / MARKER_FILE).is_file()
    assert claim_run_folder(new, resume=False) == new  # ours: accepted as it is
    hydra_out = tmp_path / "hydra"  # what Hydra writes before the job runs (run_dir unset)
    (hydra_out / ".hydra").mkdir(parents=True)
    (hydra_out / "train.log").write_text("")
    claim_run_folder(hydra_out)
    old_run = tmp_path / "old"  # a run of a footsteps from before the marker
    old_run.mkdir()
    (old_run / "status.json").write_text("{}")
    with pytest.raises(RunFolderError, match="status.json"):
        claim_run_folder(old_run)
    assert claim_run_folder(old_run, resume="force") == old_run and (old_run / MARKER_FILE).is_file()
    link = tmp_path / "linked"  # a marker that is a link is not ours
    link.mkdir()
    (link / "data").write_text("x")
    (link / MARKER_FILE).symlink_to(tmp_path / "a" / "b" / MARKER_FILE)
    with pytest.raises(RunFolderError, match="not empty"):
        claim_run_folder(link)


def test_filesystem_faults_are_clear_errors(tmp_path, monkeypatch):
    from footsteps.training.jobs import fault_message, is_user_fault

    a_file = tmp_path / "results.txt"
    a_file.write_text("x")
    with pytest.raises(RunFolderError, match="is a file, not a folder"):
        claim_run_folder(a_file)
    with pytest.raises(RunFolderError, match="a part of the path .* is a file"):
        claim_run_folder(a_file / "run")

    real_open = os.open
    for code, said in [
        (errno.ENOSPC, "the disk is full"),
        (errno.EACCES, "permission denied"),
        (errno.EROFS, "read-only"),
    ]:

        def failing_open(path, *args, code=code, **kwargs):
            if str(path).endswith(MARKER_FILE):
                raise OSError(code, os.strerror(code), str(path))
            return real_open(path, *args, **kwargs)

        monkeypatch.setattr(os, "open", failing_open)
        with pytest.raises(RunFolderError, match=said) as err:
            claim_run_folder(tmp_path / f"run{code}")
        assert "run_dir" in str(err.value)
        monkeypatch.setattr(os, "open", real_open)

    # the run folder deleted during training: the metrics logger's next write names it
    import shutil
    from types import SimpleNamespace

    from footsteps.training.metrics_logger import MetricsLogger

    run = claim_run_folder(tmp_path / "doomed")
    logger = MetricsLogger(SimpleNamespace(backend="csv"), run, {}, "doomed")
    logger.log({"a": 1.0}, step=64)
    shutil.rmtree(run)
    with pytest.raises(OSError) as err:
        logger.log({"a": 2.0}, step=128)
    assert is_user_fault(err.value)
    assert "no longer exists (deleted while the job ran?)" in fault_message(err.value, run)
    full = OSError(errno.ENOSPC, "No space left on device", str(run / "metrics.csv"))
    assert is_user_fault(full) and "the disk is full" in fault_message(full, tmp_path)


def test_a_foreign_folder_and_a_file_on_the_command_line(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "metrics.csv").write_text("keep,me\n1,2\n")
    a_file = tmp_path / "notes.txt"
    a_file.write_text("keep me")
    for run_dir, said in [(mine, "refusing to train in"), (a_file, "is a file, not a folder")]:
        out = cli("footsteps.train", *SMALL, f"run_dir={run_dir}", f"hydra.run.dir={tmp_path / 'h'}", cwd=tmp_path)
        assert out.returncode == 2, out.stderr[-3000:]
        assert said in out.stderr and "Traceback" not in out.stderr + out.stdout, out.stderr[-3000:]
    assert sorted(p.name for p in mine.iterdir()) == ["metrics.csv"]
    assert (mine / "metrics.csv").read_text() == "keep,me\n1,2\n" and a_file.read_text() == "keep me"


# -- 3. a finished run is checked before it is skipped -------------------------------------------


def test_a_finished_run_is_checked_before_skipping(tmp_path, cfg, caplog):
    from footsteps.training.jobs import check_finished, finished, read_status, train_job
    from footsteps.training.resume_check import ResumeConfigError

    run = make_run(tmp_path / "run", cfg, frames=128, status={"state": "done", "frames": 128})
    other = compose_train_config([*SMALL, "algo.gamma=0.5"])
    assert finished(read_status(run), other)
    with pytest.raises(ResumeConfigError, match="algo.gamma: 0.99 -> 0.5"):
        train_job(other, run)
    assert read_status(run)["state"] == "done", "the refused job rewrote the status"
    assert check_finished(cfg, run, read_status(run))
    assert train_job(cfg, run) == {}  # the same config: skipped

    # a status that claims 1e9 frames is not believed: the checkpoint holds 64
    liar = make_run(tmp_path / "liar", cfg, frames=64, status={"state": "done", "frames": 10**9})
    with caplog.at_level(logging.WARNING):
        assert not check_finished(cfg, liar, read_status(liar))
    assert "says done at 1000000000 frames, but its checkpoint holds 64" in caplog.text


# -- 4. bounded YAML ------------------------------------------------------------------------------


def billion_laughs(levels: int = 9) -> str:
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "content,said",
    [
        (billion_laughs(), "uses a YAML alias"),
        ("x: " + "[" * 50_000, "nested too deeply|not valid YAML"),
        ("x: " + "y" * 2_000_000 + "\n", "larger than"),
        ("a: !!python/object/apply:os.system ['touch pwned']\n", "not valid YAML"),
        ("arch: {name: simple}\nrun_dir: ${oc.env:HOME}\n", "is an interpolation"),
    ],
)
def test_hostile_config_yaml_fails_at_once(tmp_path, cfg, content, said):
    from footsteps.evaluation.runs import RunError, load_run

    run = make_run(tmp_path / "run", cfg)
    (run / "config.yaml").write_text(content)
    started = time.monotonic()
    with pytest.raises(RunError, match=said) as err:
        load_run(run)
    assert time.monotonic() - started < FAST
    assert str(run / "config.yaml") in str(err.value)
    assert not (tmp_path / "pwned").exists()


def test_bounded_yaml_reads_plain_configs(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("a: 1\nb: [x, 2.5]\nc: {d: null, e: true}\n")
    assert load_yaml_bounded(path, "config") == {"a": 1, "b": ["x", 2.5], "c": {"d": None, "e": True}}


# -- 5. metrics.csv keeps only complete rows ------------------------------------------------------


def test_a_torn_last_row_is_dropped_on_resume(tmp_path, caplog):
    from types import SimpleNamespace

    from footsteps.training.metrics_logger import MetricsLogger

    run = claim_run_folder(tmp_path / "run")
    (run / "metrics.csv").write_bytes(b"step,train/reward\r\n5,0.1\r\n10,0.2\r\n15")  # killed mid-row
    with caplog.at_level(logging.WARNING):
        logger = MetricsLogger(SimpleNamespace(backend="csv"), run, {}, "run", resume_step=10)
    assert "torn" in caplog.text
    logger.log({"train/reward": 0.3}, step=2560)
    steps = [row["step"] for row in csv.DictReader((run / "metrics.csv").read_text().splitlines())]
    assert steps == ["5", "10", "2560"]  # not 152560


def test_an_overlong_csv_field_is_dropped_everywhere(tmp_path, caplog):
    from types import SimpleNamespace

    from footsteps.evaluation.learning_curves import read_curves
    from footsteps.sweep_summary import summarize
    from footsteps.training.metrics_logger import MetricsLogger

    job = tmp_path / "sweep" / "seed=0"
    job.mkdir(parents=True)
    claim_run_folder(job)
    huge = "9" * 200_000  # over the csv module's 128 KB field limit
    (job / "metrics.csv").write_text(f"step,train/episode_reward\n64,0.5\n128,{huge}\n192,0.7\n")
    (job / "status.json").write_text(json.dumps({"state": "done", "frames": 192}))
    started = time.monotonic()
    rows = summarize(tmp_path / "sweep")
    assert rows[0]["train/episode_reward"] == 0.7
    steps, values = read_curves(job / "metrics.csv")["train/episode_reward"]
    assert list(steps) == [64, 192] and list(values) == [0.5, 0.7]
    with caplog.at_level(logging.WARNING):
        MetricsLogger(SimpleNamespace(backend="csv"), job, {}, "job", resume_step=192)
    assert "longer than" in caplog.text
    assert [r["step"] for r in read_csv_table(job / "metrics.csv")[1]] == ["64", "192"]
    assert time.monotonic() - started < FAST


def test_a_csv_that_is_not_a_metrics_table_is_moved_aside(tmp_path):
    from types import SimpleNamespace

    from footsteps.training.metrics_logger import MetricsLogger

    run = claim_run_folder(tmp_path / "run")
    (run / "metrics.csv").write_text("date,revenue\n2024,1\n")
    MetricsLogger(SimpleNamespace(backend="csv"), run, {}, "run").log({"a": 1.0}, step=64)
    aside = [p for p in run.iterdir() if p.name.startswith("metrics.csv.damaged-")]
    assert len(aside) == 1 and aside[0].read_text() == "date,revenue\n2024,1\n"
    assert (run / "metrics.csv").read_text().splitlines() == ["step,a", "64,1.0"]


# -- 6. malformed bookkeeping files ---------------------------------------------------------------


@pytest.mark.parametrize(
    "content",
    [
        "[1, 2]",
        '{"state": "done", "frames": "abc"}',
        "null",
        "{not json",
        '{"state": "done", "frames": 1e400, "attempts": -3}',
    ],
)
def test_a_malformed_status_is_recovered(tmp_path, cfg, content, caplog):
    from footsteps.sweep_summary import job_row
    from footsteps.training.jobs import finished, read_status, write_status

    run = claim_run_folder(tmp_path / "run")
    (run / "status.json").write_text(content)
    with caplog.at_level(logging.WARNING):
        status = read_status(run)
    assert status is None or ("frames" not in status and "attempts" not in status)
    assert content == "null" or "status.json" in caplog.text
    assert not finished(status, cfg)
    row = job_row(run, tmp_path, ["train/reward"])
    assert row["frames"] == "" and row["attempts"] == ""
    write_status(run, "running", frames=0)
    assert read_status(run)["state"] == "running"


@pytest.mark.parametrize("content", ["[1]", "null", '{"pid": -1, "host": "x"}', '{"pid": true}', "", "\x00" * 10])
def test_a_damaged_lock_is_taken_over_once_old(tmp_path, content, caplog):
    lock = tmp_path / LOCK_NAME
    lock.write_text(content)
    with pytest.raises(RunFolderBusyError, match="unreadable"):  # maybe being written just now
        RunLock(tmp_path).acquire()
    old = time.time() - 60
    os.utime(lock, (old, old))
    with caplog.at_level(logging.WARNING):
        held = RunLock(tmp_path).acquire()
    assert "damaged" in caplog.text and held.holder()["pid"] == os.getpid()
    held.release()
    assert not lock.exists()


def test_a_reused_pid_does_not_hold_the_lock(tmp_path, caplog):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock = tmp_path / LOCK_NAME
        host = socket.gethostname()
        # a live pid that is not the process that took the lock: another start time
        lock.write_text(
            json.dumps({"pid": sleeper.pid, "host": host, "started": "2020-01-01T00:00:00", "proc_start": 1})
        )
        with caplog.at_level(logging.WARNING):
            RunLock(tmp_path).acquire().release()
        assert "now another process" in caplog.text
        # a lock of an older footsteps (no start time) written before that process began
        lock.write_text(json.dumps({"pid": sleeper.pid, "host": host, "started": "2020-01-01T00:00:00"}))
        RunLock(tmp_path).acquire().release()
        # the process that really holds it still does
        holder = subprocess.Popen(
            [
                sys.executable,
                "-c",
                f"import sys, time; sys.path.insert(0, {str(ROOT)!r}); "
                f"from footsteps.training.run_lock import RunLock; RunLock({str(tmp_path)!r}).acquire(); "
                "print('held', flush=True); time.sleep(60)",
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert holder.stdout.readline().strip() == "held"
            with pytest.raises(RunFolderBusyError, match=f"pid {holder.pid}"):
                RunLock(tmp_path).acquire()
        finally:
            holder.kill()
            holder.wait()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_summary_cells_never_start_a_formula(tmp_path):
    from footsteps.sweep_summary import main

    job = tmp_path / "sweep" / "seed=0"
    job.mkdir(parents=True)
    (job / "metrics.csv").write_text('step,"=HYPERLINK(""http://x"",""y"")",train/reward\n64,1,-0.5\n')
    (job / "status.json").write_text(json.dumps({"state": "failed", "frames": 64, "error": "@SUM(A1)"}))
    assert main([str(tmp_path / "sweep"), "--metrics", "all", "--quiet"]) == 0
    with open(tmp_path / "sweep" / "summary.csv", newline="") as f:
        header, row = list(csv.reader(f))
    assert '\'=HYPERLINK("http://x","y")' in header and not any(c.startswith("=") for c in header)
    assert row[header.index("train/reward")] == "-0.5"  # numbers stay numbers
    assert row[header.index("error")] == "'@SUM(A1)"


def test_summary_check_on_a_folder_without_jobs_fails(tmp_path, capsys):
    from footsteps.sweep_summary import main

    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty"), "--check", "--quiet"]) == 1
    assert "no jobs under" in capsys.readouterr().err


# -- 7. one checkpoint validation ------------------------------------------------------------------


@pytest.mark.parametrize(
    "change,said",
    [
        ({"frames": "abc"}, r"'frames' entry is 'abc', but must be an integer >= 0"),
        ({"updates": -1}, r"'updates' entry is -1"),
        ({"frames_before": 1.5}, r"'frames_before' entry is 1.5, but must be an integer >= 0"),
        ({"policy": [1, 2]}, r"'policy' entry is \[1, 2\], but must be a dict of tensors"),
        ({"config": "x"}, r"'config' entry"),
        ({"learner": 3}, r"'learner' entry is 3, but must be a dict"),
        ({"arch": "general"}, r"says arch='general' but its own config says arch='simple'"),
        ({"policy": {"net.weight": torch.tensor([1.0, float("nan")])}}, r"policy\['net.weight'\] holds 1 non-finite"),
        (
            {"learner": {"optimizer": {"state": {0: {"exp_avg": torch.tensor([math.inf])}}}}},
            r"learner\['optimizer'\]\['state'\]\[0\]\['exp_avg'\] holds 1 non-finite",
        ),
    ],
)
def test_a_damaged_checkpoint_is_one_clear_error(tmp_path, cfg, change, said):
    path = save_checkpoint(tmp_path / "checkpoints" / "checkpoint.pt", checkpoint_state(cfg, **change))
    with pytest.raises(CheckpointError, match=said) as err:
        load_checkpoint(path)
    message = str(err.value)
    assert str(path) in message and "\n" not in message and "resume=false" in message
    if "non-finite" in said:
        assert "the checkpoint is damaged" in message and "not a problem of the settings" in message


def test_a_checkpoint_missing_an_entry(tmp_path, cfg):
    from footsteps.checkpoint import checkpoint_entry

    state = checkpoint_state(cfg)
    del state["rng"]
    path = save_checkpoint(tmp_path / "checkpoint.pt", state)
    with pytest.raises(CheckpointError, match="has no 'rng' entry"):
        load_checkpoint(path)
    state = checkpoint_state(cfg)
    with pytest.raises(CheckpointError, match=r"has no learner\['return_norm'\] entry"):
        checkpoint_entry(state, path, "learner", "return_norm")
    assert checkpoint_entry(state, path, "learner", "critic", kind=dict) is state["learner"]["critic"]


def test_loading_a_state_that_does_not_fit(tmp_path):
    path = tmp_path / "checkpoint.pt"
    net = torch.nn.Linear(3, 2)
    with pytest.raises(CheckpointError, match=r"cannot load the critic .*size mismatch .*another run_dir"):
        load_state_checked(net, {"weight": torch.ones(4, 3), "bias": torch.zeros(2)}, "the critic", path)
    with pytest.raises(CheckpointError, match=r"cannot load the critic .*Missing key"):
        load_state_checked(net, {"weight": torch.ones(2, 3)}, "the critic", path)
    with pytest.raises(CheckpointError, match=r"the critic in the checkpoint is 'abc', not a state dict"):
        load_state_checked(net, "abc", "the critic", path)
    optimizer = torch.optim.Adam(net.parameters())
    with pytest.raises(CheckpointError, match=str(path)):
        load_state_checked(optimizer, {"state": {}}, "the optimizer", path)
    other = torch.optim.Adam(torch.nn.Linear(4, 2).parameters())
    other.zero_grad()
    torch.nn.Linear(4, 2)
    for p in other.param_groups[0]["params"]:
        p.grad = torch.ones_like(p)
    other.step()
    with pytest.raises(CheckpointError, match=r"'exp_avg' state has shape \(2, 4\) for a parameter of shape \(2, 3\)"):
        load_state_checked(optimizer, other.state_dict(), "the optimizer", path)
    load_state_checked(net, torch.nn.Linear(3, 2).state_dict(), "the critic", path)


# -- 8. every setting checked early, in one place ---------------------------------------------------


def composed(*overrides: str, base: list[str] = SMALL):
    from hydra import compose, initialize_config_dir

    from footsteps.conf_dir import conf_dir
    from footsteps.config import register_configs

    register_configs()
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        return compose("config", overrides=[*base, *overrides])


BAD_OVERRIDES = {
    "+foo=1": "foo is not a setting",
    "+algo.learnig_rate=0.5": "algo.learnig_rate is not a setting",
    "env.termination.min_root_height=nan": "env.termination.min_root_height=nan is not a finite number",
    "logger.video_mode=bogus": "logger.video_mode='bogus' is not one of",
    "reward.terms.grf.weight=nan": "reward.terms.grf.weight=nan is not a finite number",
    "reward.terms.grf.weight=inf": "reward.terms.grf.weight=inf is not a finite number",
    "algo.total_frames=100000000000000000000": "algo.total_frames=1e+20 is above the bound of 1e+12",
    "device=tpu": "device='tpu' is not a device",
    "env.randomization.spawn_xy=-1": "env.randomization.spawn_xy=-1.0 is out of range",
    "task.phase.shrink=0.7": "task.phase.shrink must be in (0, 0.5)",
    "task.planner.step_length=0": "task.planner.step_length must be > 0",
    "env.backend=bogus": "env.backend must be one of",
    "resume=maybe": "resume='maybe' is not one of true, false, force",
    "algo.lr=inf": "algo.lr=inf is not a finite number",
}


@pytest.mark.parametrize("override", list(BAD_OVERRIDES))
def test_bad_overrides_are_refused_naming_the_key(override):
    dcfg = composed(override)
    problems = unknown_keys(dcfg) + config_problems(dcfg)
    assert any(BAD_OVERRIDES[override] in p for p in problems), problems


def test_cuda_without_a_gpu_names_the_fix():
    if torch.cuda.is_available():
        pytest.skip("a GPU is visible")
    problems = config_problems(composed("device=cuda"))
    assert any("device=cuda but torch sees no CUDA GPU" in p and "device=cpu" in p for p in problems), problems


def test_the_good_config_passes_and_free_form_keys_are_free():
    assert config_problems(composed()) == []
    assert unknown_keys(composed("+extra.note=hi", "+reward.terms.step.params.x=1")) == []
    assert config_problems(composed("resume=force")) == []


def test_sac_settings_are_checked_when_sac_runs():
    from footsteps.config_checks import _sac_problems

    values = {
        "algo.variant": "crossq",
        "algo.critic_type": "layernorm",
        "algo.batch_size": 256,
        "algo.buffer_size": 100,
        "algo.target_entropy": "lots",
        "algo.max_grad_norm": None,
        "algo.critic_hidden_sizes": [256],
    }
    problems = _sac_problems(lambda key, default=None: values.get(key, default))
    text = " ".join(problems)
    assert "crossq needs algo.critic_type=batchrenorm" in text
    assert "algo.buffer_size=100 must be at least algo.batch_size=256" in text
    assert "algo.target_entropy='lots'" in text
    sac = config_dict(compose_train_config(SMALL))
    sac["algo"] = {
        "name": "sac",
        "total_frames": 128,
        "frames_per_batch": 64,
        "gamma": 0.99,
        "mirror_coef": 0.0,
        "hidden_sizes": [8],
        "activation": "relu",
        "utd_ratio": 0.0,
        "batch_size": 0,
        "tau": 1.5,
        "actor_lr": float("nan"),
        "epochs": 0,
    }
    problems = " ".join(config_problems(sac))
    assert "algo.utd_ratio=0.0 is out of range" in problems and "algo.tau=1.5" in problems
    assert "algo.actor_lr=nan is not a finite number" in problems
    assert "algo.epochs" not in problems  # a PPO setting: not checked for SAC
    assert config_problems(composed("algo=sac", base=[])) == []
    problems = " ".join(
        config_problems(composed("algo=sac", "algo.tau=2", "algo.variant=crossq", "algo.critic_lr=inf", base=[]))
    )
    assert "algo.tau=2.0 is out of range" in problems and "crossq needs" in problems
    assert "algo.critic_lr=inf is not a finite number" in problems


def test_unknown_keys_inside_lists_of_settings():
    dcfg = composed(
        "task.mode_curriculum.stages=[{frames: 0, mode_probs: {forward: 1.0}}]",
        "+task.mode_curriculum.stages.0.bogus=1",
    )
    assert unknown_keys(dcfg) == [
        "task.mode_curriculum.stages[0].bogus is not a setting: "
        "task.mode_curriculum.stages[0] has only frames, mode_probs"
    ]


def test_dataclass_checks_go_through_config_checks():
    from footsteps.envs.config import EnvConfig
    from footsteps.task.phase import PhaseConfig
    from footsteps.task.planner import PlannerConfig

    with pytest.raises(ConfigError, match="env.num_envs must be >= 1"):
        EnvConfig(num_envs=0)
    with pytest.raises(ConfigError, match="task.phase.shrink must be in"):
        PhaseConfig(shrink=0.9)
    with pytest.raises(ConfigError, match="task.planner.mode_probs has unknown modes"):
        PlannerConfig(mode_probs={"moonwalk": 1.0})


@pytest.mark.parametrize(
    "override,said",
    [
        ("+foo=1", "foo is not a setting"),
        ("reward.terms.grf.weight=nan", "reward.terms.grf.weight=nan is not a finite number"),
        ("device=tpu", "device='tpu' is not a device"),
        ("env.randomization.spawn_xy=-1", "env.randomization.spawn_xy=-1.0 is out of range"),
        ("task.phase.shrink=0.7", "task.phase.shrink must be in (0, 0.5)"),
    ],
)
def test_bad_overrides_on_the_command_line(tmp_path, override, said):
    run = tmp_path / "run"
    out = cli("footsteps.train", *SMALL, override, f"run_dir={run}", f"hydra.run.dir={tmp_path / 'h'}", cwd=tmp_path)
    assert out.returncode == 2, out.stderr[-3000:]
    assert said in out.stderr, out.stderr[-3000:]
    assert "Traceback" not in out.stderr + out.stdout
    assert len([line for line in out.stderr.splitlines() if line.startswith("error:")]) == 1
    assert not checkpoint_path(run).exists()


def test_full_error_shows_the_traceback(tmp_path):
    out = cli(
        "footsteps.train",
        *SMALL,
        "device=tpu",
        f"run_dir={tmp_path / 'run'}",
        f"hydra.run.dir={tmp_path / 'h'}",
        cwd=tmp_path,
        env={"HYDRA_FULL_ERROR": "1"},
    )
    assert out.returncode != 0 and "Traceback" in out.stderr and "ConfigError" in out.stderr


def test_a_learner_load_that_fails_is_one_clear_error(tmp_path):
    from footsteps.checkpoint import checked_load

    path = tmp_path / "checkpoint.pt"
    state = {"critic": {}}  # no "optimizer": what a learner's load_state_dict meets
    with (
        pytest.raises(CheckpointError, match=r"cannot load the learner's state .*missing entry 'optimizer'"),
        checked_load("the learner's state", path),
    ):
        state["optimizer"]
