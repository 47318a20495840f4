"""PPO (thesis Table 7.1): models.py (Gaussian actor, critic), builders.py (models, loss from the
config; the mirror loss is footsteps.learners.mirror.make_mirror_loss), learner.py (the update
behind footsteps.learners.base.Learner)."""

from __future__ import annotations


def make_learner(cfg, env):
    """The PPO learner of cfg.algo (a PPOConfig) over the trainer's env.

    Args:
        cfg: the run's Config: algo (PPOConfig: network, loss, optimizer and normalization
            settings), arch.init_std / action_bound, env.observation_keys (mirror loss).
        env: the trainer's TransformedEnv; its "observation" spec sizes the networks and its
            action spec (which must be +-arch.action_bound) is the actor's.

    Returns:
        A PPOLearner: `policy` the Gaussian ProbabilisticActor of builders.make_models
        ("observation" -> "loc", "scale", "action", "action_log_prob"), a critic writing
        "state_value", ClipPPOLoss with GAE, and an Adam optimizer over the loss's parameters.
        Every module (and the return normalizer) is on cfg.device, where the env's batches are.

    Raises:
        ValueError: arch.action_bound is not the env's action box, or algo.activation is not
            tanh / relu / elu.
        KeyError: algo.mirror_coef > 0 and an env.observation_keys entry has no mirror map.
    """
    from footsteps.learners.ppo.learner import PPOLearner

    return PPOLearner(cfg, env)


def make_policy(cfg, env):
    """The Gaussian actor alone (a checkpoint's "policy"); its mean under DETERMINISTIC.

    Args:
        cfg: the run's Config (algo.hidden_sizes / activation / normalize_observations /
            ortho_init / min_std, arch.init_std / action_bound).
        env: an env of the run's config; its "observation" and action specs size the actor.

    Returns:
        The ProbabilisticActor of builders.make_models, freshly initialized, on cfg.device: reads
        "observation", writes "loc", "scale" (state-independent std), "action" (an
        IndependentNormal sample under ExplorationType.RANDOM, "loc" under DETERMINISTIC; not
        clipped to the box) and "action_log_prob". A critic is built alongside and dropped.

    Raises:
        ValueError: arch.action_bound is not the env's action box, or algo.activation is not
            tanh / relu / elu.
    """
    from footsteps.learners.ppo.builders import make_models

    return make_models(cfg, env).actor.to(cfg.device)
