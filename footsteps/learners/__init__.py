"""Learners behind one trainer: footsteps/learners/<algo.name>/ per algorithm.

Each learner package exposes `make_learner(cfg, env) -> Learner` (footsteps.learners.base) and
`make_policy(cfg, env)`: the policy module alone, whose state_dict is a checkpoint's "policy"
(evaluation and videos rebuild it without the rest of the learner). A third learner is one more
folder, one schema in footsteps/config.py and one conf/algo/<name>.yaml.
"""

from __future__ import annotations

import importlib

LEARNERS = ("ppo", "sac")


def learner_module(name: str):
    if name not in LEARNERS:
        raise ValueError(f"algo.name must be one of {list(LEARNERS)}, got {name!r}: pick one with algo=<name>")
    return importlib.import_module(f"footsteps.learners.{name}")


def make_learner(cfg, env):
    """The learner of cfg.algo.name, built over the trainer's env.

    Args:
        cfg: the run's Config; cfg.algo.name (ppo | sac) picks footsteps.learners.<name>, whose
            make_learner reads the rest (algo, arch, env, device).
        env: the trainer's TransformedEnv (footsteps.rollouts.env.make_env): its "observation"
            and action specs size the networks.

    Returns:
        A footsteps.learners.base.Learner (PPOLearner or SACLearner) whose `policy` reads
        "observation" and writes "action".

    Raises:
        ValueError: cfg.algo.name is not one of LEARNERS, or a setting the learner refuses
            (e.g. arch.action_bound that is not the env's action box).
    """
    return learner_module(cfg.algo.name).make_learner(cfg, env)


def make_policy(cfg, env):
    """The policy module of cfg.algo.name (its state_dict is a checkpoint's "policy").

    Args:
        cfg: the run's Config; cfg.algo.name (ppo | sac) picks footsteps.learners.<name>.
        env: an env of the run's config (footsteps.rollouts.env.make_env): its "observation"
            and action specs size the network.

    Returns:
        The policy alone, freshly initialized (load a checkpoint's "policy" into it): a TorchRL
        ProbabilisticActor reading "observation" and writing "loc", "scale" and "action"
        (sampled under ExplorationType.RANDOM; under DETERMINISTIC the mean, for SAC the tanh of
        the mean scaled to the action box), for PPO also "action_log_prob".

    Raises:
        ValueError: cfg.algo.name is not one of LEARNERS, or a setting the learner refuses.
    """
    return learner_module(cfg.algo.name).make_policy(cfg, env)
