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
    """The LowLevelDecoder transform of arch=locomotion|general; None for arch=simple.

    Args:
        d: the run's decoder section (cfg.decoder). `d.name`: the released MoCapAct decoder,
            locomotion | general, or None (arch=simple: no decoder, every other setting ignored).
            The file is `d.checkpoint` when set, else `d.checkpoints[d.name]` when set, else
            `<d.cache_dir>/<d.name>.ckpt` (cache_dir None: $FOOTSTEPS_CACHE, else
            ~/.cache/footsteps/decoders), downloaded first when missing and `d.auto_fetch`.
            `d.max_latent`: the half-width of the policy's latent action box.

    Returns:
        A frozen LowLevelDecoder (a torchrl Transform, its weights outside the env's state_dict):
        forward, it keeps the decoder's raw observation entries in "decoder_proprio"; inverse, it
        reads the latent "action" (spec: a Bounded box of +-d.max_latent, the decoder's embed
        size wide; the latent clipped to it) and writes the base env's 56 joint targets in
        [-1, 1] into "action". None when `d.name` is None.

    Raises:
        ValueError: `d.checkpoints` names an architecture other than locomotion / general,
            `d.name` is not a released decoder and no file is given, or `d.max_latent` <= 0.
        DecoderFetchError: (a RuntimeError) the given file does not exist, or the cached one is
            missing and `d.auto_fetch` is off, or the download fails.
    """
    if d.name is None:  # arch=simple: decoder settings (e.g. of a mixed sweep) do not apply
        return None
    from footsteps.decoders import LowLevelDecoder, resolve_checkpoint

    path = resolve_checkpoint(d.name, decoder_file(d), d.cache_dir, auto_fetch=d.auto_fetch)
    return LowLevelDecoder.from_checkpoint(path, max_latent=d.max_latent)


def make_env(cfg: Config, seed: int | None = None, env_cfg=None) -> TransformedEnv:
    """The env of a run's config: footsteps.envs.factory.make_env's, plus per-episode reward sums.

    The decoder is make_decoder(cfg.decoder); the task, reward, device and arch.action_offset /
    action_scale / action_map come from `cfg`.

    Args:
        cfg: the run's composed Config.
        seed: seeds the base env's per-simulation random streams (None: fresh OS entropy).
        env_cfg: an EnvConfig used in place of cfg.env (collector workers pass cfg.env with their
            own num_threads); None: cfg.env.

    Returns:
        The TransformedEnv of factory.make_env (batch size [env.num_envs]; the policy reads
        "observation" and writes "action", [-1, 1]^56 for arch=simple or the +-decoder.max_latent
        latent box; "reward" is the weighted sum) with a RewardSum appended that writes
        "episode_reward" (the return so far) and ("episode_reward_terms", name), the unweighted
        sum of each non-zero-weight term, both reset at each episode start. `env.base_env` is
        the FootstepEnv.

    Raises:
        ValueError: a bad arch.action_offset / action_map, arch settings or reward
            params.mean_action that do not fit a decoder arch (factory.make_env), or a bad decoder
            setting (make_decoder).
        DecoderFetchError: the decoder's checkpoint cannot be found or fetched (make_decoder).
    """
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
        action_joints=cfg.arch.action_joints,
    )
    # The return, and each (unweighted) reward term summed over the episode so far: read where
    # an episode ends, they are train/episode_reward and train/episode_reward_terms/<name>.
    terms = list(env.base_env.full_reward_spec["reward_terms"].keys())  # the env publishes every term
    env.append_transform(
        RewardSum(
            in_keys=["reward", *(("reward_terms", name) for name in terms)],
            out_keys=["episode_reward", *(("episode_reward_terms", name) for name in terms)],
        )
    )
    return env
