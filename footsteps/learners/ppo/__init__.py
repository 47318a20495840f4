"""PPO (thesis Table 7.1): models.py (Gaussian actor, critic), builders.py (models, loss, mirror
loss from the config), learner.py (the update behind footsteps.learners.base.Learner)."""

from __future__ import annotations


def make_learner(cfg, env):
    from footsteps.learners.ppo.learner import PPOLearner

    return PPOLearner(cfg, env)


def make_policy(cfg, env):
    """The Gaussian actor alone (a checkpoint's "policy"); its mean under DETERMINISTIC."""
    from footsteps.learners.ppo.builders import make_models

    return make_models(cfg, env).actor
