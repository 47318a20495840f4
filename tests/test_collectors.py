"""collector=single|multiprocess|ray: batches, weight sync, curriculum in workers, errors.

The worker test runs the real training loop (Trainer.train) with 2 worker processes at smoke
sizes, and checks every batch as the loop receives it: its size and layout, and that it was
collected by the trainer's current policy - weights and observation-normalization buffers
synced to the workers after each update - not by the initial one. collector=ray runs the same
test on a local Ray instance (`make test` installs Ray; skipped where it is missing).
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from footsteps.config import register_configs

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
NUM_ENVS, WORKERS, FRAMES_PER_BATCH, UPDATES = 4, 2, 256, 3
SMALL = [
    "experiment=smoke",
    "logger=csv",
    f"env.num_envs={NUM_ENVS}",
    f"algo.frames_per_batch={FRAMES_PER_BATCH}",
    f"algo.total_frames={FRAMES_PER_BATCH * UPDATES}",
    "algo.minibatch_size=128",
    "torch_threads=1",
]

register_configs()


def make_config(overrides=()):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=[*SMALL, *overrides]))


# -- config checks (no env) ------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["collector=multiprocess", "algo.frames_per_batch=260", "algo.minibatch_size=130"], "multiple of"),
        (["collector=multiprocess", "collector.sync=false"], "on-policy"),
        (["collector=multiprocess", "collector.num_workers=0"], "num_workers"),
        (["collector.num_workers=2"], "backend=single"),
        (["collector.backend=mpi"], "collector.backend"),
    ],
)
def test_invalid_collector_settings_fail_clearly(overrides, message):
    from footsteps.training.collectors import validate

    with pytest.raises(ValueError, match=message):
        validate(make_config(overrides))


def test_worker_factories_split_threads_and_seed_apart():
    from footsteps.training.collectors import available_cores, worker_env_factories

    cfg = make_config(["collector=multiprocess", "seed=3"])
    factories = worker_env_factories(cfg, start_frames=768)
    assert len(factories) == WORKERS
    assert {f.frame_scale for f in factories} == {WORKERS}
    assert {f.start_frames for f in factories} == {768}
    assert {f.num_threads for f in factories} == {max(1, available_cores() // WORKERS)}
    assert len({f.seed for f in factories}) == WORKERS
    # A resume point gives other seeds (new episodes), the same point the same ones.
    assert [f.seed for f in worker_env_factories(cfg, 768)] == [f.seed for f in factories]
    assert not {f.seed for f in worker_env_factories(cfg, 1024)} & {f.seed for f in factories}
    threads = worker_env_factories(dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_threads=6)), 0)
    assert {f.num_threads for f in threads} == {3}  # env.num_threads is the run's, split


def test_worker_env_counts_curriculum_frames():
    """A worker's env starts at the trainer's frames and counts num_envs x workers per step."""
    import pickle

    from footsteps.training.collectors import EnvFactory

    cfg = make_config(["collector=multiprocess"])
    factory = pickle.loads(pickle.dumps(EnvFactory(cfg, seed=1, start_frames=1000, frame_scale=WORKERS)))
    env = factory()
    try:
        assert env.base_env.curriculum_frames == 1000
        env.rollout(3, break_when_any_done=False)
        assert env.base_env.curriculum_frames == 1000 + 3 * WORKERS * NUM_ENVS
    finally:
        env.close()
    # In process (collector=single) the env does not count: the trainer sets it.
    from footsteps.rollouts.env import make_env

    env = make_env(cfg, seed=0)
    try:
        env.rollout(2, break_when_any_done=False)
        assert env.base_env.curriculum_frames == 0
    finally:
        env.close()


# -- the loop with workers -------------------------------------------------------------------


def _ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.parametrize(
    "collector",
    [
        "multiprocess",
        pytest.param(
            "ray",
            marks=pytest.mark.skipif(
                not _ray_available(),
                reason="ray is not installed (pip install -e '.[ray]'); collector=ray untested here",
            ),
        ),
    ],
)
def test_training_loop_with_workers(collector, tmp_path, monkeypatch):
    from footsteps.checkpoint import checkpoint_path, load_checkpoint
    from footsteps.training.loop import Trainer
    from footsteps.training.stop import StopRequest

    if collector == "ray":
        monkeypatch.setenv("PYTHONPATH", str(ROOT))  # the actors import footsteps
    cfg = make_config([f"collector={collector}", f"collector.num_workers={WORKERS}"])
    trainer = Trainer(cfg, tmp_path)
    initial_policy = copy.deepcopy(trainer.policy)
    seen = []
    real_update = trainer.learner.update

    def checked_update(data, stop):
        steps = FRAMES_PER_BATCH // (WORKERS * NUM_ENVS)
        assert data.shape == torch.Size([WORKERS * NUM_ENVS, steps])  # [envs of all workers, time]
        assert data.numel() == FRAMES_PER_BATCH
        obs = data.select("observation").clone()
        with torch.no_grad():
            current = trainer.policy(obs.clone())["loc"]  # the mean; the sample beside it is unused
            initial = initial_policy(obs.clone())["loc"]
        # Collected by the trainer's policy as it is now (weights and normalization buffers).
        torch.testing.assert_close(data["loc"], current, rtol=1e-5, atol=1e-5)
        seen.append(not torch.allclose(data["loc"], initial, rtol=1e-4, atol=1e-4))
        return real_update(data, stop)

    trainer.learner.update = checked_update
    try:
        with StopRequest() as stop:
            metrics = trainer.train(stop)
    finally:
        trainer.close()
    assert len(seen) == UPDATES
    assert seen[0] is False and all(seen[1:]), "batches after an update must use the new policy"
    assert trainer.frames == FRAMES_PER_BATCH * UPDATES
    assert load_checkpoint(checkpoint_path(tmp_path))["frames"] == FRAMES_PER_BATCH * UPDATES
    assert metrics["time/collect_fps"] > 0
