"""The env builders every learner shares: make_env (with the decoder of a decoder arch).

Each learner builds its own models and losses (footsteps/learners/<name>/builders.py)."""

from __future__ import annotations

from torchrl.envs import RewardSum, TransformedEnv

from footsteps.config import Config, DecoderConfig
from footsteps.envs import factory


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
        env_cfg or cfg.env,
        cfg.task,
        cfg.reward,
        decoder=make_decoder(cfg.decoder),
        seed=seed,
        device=cfg.device,
        action_offset=cfg.arch.action_offset,
        action_scale=cfg.arch.action_scale,
        action_map=cfg.arch.action_map,
    )
    env.append_transform(RewardSum(in_keys=["reward"], out_keys=["episode_reward"]))
    return env
