"""Soft actor-critic on a replay buffer, with a CrossQ variant (algo=sac; conf/algo/sac.yaml).

models.py   the TanhNormal actor over the env's action box and the critics (mlp, layernorm,
            simba, batchrenorm), over one observation normalizer the actor owns
replay.py   the replay buffer (raw observations, the loss's keys only) and its checkpoint file
learner.py  SACLearner: the gradient step on TorchRL's SACLoss / CrossQLoss and SoftUpdate, and
            the Learner interface (update, state_dict, save_files / load_files)
"""

from __future__ import annotations


def make_learner(cfg, env):
    """The SAC / CrossQ learner of cfg.algo over the trainer's env."""
    from footsteps.learners.sac.learner import SACLearner

    return SACLearner(cfg, env)


def make_policy(cfg, env):
    """The actor alone, as SACLearner builds it: a checkpoint's "policy" loads into it, and under
    ExplorationType.DETERMINISTIC it returns the tanh of its mean, scaled to the action box."""
    from footsteps.learners.sac.learner import build_actor, check_settings

    check_settings(cfg.algo)
    actor, _ = build_actor(cfg, env)
    return actor.to(cfg.device)
