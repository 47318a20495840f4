"""PPO's builders over the run's config (as in TorchRL's sota PPO): models, loss, mirror loss."""

from __future__ import annotations

from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from footsteps.learners.action_space import checked_action_spec, observation_size
from footsteps.learners.normalization import ReturnNormalizer
from footsteps.learners.ppo.models import PPOModels
from footsteps.learners.ppo.models import make_models as make_ppo_models


def make_models(cfg, env) -> PPOModels:
    """Actor, critic and their shared observation norm for `env`'s observation and action box."""
    spec = checked_action_spec(cfg, env)
    return make_ppo_models(
        observation_size(env),
        spec,
        cfg.algo.hidden_sizes,
        cfg.algo.activation,
        cfg.arch.init_std,
        cfg.algo.normalize_observations,
        cfg.algo.ortho_init,
        cfg.algo.min_std,
    )


def make_loss(cfg, actor, critic):
    """(ClipPPOLoss, GAE, ReturnNormalizer) of algo's settings."""
    algo = cfg.algo
    advantage = GAE(gamma=algo.gamma, lmbda=algo.gae_lambda, value_network=critic, average_gae=False)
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


def make_mirror_loss(cfg, env, policy_mean):
    """The symmetry loss of algo.mirror_coef > 0 (footsteps.learners.mirror) over
    `policy_mean` (observation -> mean action), else None."""
    if cfg.algo.mirror_coef <= 0:
        return None
    from footsteps.decoders import LowLevelDecoder
    from footsteps.learners.mirror import MirrorLoss, MirrorMaps
    from footsteps.sim.model import build_humanoid_model

    transforms = getattr(env.transform, "transforms", [env.transform])
    decoder = next((t for t in transforms if isinstance(t, LowLevelDecoder)), None)
    # The maps come from the walker alone: a model of its own, without the task's boxes.
    maps = MirrorMaps(build_humanoid_model(num_step_boxes=0))
    return MirrorLoss(maps, cfg.env.observation_keys, policy_mean, decoder)
