"""Small builders the training loop is written over (as in TorchRL's sota PPO script)."""

from __future__ import annotations

from torchrl.envs import RewardSum, TransformedEnv
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from footsteps.config import Config, DecoderConfig
from footsteps.envs import factory
from footsteps.learners.ppo import models
from footsteps.learners.normalization import ReturnNormalizer


def decoder_file(d: DecoderConfig) -> str | None:
    """The local file for decoder `d.name`: decoder.checkpoint, else decoder.checkpoints[name]."""
    unknown = sorted(set(d.checkpoints) - {"locomotion", "general"})
    if unknown:
        raise ValueError(f"decoder.checkpoints has unknown architectures {unknown}: use locomotion, general")
    return d.checkpoint or d.checkpoints.get(d.name)


def make_decoder(d: DecoderConfig):
    """The LowLevelDecoder transform of arch=locomotion|general; None for arch=simple."""
    if d.name is None:  # arch=simple: decoder settings (e.g. of a mixed sweep) do not apply
        return None
    from footsteps.decoders import LowLevelDecoder, resolve_checkpoint

    path = resolve_checkpoint(d.name, decoder_file(d), d.cache_dir, auto_fetch=d.auto_fetch)
    return LowLevelDecoder.from_checkpoint(path, max_latent=d.max_latent)


def make_env(cfg: Config, seed: int | None = None, env_cfg=None) -> TransformedEnv:
    env = factory.make_env(
        env_cfg or cfg.env, cfg.task, cfg.reward, decoder=make_decoder(cfg.decoder), seed=seed,
        device=cfg.device, action_offset=cfg.arch.action_offset, action_scale=cfg.arch.action_scale,
    )
    env.append_transform(RewardSum(in_keys=["reward"], out_keys=["episode_reward"]))
    return env


def make_models(cfg: Config, env: TransformedEnv):
    spec = env.action_spec
    bound = float(spec.space.high.max())
    if abs(bound - cfg.arch.action_bound) > 1e-6:
        raise ValueError(
            f"arch.action_bound={cfg.arch.action_bound} but the env's action box is +-{bound}; "
            "for a decoder arch set decoder.max_latent and arch.action_bound alike"
        )
    observation_size = env.observation_spec["observation"].shape[-1]
    return models.make_models(
        observation_size,
        spec,
        cfg.algo.hidden_sizes,
        cfg.algo.activation,
        cfg.arch.init_std,
        cfg.algo.normalize_observations,
        cfg.algo.ortho_init,
    )


def make_loss(cfg: Config, actor, critic):
    algo = cfg.algo
    advantage = GAE(
        gamma=algo.gamma, lmbda=algo.gae_lambda, value_network=critic, average_gae=False
    )
    loss = ClipPPOLoss(
        actor_network=actor,
        critic_network=critic,
        clip_epsilon=algo.clip_epsilon,
        entropy_bonus=algo.entropy_coef > 0,
        entropy_coeff=algo.entropy_coef,
        critic_coeff=algo.critic_coef,
        loss_critic_type="l2",
        normalize_advantage=True,
    )
    return loss, advantage, ReturnNormalizer(algo.gamma, enabled=algo.normalize_rewards)


def make_mirror_loss(cfg: Config, env: TransformedEnv, actor):
    """The symmetry loss of algo.mirror_coef > 0 (footsteps.learners.mirror), else None."""
    if cfg.algo.mirror_coef <= 0:
        return None
    from footsteps.decoders import LowLevelDecoder
    from footsteps.learners.mirror import MirrorLoss, MirrorMaps
    from footsteps.sim.model import build_humanoid_model

    transforms = getattr(env.transform, "transforms", [env.transform])
    decoder = next((t for t in transforms if isinstance(t, LowLevelDecoder)), None)
    head = actor.module[0].module  # GaussianHead: its net is the mean
    # The maps come from the walker alone: a model of its own, without the task's boxes.
    maps = MirrorMaps(build_humanoid_model(num_step_boxes=0))
    return MirrorLoss(maps, cfg.env.observation_keys, head.net, decoder)
