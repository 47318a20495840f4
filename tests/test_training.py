"""`experiment=smoke` end to end, in process, for the three architectures.

One short run per architecture (module-scoped, shared by the tests): the decoder archs on
generated checkpoints in MoCapAct's format; arch=general logs to wandb (offline) as well as
metrics.csv. A fourth run with a tiny target KL checks the early stop.
"""

from __future__ import annotations

import copy
import csv
import math
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from footsteps.config import register_configs

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
ARCHS = ("simple", "locomotion", "general")
EMBED = {"locomotion": 5, "general": 8}
REWARD_TERMS = ("grf", "spd", "step", "orient", "height", "upper", "action", "torque")
NUM_ENVS, FRAMES_PER_BATCH, UPDATES = 4, 256, 2
TOTAL = FRAMES_PER_BATCH * UPDATES
# experiment=smoke at smaller sizes; one torch thread: the physics threads use the other core.
SMALL = [
    "experiment=smoke",
    f"env.num_envs={NUM_ENVS}",
    f"algo.frames_per_batch={FRAMES_PER_BATCH}",
    f"algo.total_frames={TOTAL}",
    "algo.minibatch_size=128",
    "torch_threads=1",
]

register_configs()


def make_config(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=list(overrides)))


def read_metrics(run_dir: Path) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


class InitialWeights:
    """Records the policy's state right after each Trainer is built (before any update)."""

    def __init__(self, monkeypatch):
        from footsteps.training.loop import Trainer

        self.states = []
        original = Trainer.__init__

        def spy(trainer, *args, **kwargs):
            original(trainer, *args, **kwargs)
            self.states.append(copy.deepcopy(trainer.policy.state_dict()))

        monkeypatch.setattr(Trainer, "__init__", spy)


def train(overrides, run_dir: Path):
    from footsteps.train import run_training

    with pytest.MonkeyPatch.context() as mp:
        initial = InitialWeights(mp)
        metrics = run_training(make_config(overrides), run_dir)
    (state,) = initial.states
    return metrics, state


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from footsteps.decoders.testing import write_mocapact_checkpoint

    root = tmp_path_factory.mktemp("training")
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("WANDB_MODE", "offline")
        mp.setenv("WANDB_SILENT", "true")
        for arch in ARCHS:
            overrides = [f"arch={arch}", *SMALL, "logger=wandb" if arch == "general" else "logger=csv"]
            if arch != "simple":
                ckpt, _ = write_mocapact_checkpoint(root / f"{arch}.ckpt", embed_size=EMBED[arch])
                overrides.append(f"decoder.checkpoint={ckpt}")
            run_dir = root / arch
            metrics, initial = train(overrides, run_dir)
            out[arch] = {"dir": run_dir, "metrics": metrics, "initial": initial}
    return out


@pytest.fixture(scope="module")
def kl_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("kl") / "run"
    # 4 epochs x 4 minibatches: without the early stop, 16 steps per update.
    overrides = ["arch=simple", *SMALL, "logger=csv", "algo.target_kl=1e-6", "algo.epochs=4", "algo.minibatch_size=64"]
    train(overrides, run_dir)
    return read_metrics(run_dir)


def checkpoint(run):
    from footsteps.checkpoint import checkpoint_path, load_checkpoint

    return load_checkpoint(checkpoint_path(run["dir"]))


@pytest.mark.parametrize("arch", ARCHS)
def test_final_checkpoint(runs, arch):
    state = checkpoint(runs[arch])
    assert state["frames"] == TOTAL
    assert state["updates"] == UPDATES
    assert state["arch"] == arch
    assert state["config"]["arch"]["name"] == arch
    assert state["config"]["algo"]["total_frames"] == TOTAL
    for key in ("policy", "learner", "rng", "env_rng"):
        assert key in state, key
    assert state["algo"] == "ppo"
    assert {"critic", "optimizer", "return_norm"} <= set(state["learner"])
    assert len(state["env_rng"]) == NUM_ENVS
    assert not list((runs[arch]["dir"] / "checkpoints").glob(".*tmp*")), "temp file left behind"


@pytest.mark.parametrize("arch", ARCHS)
def test_metrics_csv(runs, arch):
    rows = read_metrics(runs[arch]["dir"])
    assert [int(r["step"]) for r in rows] == [FRAMES_PER_BATCH * (i + 1) for i in range(UPDATES)]
    columns = [
        "train/episode_length",
        "train/reward",
        "train/episode_reward",
        *(f"train/reward_terms/{t}" for t in REWARD_TERMS),
        "loss/loss_objective",
        "loss/loss_critic",
        "loss/kl_approx",
        "loss/grad_norm",
        "loss/minibatch_steps",
        "time/fps",
    ]
    for row in rows:
        for col in columns:
            assert col in row and row[col] != "", f"{col} missing at step {row['step']}"
            assert math.isfinite(float(row[col])), f"{col}={row[col]} at step {row['step']}"
        assert float(row["time/fps"]) > 0
        assert 1 <= float(row["train/episode_length"]) <= 100  # smoke truncates at 100 steps
        # train/reward is the weighted sum of the terms (thesis Eq. 5.1), before normalization.
        weights = {
            "grf": 0.15,
            "spd": 0.15,
            "step": 0.45,
            "orient": 0.05,
            "height": 0.05,
            "upper": 0.05,
            "action": 0.05,
            "torque": 0.05,
        }
        expected = sum(w * float(row[f"train/reward_terms/{t}"]) for t, w in weights.items())
        assert math.isclose(float(row["train/reward"]), expected, rel_tol=1e-4, abs_tol=1e-5)
    # run_training returns the last row.
    last = runs[arch]["metrics"]
    assert math.isclose(last["train/reward"], float(rows[-1]["train/reward"]), rel_tol=1e-6)


@pytest.mark.parametrize("arch", ARCHS)
def test_policy_weights_changed(runs, arch):
    initial, final = runs[arch]["initial"], checkpoint(runs[arch])["policy"]
    assert initial.keys() == final.keys()
    params = [k for k in initial if ".stats." not in k]
    assert any(k.endswith("log_std") for k in params)
    unchanged = [k for k in params if torch.equal(initial[k], final[k])]
    assert not unchanged, f"parameters not updated by PPO: {unchanged}"
    for k in params:
        assert torch.isfinite(final[k]).all(), k


@pytest.mark.parametrize("arch", ARCHS)
def test_observation_norm_statistics_in_checkpoint(runs, arch):
    state = checkpoint(runs[arch])
    for part in ("policy", "critic"):  # one ObservationNorm, inside both networks
        weights = state[part] if part == "policy" else state["learner"][part]
        (prefix,) = {k[: -len("stats.count")] for k in weights if k.endswith("stats.count")}
        count, mean, var = (weights[prefix + f"stats.{s}"] for s in ("count", "mean", "var"))
        assert math.isclose(float(count), TOTAL, rel_tol=1e-6), f"{part}: count {float(count)}"
        assert torch.isfinite(mean).all() and torch.isfinite(var).all()
        assert mean.abs().max() > 0.01, f"{part}: mean still at its initial zeros"
        assert (var >= 0).all() and (var - 1).abs().max() > 0.01, f"{part}: var still at its initial ones"
        if part == "policy":
            assert torch.equal(runs[arch]["initial"][prefix + "stats.mean"], torch.zeros_like(mean))
    assert float(state["learner"]["return_norm"]["stats.count"]) > 1.0


def test_wandb_offline_run(runs):
    run_dir = runs["general"]["dir"]
    run_id = (run_dir / "wandb_run_id").read_text().strip()
    folders = list((run_dir / "wandb").glob(f"offline-run-*-{run_id}"))
    assert len(folders) == 1, sorted(p.name for p in (run_dir / "wandb").iterdir())
    (record,) = folders[0].glob(f"run-{run_id}.wandb")
    data = record.read_bytes()
    # The resolved config (as JSON values) and the metrics are in the run's record file.
    cfg = OmegaConf.load(run_dir / "config.yaml")
    assert f'"frames_per_batch":{FRAMES_PER_BATCH}'.encode() in data
    assert b'"name":"general"' in data
    assert f'"checkpoint":"{cfg.decoder.checkpoint}"'.encode() in data
    for key in ("train/reward", "train/reward_terms/step", "loss/loss_objective", "time/fps"):
        assert key.encode() in data, key
    # The CSV is written beside wandb.
    assert len(read_metrics(run_dir)) == UPDATES


def test_config_recorded_in_run_folder(runs):
    cfg = OmegaConf.load(runs["locomotion"]["dir"] / "config.yaml")
    assert cfg.arch.name == "locomotion"
    assert cfg.algo.frames_per_batch == FRAMES_PER_BATCH
    assert Path(cfg.decoder.checkpoint).name == "locomotion.ckpt"


def test_kl_early_stop(kl_run):
    """SB3 semantics: the first minibatch steps (KL 0), the next one has moved past 1.5 x 1e-6."""
    assert len(kl_run) == UPDATES
    for row in kl_run:
        assert float(row["loss/kl_early_stop"]) == 1.0, row["step"]
        assert int(float(row["loss/minibatch_steps"])) == 1, row["loss/minibatch_steps"]
        assert float(row["loss/kl_tested"]) > 0.75e-6  # mean of 0 and the KL that stopped it


def test_diverged_policy_fails_clearly(tmp_path):
    """A NaN in the policy's weights stops training with the env's message, not a crash."""
    from footsteps.training.loop import Trainer
    from footsteps.training.stop import StopRequest

    cfg = make_config(
        [
            "arch=simple",
            "experiment=smoke",
            "logger=none",
            "env.num_envs=2",
            "algo.frames_per_batch=16",
            "algo.total_frames=32",
            "algo.minibatch_size=16",
            "torch_threads=1",
        ]
    )
    trainer = Trainer(cfg, tmp_path / "run")
    try:
        with torch.no_grad():
            list(trainer.policy.parameters())[-1].fill_(float("nan"))
        with StopRequest() as stop, pytest.raises(ValueError, match="NaN or inf .* policy has diverged"):
            trainer.train(stop)
    finally:
        trainer.close()
