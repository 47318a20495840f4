"""init_from: a fresh run starts from another run's weights (fine-tuning), counts its own frames,
keeps its own replay buffer, and refuses a checkpoint whose weights mean something else."""

from __future__ import annotations

import pytest
import torch
from test_sac_training import SMALL, make_config

from footsteps.checkpoint import checkpoint_path, load_checkpoint
from footsteps.config_checks import ConfigError, check_config
from footsteps.training.init_from import InitFromError
from footsteps.training.loop import Trainer


def _trained_standing_run(tmp_path):
    from footsteps.train import run_training

    cfg = make_config([*SMALL, "arch=simple", "algo.total_frames=256", "task.planner.mode_probs={standing: 1.0}"])
    run_training(cfg, tmp_path / "standing")
    return checkpoint_path(tmp_path / "standing")


def test_a_run_started_from_a_checkpoint_has_its_weights_and_its_own_frames(tmp_path):
    ckpt = _trained_standing_run(tmp_path)
    saved = load_checkpoint(ckpt)
    cfg = make_config(
        [
            *SMALL,
            "arch=simple",
            "algo.total_frames=256",
            "task.planner.mode_probs={forward: 1.0}",  # what fine-tuning changes
            "algo.actor_lr=1e-4",
            "algo.gamma=0.9",
            "algo.target_entropy=-10",
            "seed=3",
            f"init_from={ckpt}",
        ]
    )
    trainer = Trainer(cfg, tmp_path / "forward")
    try:
        for name, value in saved["policy"].items():
            torch.testing.assert_close(trainer.policy.state_dict()[name], value, rtol=0, atol=0)
        learner = trainer.learner
        settings = {"_value_estimator.gamma", "_target_entropy", "alpha_init"}
        for key, value in saved["learner"]["loss"].items():  # critics, target critics, alpha
            if key not in settings:
                torch.testing.assert_close(learner.loss.state_dict()[key], value, rtol=0, atol=0)
        # ... but this run's own settings, which the learner state holds too
        assert float(learner.loss._value_estimator.gamma) == pytest.approx(0.9)
        assert float(learner.loss._target_entropy) == -10.0
        assert learner.optimizers["actor"].param_groups[0]["lr"] == pytest.approx(1e-4)
        assert saved["learner"]["optimizers"]["actor"]["param_groups"][0]["lr"] != pytest.approx(1e-4)
        moments = saved["learner"]["optimizers"]["critic"]["state"]
        assert moments and learner.optimizers["critic"].state_dict()["state"].keys() == moments.keys()
        assert learner.step_debt == 0.0
        assert trainer.frames == 0 and len(learner.replay) == 0  # its own count, its own buffer
        assert learner.gradient_steps == saved["learner"]["gradient_steps"] > 0
        trainer.train(stop=None)
        assert trainer.frames == 256 and len(learner.replay) == 256
    finally:
        trainer.close()
    again = load_checkpoint(checkpoint_path(tmp_path / "forward"))
    assert again["frames"] == 256 and again["config"]["init_from"] == str(ckpt)
    assert saved["frames"] == load_checkpoint(ckpt)["frames"]  # the source run is untouched
    # ... and the frames its policy had before it, for curves since scratch
    assert saved.get("frames_before", 0) == 0 and again["frames_before"] == saved["frames"] == 256
    _a_run_from_a_fine_tuned_checkpoint_counts_the_whole_chain(tmp_path, checkpoint_path(tmp_path / "forward"))


def _a_run_from_a_fine_tuned_checkpoint_counts_the_whole_chain(tmp_path, fine_tuned):
    """A second generation of init_from: its frames before are both earlier runs', and a
    resume of it reads them back from its own checkpoint."""
    overrides = [*SMALL, "arch=simple", "algo.total_frames=256", "task.planner.mode_probs={forward: 1.0}"]
    trainer = Trainer(make_config([*overrides, f"init_from={fine_tuned}"]), tmp_path / "second")
    try:
        assert trainer.frames == 0 and trainer.frames_before == 512
        trainer.train(stop=None)
    finally:
        trainer.close()
    assert load_checkpoint(checkpoint_path(tmp_path / "second"))["frames_before"] == 512
    resumed = Trainer(make_config([*overrides, f"init_from={fine_tuned}", "resume=true"]), tmp_path / "second")
    try:
        assert (resumed.frames, resumed.frames_before) == (256, 512)
    finally:
        resumed.close()


@pytest.mark.parametrize(
    "override, key",
    [
        ("arch.action_scale=0.25", "arch.action_scale"),
        ("algo.critic_type=mlp", "algo.critic_type"),
        ("env.orientation_frame=spawn", "env.orientation_frame"),
    ],
)
def test_weights_trained_with_other_meaning_settings_are_refused(tmp_path, override, key):
    ckpt = _trained_standing_run(tmp_path)
    cfg = make_config([*SMALL, "arch=simple", "algo.total_frames=256", override, f"init_from={ckpt}"])
    with pytest.raises(InitFromError, match=key) as err:
        Trainer(cfg, tmp_path / "other")
    assert str(ckpt) in str(err.value)
    assert not (tmp_path / "other" / "checkpoints").exists()  # nothing written


def test_init_from_a_missing_file_is_a_config_error(tmp_path):
    cfg = make_config([*SMALL, f"init_from={tmp_path / 'nowhere.pt'}"])
    with pytest.raises(ConfigError, match="init_from=.*does not exist"):
        check_config(cfg)


def test_experiment_fast_finetune_warms_the_critic_of_a_ppo_checkpoint(tmp_path):
    """experiment=fast_finetune from a PPO run of experiment=fast: its first batch trains the
    value function alone, the next one the policy."""
    from test_ppo_trust_region import make_config as ppo_config

    from footsteps.train import run_training

    small = [
        "env.num_envs=2",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=32",
        "algo.total_frames=64",
        "algo.obs_norm_warmup_frames=0",
    ]
    run_training(ppo_config("experiment=fast", *small), tmp_path / "source")
    ckpt = checkpoint_path(tmp_path / "source")
    cfg = ppo_config(
        "experiment=fast_finetune", *small, "algo.total_frames=128", "algo.value_warmup_frames=64", f"init_from={ckpt}"
    )
    assert cfg.algo.obs_norm_preserve and cfg.algo.lr_schedule == "kl_adaptive" and cfg.algo.lr == 3e-5
    seen = []
    trainer = Trainer(cfg, tmp_path / "finetune")
    try:
        trainer.train(stop=None, on_batch=lambda metrics, batch: seen.append(metrics))
    finally:
        trainer.close()
    assert [m["train/value_warmup"] for m in seen] == [1.0, 0.0]
    assert seen[0]["train/kl"] == 0.0 and seen[1]["train/kl"] > 0.0
