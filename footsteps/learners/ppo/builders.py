"""PPO's builders over the run's config (as in TorchRL's sota PPO): models and loss (the mirror
loss, shared with SAC, is footsteps.learners.mirror.make_mirror_loss)."""

from __future__ import annotations

from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from footsteps.learners.action_space import checked_action_spec, observation_size
from footsteps.learners.normalization import ReturnNormalizer
from footsteps.learners.ppo.models import PPOModels
from footsteps.learners.ppo.models import make_models as make_ppo_models


def make_models(cfg, env) -> PPOModels:
    """Actor, critic and their shared observation norm for `env`'s observation and action box.

    Args:
        cfg: the run's Config: algo.hidden_sizes / activation / normalize_observations /
            ortho_init / min_std / exploration / sde_sample_freq and arch.init_std /
            action_bound are read.
        env: the env (footsteps.rollouts.env.make_env); observation_spec["observation"] gives
            the input width, env.action_spec the actor's box.

    Returns:
        models.make_models' PPOModels: `actor` a ProbabilisticActor "observation" -> "loc",
        "scale", "action", "action_log_prob"; `critic` a ValueOperator "observation" ->
        "state_value"; `obs_norm`; `head` (head.net: observation -> mean action). On the CPU.

    Raises:
        ValueError: the env's action box is not +-arch.action_bound, algo.activation is not
            tanh / relu / elu, or arch.init_std <= 0.
    """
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
        cfg.algo.exploration,
        cfg.algo.sde_sample_freq,
    )


def make_loss(cfg, actor, critic):
    """(ClipPPOLoss, GAE, ReturnNormalizer) of algo's settings.

    Args:
        cfg: the run's Config; algo.gamma / gae_lambda / clip_epsilon / entropy_coef /
            critic_coef / normalize_rewards are read.
        actor: the policy ProbabilisticActor ("observation" -> "loc", "scale", "action",
            "action_log_prob"), from make_models.
        critic: the ValueOperator ("observation" -> "state_value") GAE bootstraps from.

    Returns:
        A tuple (loss, advantage, return_norm): `loss` a ClipPPOLoss (clip_epsilon, l2 critic
        loss weighted critic_coef, the entropy bonus only when entropy_coef > 0, advantages
        normalized in each forward, i.e. per minibatch) whose output holds "loss_objective",
        "loss_critic" and "loss_entropy" (when on) among others; `advantage` a GAE module (gamma, lmbda=gae_lambda, not
        averaged) that writes "advantage" and "value_target"; `return_norm` a ReturnNormalizer
        that scales rewards by the running std of the discounted return (the identity when
        algo.normalize_rewards is false).
    """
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
