"""Runs an attacker or a careless user cannot break (issue: harden runs).

* Files from someone else: a run checkpoint whose pickle calls os.system is refused on resume,
  evaluate and compare, and its marker file never appears; TorchScript archives, FIFOs and
  directories are refused before anything reads them; refused classes are named in Python 3.
* One live job per run folder (a lock); a sweep mapping two jobs to one folder never starts.
* Resume refuses a changed config, and cuts the history back to the checkpoint.
* A stop at any minibatch boundary saves one consistent point.
* Out-of-range config values fail at config time, naming key, value and range.
* A full disk says so, and keeps the previous checkpoint.
"""

from __future__ import annotations

import csv
import os
import pickle
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch
from wandb_records import history, offline_runs, wait_for_step

from footsteps.checkpoint import (
    CheckpointDiskFullError,
    checkpoint_path,
    load_checkpoint,
    save_checkpoint,
)
from footsteps.config_checks import ConfigError, check_config
from footsteps.run_folder import LOCK_FILE as LOCK_NAME
from footsteps.safe_files import UnsafeFileError
from footsteps.testing import compose_train_config
from footsteps.training.run_lock import RunFolderBusyError, RunLock

ROOT = Path(__file__).resolve().parents[1]
FPB = 64  # frames per batch: 2 envs x 32 steps


def tiny(run_dir: Path, *extra: str) -> list[str]:
    return [
        "experiment=smoke",
        "logger=csv",
        f"run_dir={run_dir}",
        "env.num_envs=2",
        f"algo.frames_per_batch={FPB}",
        "algo.minibatch_size=32",
        f"algo.total_frames={3 * FPB}",
        "algo.hidden_sizes=[32]",
        "algo.target_kl=null",
        "checkpoint_every=1",
        "torch_threads=1",
        *extra,
    ]


def train(run_dir: Path, *extra: str) -> dict:
    from footsteps.train import run_training

    return run_training(compose_train_config(tiny(run_dir, *extra)), run_dir)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("hardening") / "run"
    train(run)
    return run


class RunsCommand:
    """A pickled payload: unpickling it runs `touch marker`."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def plant_payload(run: Path, dest: Path, marker: Path) -> Path:
    """A copy of a real run whose checkpoint also carries the payload (it would still resume)."""
    import shutil

    shutil.copytree(run, dest, ignore=shutil.ignore_patterns(LOCK_NAME))
    state = torch.load(checkpoint_path(dest), weights_only=True)
    state["extra"] = RunsCommand(marker)
    torch.save(state, checkpoint_path(dest))
    return dest


# -- files from someone else ------------------------------------------------------------------


def test_malicious_checkpoint_refused_on_resume(trained, tmp_path):
    marker = tmp_path / "pwned"
    run = plant_payload(trained, tmp_path / "run", marker)
    with pytest.raises(UnsafeFileError, match=r"refusing to load the checkpoint: it references os\.system") as err:
        train(run)
    assert str(checkpoint_path(run)) in str(err.value) and "\n" not in str(err.value)
    assert not marker.exists()


def test_malicious_checkpoint_refused_on_the_command_line(trained, tmp_path):
    marker = tmp_path / "pwned"
    run = plant_payload(trained, tmp_path / "run", marker)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WANDB_MODE": "offline"}
    for module, args in [
        ("footsteps.train", tiny(run, f"hydra.run.dir={tmp_path / 'h'}")),
        (
            "footsteps.evaluate",
            [f"run={run}", "episodes=1", "max_steps=5", "video=false", "wandb=false", f"out_dir={tmp_path / 'eval'}"],
        ),
        ("footsteps.compare", [f"runs=[{run}]", f"out_dir={tmp_path / 'cmp'}"]),
    ]:
        out = subprocess.run(
            [sys.executable, "-m", module, *args], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300
        )
        assert out.returncode != 0, (module, out.stdout[-2000:], out.stderr[-2000:])
        assert "references os.system" in out.stderr + out.stdout, (module, out.stderr[-3000:])
        assert not marker.exists(), f"{module} ran the payload"


def test_malicious_checkpoint_refused_by_evaluate_and_compare(trained, tmp_path):
    from footsteps.evaluation.comparison import compare_runs
    from footsteps.evaluation.pipeline import evaluate_run
    from footsteps.evaluation.runs import RunError
    from footsteps.evaluation.schema import CompareConfig, EvaluateConfig

    marker = tmp_path / "pwned"
    run = plant_payload(trained, tmp_path / "run", marker)
    settings = dict(episodes=1, max_steps=5, video=False, wandb=False)
    with pytest.raises(RunError, match="references os.system"):
        evaluate_run(EvaluateConfig(run=str(run), out_dir=str(tmp_path / "e"), **settings))
    with pytest.raises(RunError, match="references os.system"):
        compare_runs(
            CompareConfig(runs=[str(run)], out_dir=str(tmp_path / "c"), evaluate=EvaluateConfig(run="", **settings))
        )
    assert not marker.exists()


@pytest.mark.parametrize("payload", ["eval", "exec", "protocol2", "import"])
def test_other_payloads_refused(tmp_path, payload):
    marker = tmp_path / "pwned"
    path = tmp_path / "checkpoint.pt"
    command = f"open({str(marker)!r}, 'w')"

    class Payload:
        def __reduce__(self):
            if payload == "import":
                return (__import__, ("os",))
            return ({"eval": eval, "exec": exec, "protocol2": eval}[payload], (command,))

    if payload == "protocol2":
        path.write_bytes(pickle.dumps({"format": 2, "x": Payload()}, protocol=2))
    else:
        torch.save({"format": 2, "x": Payload()}, path)
    with pytest.raises(UnsafeFileError, match=r"refusing to load the checkpoint: it references builtins\."):
        load_checkpoint(path)
    assert not marker.exists()


def test_checkpoint_keeps_only_plain_values(trained):
    # Everything a checkpoint holds loads with weights_only=True: no pickled classes at all.
    state = torch.load(checkpoint_path(trained), weights_only=True)
    assert {"policy", "learner", "rng", "env_rng", "config"} <= set(state)
    assert {"critic", "optimizer", "return_norm"} <= set(state["learner"])


def test_torchscript_archives_refused_before_jit_load(tmp_path, monkeypatch):
    from footsteps.decoders import DecoderCheckpointError, load_decoder_checkpoint

    path = tmp_path / "model.ckpt"
    torch.jit.script(torch.nn.Linear(3, 2)).save(str(path))

    def jit_load_called(*args, **kwargs):  # a spy: torch.load dispatches archives here
        raise AssertionError("torch.jit.load ran")

    monkeypatch.setattr(torch.jit, "load", jit_load_called)
    with pytest.raises(DecoderCheckpointError, match="is a TorchScript archive"):
        load_decoder_checkpoint(path)
    with pytest.raises(UnsafeFileError, match="is a TorchScript archive"):
        load_checkpoint(path)


def _returns_within(fn, seconds: float):
    result = {}

    def target():
        try:
            fn()
        except BaseException as err:  # noqa: BLE001
            result["error"] = err

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "blocked reading a FIFO"
    return result.get("error")


def test_fifo_and_directory_refused(tmp_path):
    from footsteps.decoders import DecoderCheckpointError, DecoderCheckpointNotFoundError, load_decoder_checkpoint

    fifo = tmp_path / "model.ckpt"
    os.mkfifo(fifo)
    err = _returns_within(lambda: load_decoder_checkpoint(fifo), 20)
    assert isinstance(err, DecoderCheckpointError) and "is a FIFO" in str(err)
    err = _returns_within(lambda: load_checkpoint(fifo), 20)
    assert isinstance(err, UnsafeFileError) and "is a FIFO" in str(err)

    folder = tmp_path / "decoder_dir"
    folder.mkdir()
    with pytest.raises(DecoderCheckpointError, match="is a directory") as caught:
        load_decoder_checkpoint(folder)
    assert not isinstance(caught.value, DecoderCheckpointNotFoundError)
    with pytest.raises(UnsafeFileError, match="is a directory"):
        load_checkpoint(folder)


def test_restricted_unpickler_names(tmp_path):
    from footsteps.decoders import DecoderCheckpointError, load_decoder_checkpoint
    from footsteps.decoders.restricted_pickle import restricted_pickle_module

    # Protocol-2 pickles spell builtins as __builtin__ (and bytes via _codecs.encode).
    data = pickle.dumps({"s": {1, 2}, "f": frozenset([3]), "b": b"\x00\xff"}, protocol=2)
    assert b"__builtin__" in data
    assert restricted_pickle_module.loads(data) == {"s": {1, 2}, "f": frozenset([3]), "b": b"\x00\xff"}

    path = tmp_path / "model.ckpt"
    torch.save({"state_dict": {}, "x": RunsCommand(tmp_path / "pwned")}, path)
    with pytest.raises(DecoderCheckpointError, match=r"refusing to unpickle os\.system:") as err:
        load_decoder_checkpoint(path)
    assert "posix" not in str(err.value)
    assert not (tmp_path / "pwned").exists()


# -- one job per run folder -------------------------------------------------------------------


HOLD = """
import sys, time
sys.path.insert(0, {root!r})
from footsteps.training.run_lock import RunLock
lock = RunLock({run!r}).acquire()
print("held", flush=True)
time.sleep(120)
"""


def test_second_job_on_a_held_folder_fails_at_once(tmp_path):
    from footsteps.training.jobs import read_status, train_job

    run = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD.format(root=str(ROOT), run=str(run))], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        cfg = compose_train_config(tiny(run))
        with pytest.raises(RunFolderBusyError, match=f"in use by pid {holder.pid} on host {socket.gethostname()}"):
            train_job(cfg, run)
        assert read_status(run) is None, "the refused job touched the holder's status"
        assert not checkpoint_path(run).exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone (killed, lock left behind): its lock is stale and taken over
    assert (run / LOCK_NAME).exists()
    with RunLock(run) as lock:
        assert lock.holder()["pid"] == os.getpid()
    assert not (run / LOCK_NAME).exists()


def test_lock_from_another_host_expires_after_its_lease(tmp_path):
    lock_file = tmp_path / LOCK_NAME
    lock_file.write_text('{"pid": 1, "host": "some-other-node", "started": "2026-01-01T00:00:00"}')
    with pytest.raises(RunFolderBusyError, match="pid 1 on host some-other-node"):
        RunLock(tmp_path, lease_s=60).acquire()
    old = time.time() - 120
    os.utime(lock_file, (old, old))
    RunLock(tmp_path, lease_s=60).acquire().release()


def test_sweep_sharing_a_folder_never_starts(tmp_path):
    sweep = tmp_path / "sweep"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "footsteps.train",
            "-m",
            "experiment=smoke",
            "logger=csv",
            "torch_threads=1,2",
            f"hydra.sweep.dir={sweep}",
        ],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode != 0
    text = out.stdout + out.stderr
    assert "sends 2 jobs into one folder (experiment=smoke)" in text
    assert "torch_threads=1, torch_threads=2" in text
    assert not sweep.exists() or not any(sweep.iterdir()), "a job started"


def test_sweep_folder_check_passes_distinct_jobs():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs
    from footsteps.training.sweep_folders import job_folders

    register_configs()
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", return_hydra_config=True)
    OmegaConf.set_readonly(cfg, False)
    cfg.hydra.overrides.task = ["seed=0,1", "torch_threads=2", "experiment=smoke"]  # as on the command line
    folders = job_folders(cfg)
    assert sorted(folders) == ["experiment=smoke,seed=0", "experiment=smoke,seed=1"]


# -- resume -----------------------------------------------------------------------------------


def test_resume_with_a_changed_config_is_refused(trained, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    saved_yaml = (run / "config.yaml").read_text()
    for change, listed in [
        ("algo.lr=0.001", "algo.lr: 0.0001 -> 0.001"),
        ("algo.activation=relu", "algo.activation: 'tanh' -> 'relu'"),
        ("seed=3", "seed: 0 -> 3"),
        ("arch.init_std=0.3", "arch.init_std: 0.5 -> 0.3"),
        ("algo.normalize_observations=false", "algo.normalize_observations: True -> False"),
        ("env.observation_keys=[joints_pos,clock]", "env.observation_keys"),
    ]:
        with pytest.raises(RuntimeError, match="refusing to resume") as err:
            train(run, change)
        assert listed in str(err.value), str(err.value)
        assert "new run_dir" in str(err.value) and "resume=false" in str(err.value)
        assert (run / "config.yaml").read_text() == saved_yaml
    # the allowlist: longer training, other logging, threads
    metrics = train(
        run,
        f"algo.total_frames={4 * FPB}",
        "checkpoint_every=2",
        "logger.progress_bar=true",
        "env.num_threads=1",
        "lock_lease_s=100",
    )
    assert load_checkpoint(checkpoint_path(run))["frames"] == 4 * FPB and metrics


class CrashAfter:
    """A stop request that raises (a crash, no final save) on its n-th check."""

    def __init__(self, checks: int):
        self.left = checks

    def __bool__(self):
        self.left -= 1
        if self.left < 0:
            raise RuntimeError("simulated crash")
        return False

    signal = None


class StopAfter(CrashAfter):
    def __bool__(self):
        self.left -= 1
        return self.left < 0


def checks_per_update() -> int:
    return 2 * (FPB // 32) + 1  # epochs x minibatches, then the loop's own check


def test_history_is_cut_back_to_the_checkpoint_on_resume(tmp_path):
    from footsteps.run_folder import claim_run_folder
    from footsteps.training.loop import Trainer

    run = claim_run_folder(tmp_path / "run")  # as train_job and run_training do before a Trainer
    cfg = compose_train_config(tiny(run, "logger=wandb", "checkpoint_every=2", f"algo.total_frames={4 * FPB}"))
    trainer = Trainer(cfg, run)
    try:  # 3 updates logged, checkpoint after the 2nd, crash during the 4th
        with pytest.raises(RuntimeError, match="simulated crash"):
            trainer.train(CrashAfter(3 * checks_per_update() + 1))
    finally:
        trainer.close()
    steps = [int(r["step"]) for r in csv.DictReader((run / "metrics.csv").read_text().splitlines())]
    assert steps == [FPB, 2 * FPB, 3 * FPB]
    assert load_checkpoint(checkpoint_path(run))["frames"] == 2 * FPB

    train(run, "logger=wandb", "checkpoint_every=2", f"algo.total_frames={4 * FPB}")
    steps = [int(r["step"]) for r in csv.DictReader((run / "metrics.csv").read_text().splitlines())]
    assert steps == [FPB, 2 * FPB, 3 * FPB, 4 * FPB]

    wait_for_step(run / "wandb", 4 * FPB)
    files = offline_runs(run / "wandb")
    # two attempts, one run id (two offline folders, unless both started within one second)
    assert 1 <= len(files) <= 2 and len({f.parent.name.rsplit("-", 1)[1] for f in files}) == 1, files
    logged = [step for f in files for step, _ in history(f)]
    assert logged == sorted(set(logged)) and logged[-1] == 4 * FPB, logged


def test_stop_at_any_minibatch_saves_one_point(tmp_path):
    from footsteps.training.loop import Trainer

    minibatch_checks = checks_per_update() - 1
    for check in range(checks_per_update()):
        run = tmp_path / f"run{check}"
        trainer = Trainer(compose_train_config(tiny(run, f"algo.total_frames={2 * FPB}")), run)
        try:
            trainer.train(StopAfter(checks_per_update()))  # one whole update, checkpoint
            first = load_checkpoint(checkpoint_path(run))
            trainer.train(StopAfter(check))  # a stop at boundary `check` of the second update
        finally:
            trainer.close()
        saved = load_checkpoint(checkpoint_path(run))
        # every counter describes the same point: frames, updates, Adam steps, normalizers
        updates = 1 if check < minibatch_checks else 2  # the last check comes after a whole update
        assert saved["updates"] == updates and saved["frames"] == updates * FPB, check
        adam_steps = {float(s["step"]) for s in saved["learner"]["optimizer"]["state"].values()}
        assert adam_steps == {updates * minibatch_checks}, (check, adam_steps)
        assert float(saved["learner"]["return_norm"]["stats.count"]) == pytest.approx(updates * FPB)
        obs_counts = [float(v) for k, v in saved["policy"].items() if k.endswith("stats.count")]
        assert obs_counts and obs_counts == pytest.approx([updates * FPB] * len(obs_counts)), (check, obs_counts)
        if updates == 1:
            for key in ("policy", "critic", "return_norm"):

                def part(state, key=key):
                    return state[key] if key == "policy" else state["learner"][key]

                for name, value in part(first).items():
                    assert torch.equal(part(saved)[name], value), (check, key, name)


# -- configs ----------------------------------------------------------------------------------


BAD_CONFIGS = {
    "algo.minibatch_size=0": ("algo.minibatch_size=0", ">= 1"),
    "checkpoint_every=0": ("checkpoint_every=0", ">= 1"),
    "algo.hidden_sizes=[-4]": ("algo.hidden_sizes=[-4]", "each an integer >= 1"),
    "algo.lr=0": ("algo.lr=0", "> 0"),
    "algo.epochs=0": ("algo.epochs=0", ">= 1"),
    "algo.gamma=1.5": ("algo.gamma=1.5", ">= 0 and <= 1"),
    "algo.gae_lambda=2": ("algo.gae_lambda=2", ">= 0 and <= 1"),
    "algo.clip_epsilon=-0.2": ("algo.clip_epsilon=-0.2", "> 0"),
    "algo.target_kl=-1": ("algo.target_kl=-1", "> 0"),
    "torch_threads=-2": ("torch_threads=-2", ">= 0"),
    "env.observation_keys=[nope]": ("env.observation_keys=['nope'] has unknown keys ['nope']", "joints_pos"),
}


@pytest.mark.parametrize("override", list(BAD_CONFIGS))
def test_bad_config_values_fail_at_config_time(override, tmp_path):
    cfg = compose_train_config(tiny(tmp_path / "run", override))
    key_value, valid = BAD_CONFIGS[override]
    with pytest.raises(ConfigError) as err:
        check_config(cfg)
    assert key_value in str(err.value) and valid in str(err.value), str(err.value)


def test_bad_config_fails_before_the_env_is_built(tmp_path):
    from footsteps.training.loop import Trainer

    run = tmp_path / "run"
    with pytest.raises(ConfigError, match="algo.gamma=1.5"):
        Trainer(compose_train_config(tiny(run, "algo.gamma=1.5")), run)
    assert not (run / "config.yaml").exists() and not (run / LOCK_NAME).exists()
    out = subprocess.run(
        [sys.executable, "-m", "footsteps.train", *tiny(run, "algo.epochs=0"), f"hydra.run.dir={tmp_path / 'h'}"],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode != 0 and "algo.epochs=0 is out of range" in out.stderr
    assert "stand pose" not in out.stdout + out.stderr, "the env was built"


# -- disks and leftovers ----------------------------------------------------------------------


def test_full_disk_is_named_and_keeps_the_previous_checkpoint(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("needs /dev/full")
    path = tmp_path / "checkpoints" / "checkpoint.pt"
    save_checkpoint(path, {"frames": 256})
    tmp = path.with_name(f".checkpoint.pt.tmp-{os.getpid()}")
    tmp.symlink_to("/dev/full")  # every write to the new file fails with ENOSPC, as on a full disk
    with pytest.raises(CheckpointDiskFullError) as err:
        save_checkpoint(path, {"frames": 512, "w": torch.zeros(1000)})
    message = str(err.value)
    assert "the disk is full" in message and str(path.parent) in message
    assert f"the previous checkpoint {path} is intact" in message
    assert load_checkpoint(path, validate=False)["frames"] == 256  # a partial state: only the writer is tested
    assert not tmp.exists()


def test_stale_temporaries_are_removed(trained, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    stale = run / "checkpoints" / ".checkpoint.pt.tmp-999999"
    stale.write_bytes(b"PK partial")
    train(run, f"algo.total_frames={4 * FPB}")
    assert not stale.exists()
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["checkpoint.pt"]


def test_evaluation_is_logged_at_the_runs_frames(trained, tmp_path):
    from footsteps.evaluation.pipeline import evaluate_run
    from footsteps.evaluation.schema import EvaluateConfig

    evaluate_run(
        EvaluateConfig(
            run=str(trained),
            modes=["standing"],
            episodes=1,
            max_steps=5,
            video=False,
            wandb=True,
            out_dir=str(tmp_path / "eval"),
        )
    )
    frames = load_checkpoint(checkpoint_path(trained))["frames"]
    wait_for_step(tmp_path / "eval", frames)
    rows = [row for f in offline_runs(tmp_path / "eval") for row in history(f)]
    assert rows and all(step == frames for step, _ in rows), rows
    assert any(any(k.startswith("eval/") for k in keys) for _, keys in rows)


def test_decoder_setting_that_names_a_directory(tmp_path):
    from footsteps.decoders import DecoderCheckpointError
    from footsteps.rollouts.env import make_decoder

    folder = tmp_path / "decoders"
    folder.mkdir()
    cfg = compose_train_config(["arch=locomotion", f"decoder.checkpoint={folder}"])
    with pytest.raises(DecoderCheckpointError, match="is a directory, not a file"):
        make_decoder(cfg.decoder)
