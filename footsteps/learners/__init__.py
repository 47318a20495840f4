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
    """The learner of cfg.algo.name, built over the trainer's env."""
    return learner_module(cfg.algo.name).make_learner(cfg, env)


def make_policy(cfg, env):
    """The policy module of cfg.algo.name (its state_dict is a checkpoint's "policy")."""
    return learner_module(cfg.algo.name).make_policy(cfg, env)
