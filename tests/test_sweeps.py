"""Sweeps: `python -m footsteps.train -m ...` with the basic, joblib and submitit_local launchers.

Real multirun subprocesses on tiny smoke jobs (arch=simple):

* basic launcher, one sweep launched twice into the same hydra.sweep.dir: job 0 finishes, job 1
  crashes (its minibatch does not divide the batch) and the sweep goes on, job 2 is stopped by
  SIGTERM mid-run, which saves it and ends the sweep. The second launch skips job 0, fails job 1
  again and resumes job 2 from its checkpoint to the end; then the summary table has all three.
  Both launches log to wandb (offline): one run per job, the sweep's name as group.
* joblib: two jobs in parallel, each with its share of the cores as its thread budget.
* submitit_local: two jobs, one of them preempted (SIGUSR2, what SLURM/submitit send before a
  time limit or a signalled preemption): it saves, submitit requeues it, and it resumes in the
  same folder from the saved frames to the end.

Plus in-process checks of the pieces: thread budgets, the status logic, the SLURM preset's sbatch
script, the signal hand-off to submitit, and the summary.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
FRAMES_PER_BATCH = 256
TINY = [
    "experiment=smoke",
    "env.num_envs=4",
    f"algo.frames_per_batch={FRAMES_PER_BATCH}",
    "checkpoint_every=1",
]
TIMEOUT = 240  # s for one launch on a busy 2-core machine


def env_vars() -> dict:
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYTHONPATH": path, "WANDB_MODE": "offline", "HYDRA_FULL_ERROR": "1"}


def sweep(sweep_dir: Path, *overrides: str, log: Path, env: dict | None = None) -> subprocess.Popen:
    args = [sys.executable, "-m", "footsteps.train", "-m", *TINY, *overrides, f"hydra.sweep.dir={sweep_dir}"]
    return subprocess.Popen(
        args, cwd=ROOT, env={**env_vars(), **(env or {})}, stdout=open(log, "w"), stderr=subprocess.STDOUT
    )


def wait(proc: subprocess.Popen, log: Path, timeout: float = TIMEOUT) -> int:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail(f"sweep did not finish in {timeout} s:\n{log.read_text()[-4000:]}")


def job_dir(sweep_dir: Path, key: str) -> Path:
    """The one job folder whose name (its overrides) contains `key`."""
    found = [p for p in sweep_dir.iterdir() if p.is_dir() and key in p.name.split(",")]
    assert len(found) == 1, (key, sorted(p.name for p in sweep_dir.iterdir()))
    return found[0]


def status(job: Path) -> dict:
    return json.loads((job / "status.json").read_text())


def steps(job: Path) -> list[int]:
    with open(job / "metrics.csv", newline="") as f:
        return [int(row["step"]) for row in csv.DictReader(f)]


def wait_for_update(sweep_dir: Path, key: str, proc, log: Path, timeout: float = TIMEOUT) -> Path:
    """Until job `key` has logged one update (and saved it); returns its folder."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        jobs = [p for p in sweep_dir.glob("*") if p.is_dir() and key in p.name.split(",")] if sweep_dir.exists() else []
        if jobs and (jobs[0] / "metrics.csv").exists() and steps(jobs[0]):
            return jobs[0]
        if proc.poll() is not None:
            pytest.fail(f"sweep exited ({proc.returncode}) early:\n{log.read_text()[-4000:]}")
        time.sleep(0.05)
    pytest.fail(f"job {key} logged nothing in {timeout} s:\n{log.read_text()[-4000:]}")


# -- basic launcher: crash, stop, re-launch -------------------------------------------------------


@pytest.fixture(scope="module")
def basic_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("basic")
    sweep_dir = root / "arch-sweep"
    jobs = ["arch=simple", "algo.total_frames=1024", "logger=wandb", "algo.minibatch_size=128,100,64"]
    # Launch 1: job 2 (minibatch 64) gets SIGTERM after its first update.
    log1 = root / "launch1.log"
    proc = sweep(sweep_dir, *jobs, log=log1)
    stopped = wait_for_update(sweep_dir, "algo.minibatch_size=64", proc, log1)
    os.kill(status(stopped)["pid"], signal.SIGTERM)
    first = {"returncode": wait(proc, log1), "output": log1.read_text()}
    dirs = {mb: job_dir(sweep_dir, f"algo.minibatch_size={mb}") for mb in (128, 100, 64)}
    first["status"] = {mb: status(d) for mb, d in dirs.items()}
    first["steps"] = {mb: steps(dirs[mb]) for mb in (128, 64)}
    first["metrics_128"] = (dirs[128] / "metrics.csv").read_text()
    # Launch 2: the same command.
    log2 = root / "launch2.log"
    proc = sweep(sweep_dir, *jobs, log=log2)
    second = {"returncode": wait(proc, log2), "output": log2.read_text()}
    second["status"] = {mb: status(d) for mb, d in dirs.items()}
    return {"dir": sweep_dir, "jobs": dirs, "first": first, "second": second}


def test_crashed_job_does_not_stop_the_sweep(basic_sweep):
    first = basic_sweep["first"]
    assert first["status"][128]["state"] == "done", first["output"][-3000:]
    failed = first["status"][100]
    assert failed["state"] == "failed"
    assert "algo.minibatch_size=100 must divide" in failed["error"]
    assert "Traceback" in failed["traceback"] and "check_config" in failed["traceback"]
    # The job after the failed one ran.
    assert first["steps"][64], first["output"][-3000:]


def test_sigterm_saves_the_job_and_ends_the_sweep(basic_sweep):
    first = basic_sweep["first"]
    assert first["returncode"] == 128 + signal.SIGTERM, first["output"][-3000:]
    stopped = first["status"][64]
    assert stopped["state"] == "stopped" and stopped["signal"] == "SIGTERM"
    assert 0 < stopped["frames"] < 1024 and stopped["frames"] % FRAMES_PER_BATCH == 0
    assert first["steps"][64] == list(range(FRAMES_PER_BATCH, stopped["frames"] + 1, FRAMES_PER_BATCH))


def test_relaunch_skips_done_and_resumes_stopped(basic_sweep):
    first, second, jobs = basic_sweep["first"], basic_sweep["second"], basic_sweep["jobs"]
    context = f"statuses: {json.dumps(second['status'], indent=1)[-3000:]}\nlog:\n{second['output'][-4000:]}"
    assert second["returncode"] == 1, context  # job 100 failed again: the sweep says so
    # Done: skipped, nothing rewritten.
    assert "already done (1024 frames), skipping" in second["output"], context
    assert (jobs[128] / "metrics.csv").read_text() == first["metrics_128"]
    assert second["status"][128]["attempts"] == 1, context
    # Failed: tried again (and fails again), the sweep goes on.
    assert second["status"][100]["state"] == "failed" and second["status"][100]["attempts"] == 2, context
    # Stopped: resumed from the saved frames to the end, in the same folder.
    saved = first["status"][64]["frames"]
    resumed = second["status"][64]
    assert resumed["state"] == "done" and resumed["frames"] == 1024, context
    assert resumed["resumed_from"] == saved and resumed["attempts"] == 2, context
    assert f"at {saved} frames" in second["output"], context
    assert steps(jobs[64]) == list(range(FRAMES_PER_BATCH, 1025, FRAMES_PER_BATCH)), (steps(jobs[64]), context)


def test_one_wandb_group_per_sweep_and_a_run_per_job(basic_sweep):
    group = basic_sweep["dir"].name
    run_ids = set()
    for mb in (128, 64):
        job = basic_sweep["jobs"][mb]
        config = OmegaConf.load(job / "config.yaml")
        assert config.logger.group == group
        runs = list((job / "wandb").glob("offline-run-*"))
        assert runs, f"no wandb run in {job}"
        run_ids.add((job / "wandb_run_id").read_text().strip())
    assert len(run_ids) == 2


def test_summary_has_one_row_per_job(basic_sweep):
    with open(basic_sweep["dir"] / "summary.csv", newline="") as f:
        rows = {row["job"]: row for row in csv.DictReader(f)}
    assert len(rows) == 3
    states = {name.split("algo.minibatch_size=")[1].split(",")[0]: row["state"] for name, row in rows.items()}
    assert states == {"128": "done", "100": "failed", "64": "done"}
    done = next(r for r in rows.values() if r["state"] == "done")
    assert int(done["frames"]) == 1024 and float(done["train/episode_length"]) > 0
    assert "must divide" in next(r for r in rows.values() if r["state"] == "failed")["error"]
    assert "| job |" in (basic_sweep["dir"] / "summary.md").read_text()


# -- joblib: parallel jobs with a thread budget ---------------------------------------------------


def test_joblib_three_architectures_in_parallel_with_a_thread_budget(tmp_path):
    """The thesis sweep's shape (arch=simple,locomotion,general), decoders generated."""
    from footsteps.decoders.testing import write_mocapact_checkpoint
    from footsteps.training.collectors import available_cores

    cache = tmp_path / "decoders"  # resolve_checkpoint's cache: $FOOTSTEPS_CACHE/<name>.ckpt
    cache.mkdir()
    for seed, name in enumerate(("locomotion", "general")):
        write_mocapact_checkpoint(cache / f"{name}.ckpt", embed_size=5 + seed, seed=seed)
    sweep_dir, log = tmp_path / "joblib", tmp_path / "joblib.log"
    proc = sweep(
        sweep_dir,
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        "logger=csv",
        "algo.total_frames=512",
        "algo.minibatch_size=128",
        "arch=simple,locomotion,general",
        "seed=0",
        log=log,
        env={"FOOTSTEPS_CACHE": str(cache)},
    )
    assert wait(proc, log) == 0, log.read_text()[-4000:]
    budget = max(1, available_cores() // 2)
    pids = set()
    for arch in ("simple", "locomotion", "general"):
        job = job_dir(sweep_dir, f"arch={arch}")
        assert status(job)["state"] == "done" and status(job)["frames"] == 512, status(job)
        config = OmegaConf.load(job / "config.yaml")
        assert config.arch.name == arch
        assert config.torch_threads == budget and config.env.num_threads == budget
        assert config.logger.group == "joblib"
        pids.add(status(job)["pid"])
    assert len(pids) >= 2  # the jobs ran in separate worker processes
    with open(sweep_dir / "summary.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 3


# -- submitit_local: preempted, requeued, resumed -------------------------------------------------


def test_submitit_local_preempted_job_is_requeued_and_resumes(tmp_path):
    pytest.importorskip("submitit")
    sweep_dir, log = tmp_path / "submitit", tmp_path / "submitit.log"
    proc = sweep(
        sweep_dir,
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        "arch=simple",
        "hydra.launcher.cpus_per_task=1",
        "logger=csv",
        "algo.total_frames=1024",
        "algo.minibatch_size=128",
        "seed=0,1",
        log=log,
    )
    job = wait_for_update(sweep_dir, "seed=0", proc, log)
    first_pid = status(job)["pid"]
    os.kill(first_pid, signal.SIGUSR2)  # submitit's preemption / timeout signal
    assert wait(proc, log) == 0, log.read_text()[-4000:]
    final = status(job)
    assert final["state"] == "done" and final["frames"] == 1024, final
    assert final["attempts"] == 2 and final["pid"] != first_pid
    saved = final["resumed_from"]
    assert 0 < saved < 1024 and saved % FRAMES_PER_BATCH == 0
    # One row per update, no gap or repeat across the requeue: it continued from `saved`.
    assert steps(job) == list(range(FRAMES_PER_BATCH, 1025, FRAMES_PER_BATCH))
    submitit_logs = "".join(p.read_text() for p in (sweep_dir / ".submitit").rglob("*.err"))
    submitit_logs += "".join(p.read_text() for p in (sweep_dir / ".submitit").rglob("*.out"))
    assert "received SIGUSR2" in submitit_logs
    assert "Requeued" in submitit_logs
    assert f"at {saved} frames" in submitit_logs
    other = status(job_dir(sweep_dir, "seed=1"))
    assert other["state"] == "done" and other["frames"] == 1024 and other["attempts"] == 1


# -- Ray (`make test` installs it; skipped where it is missing) --------------------------------


def test_ray_launcher_preset_runs_the_sweep(tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")
    pytest.importorskip(
        "hydra_plugins.hydra_ray_launcher",
        reason="hydra-ray-launcher is not installed (pip install --no-deps hydra-ray-launcher==1.2.2)",
    )
    sweep_dir, log = tmp_path / "ray", tmp_path / "ray.log"
    proc = sweep(
        sweep_dir,
        "hydra.searchpath=[file://launchers/ray]",
        "hydra/launcher=ray_cluster",
        "hydra.launcher.ray.init.address=null",
        "+hydra.launcher.ray.init.num_cpus=2",
        "+hydra.launcher.ray.init.include_dashboard=false",
        "hydra.launcher.ray.remote.num_cpus=1",
        "arch=simple",
        "logger=csv",
        "algo.total_frames=512",
        "algo.minibatch_size=128",
        "seed=0,1",
        log=log,
    )
    assert wait(proc, log) == 0, log.read_text()[-4000:]
    for seed in (0, 1):
        job = job_dir(sweep_dir, f"seed={seed}")
        assert status(job)["state"] == "done" and status(job)["frames"] == 512
        assert OmegaConf.load(job / "config.yaml").torch_threads == 1  # ray.remote.num_cpus


# -- the pieces, in process -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "launcher, expected",
    [
        ({"_target_": "hydra._internal.core_plugins.basic_launcher.BasicLauncher"}, None),
        ({"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs": 4}, 4),
        ({"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs": 3}, 5),
        ({"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs": 64}, 1),
        ({"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs": -1}, 1),
        ({"_target_": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher", "cpus_per_task": 8}, 8),
        (
            {
                "_target_": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher",
                "cpus_per_task": None,
            },
            None,
        ),
        (
            {
                "_target_": "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher",
                "ray": {"remote": {"num_cpus": 2}},
            },
            2,
        ),
    ],
)
def test_thread_budget(launcher, expected):
    from footsteps.training.jobs import thread_budget

    assert thread_budget(OmegaConf.create(launcher), cores=16) == expected


def test_finished_means_done_at_this_total(tmp_path):
    from footsteps.training.jobs import finished, read_status, write_status

    cfg = OmegaConf.create({"algo": {"total_frames": 1024, "frames_per_batch": 256}})
    assert not finished(read_status(tmp_path), cfg)
    write_status(tmp_path, "done", frames=1024)
    assert finished(read_status(tmp_path), cfg)
    cfg.algo.total_frames = 2048  # extended: not finished any more
    assert not finished(read_status(tmp_path), cfg)
    write_status(tmp_path, "stopped", frames=2048)
    assert not finished(read_status(tmp_path), cfg)
    assert not list(tmp_path.glob(".*tmp*"))


def test_slurm_preset_sbatch_script(tmp_path, monkeypatch):
    """The `slurm` preset, mapped to submitit as the plugin does, gives these sbatch lines."""
    submitit = pytest.importorskip("submitit")
    from hydra import compose, initialize_config_dir
    from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf
    from submitit.slurm.slurm import SlurmExecutor

    from footsteps.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(
            "config",
            overrides=["hydra/launcher=slurm", "hydra.launcher.partition=learnlab", f"hydra.sweep.dir={tmp_path}"],
            return_hydra_config=True,
        )
    params = OmegaConf.to_container(cfg.hydra.launcher, resolve=False)
    monkeypatch.setattr(SlurmExecutor, "affinity", staticmethod(lambda: 1))  # no srun here
    # BaseSubmititLauncher.launch: executor options, then shared keys as is, the rest slurm_*.
    executor = submitit.AutoExecutor(folder=tmp_path, cluster="slurm", slurm_max_num_timeout=params["max_num_timeout"])
    base = set(OmegaConf.structured(BaseQueueConf).keys())
    skip = {"_target_", "submitit_folder", "max_num_timeout"}
    executor.update_parameters(
        **{
            (k if k in base else f"slurm_{k}"): ("footsteps" if k == "name" else v)
            for k, v in params.items()
            if k not in skip
        }
    )
    text = executor._executor._make_submission_file_text("python -u -m submitit.core._submit x", "uid")
    for line in (
        "#SBATCH --partition=learnlab",
        "#SBATCH --time=1440",
        "#SBATCH --cpus-per-task=16",
        "#SBATCH --mem=32GB",
        "#SBATCH --signal=USR2@180",
        "#SBATCH --requeue",
    ):
        assert line in text, text
    assert executor._executor.max_num_timeout == 30


class _FakeSubmititHandler:
    """Stands in for submitit's SignalHandler (judged by its module, as submitit's is)."""

    __module__ = "submitit.core.job_environment"

    def __init__(self):
        self.calls = []

    def checkpoint_and_try_requeue(self, signum, frame):
        self.calls.append(signum)


def test_stop_request_hands_the_preemption_signal_to_submitit(monkeypatch):
    from footsteps.training.jobs import hand_on_signal
    from footsteps.training.stop import StopRequest

    fake = _FakeSubmititHandler()
    previous = signal.signal(signal.SIGUSR2, fake.checkpoint_and_try_requeue)
    try:
        with StopRequest() as stop:
            os.kill(os.getpid(), signal.SIGUSR2)
            time.sleep(0.05)
            assert stop and stop.signal == signal.SIGUSR2
            assert fake.calls == []  # the trainer saves first
        assert signal.getsignal(signal.SIGUSR2) == fake.checkpoint_and_try_requeue
        hand_on_signal(stop)
        assert fake.calls == [signal.SIGUSR2]
        # SIGTERM under submitit (bypassed by submitit): saved, then wait for the scheduler.
        monkeypatch.setenv("FOOTSTEPS_SIGTERM_WAIT_S", "0")
        term = StopRequest()
        term.signal, term._previous = signal.SIGTERM, {signal.SIGTERM: fake.checkpoint_and_try_requeue}
        hand_on_signal(term)
        assert fake.calls == [signal.SIGUSR2]
        # Not under submitit: nothing to hand on.
        plain = StopRequest()
        plain.signal, plain._previous = signal.SIGUSR2, {signal.SIGUSR2: signal.SIG_DFL}
        hand_on_signal(plain)
    finally:
        signal.signal(signal.SIGUSR2, previous)


def test_sweep_summary_cli(tmp_path, capsys):
    from footsteps.sweep_summary import main

    for name, state, rows in (("seed=0", "done", [(256, 1.0), (512, 2.5)]), ("seed=1", "failed", [])):
        job = tmp_path / name
        job.mkdir()
        (job / "status.json").write_text(
            json.dumps(
                {
                    "state": state,
                    "frames": rows[-1][0] if rows else 0,
                    "total_frames": 512,
                    "error": "RuntimeError: boom\nmore" if state == "failed" else None,
                    "job": {"overrides": [name]},
                }
            )
        )
        if rows:
            with open(job / "metrics.csv", "w", newline="") as f:
                writer = csv.writer(f)
                writer.writerow(["step", "train/episode_reward", "time/fps"])
                writer.writerows([[s, r, ""] for s, r in rows])
    (tmp_path / ".submitit" / "1").mkdir(parents=True)  # not a job
    assert main([str(tmp_path)]) == 0
    with open(tmp_path / "summary.csv", newline="") as f:
        rows = {row["job"]: row for row in csv.DictReader(f)}
    assert set(rows) == {"seed=0", "seed=1"}
    assert rows["seed=0"]["state"] == "done" and float(rows["seed=0"]["train/episode_reward"]) == 2.5
    assert rows["seed=0"]["time/fps"] == ""  # never logged: blank, not the last blank cell
    assert rows["seed=1"]["error"] == "RuntimeError: boom"
    assert "seed=0" in capsys.readouterr().out
    assert main([str(tmp_path / "missing")]) == 2
    assert main([str(tmp_path), "--check", "--quiet"]) == 1
