"""A fresh run that starts from another run's weights (`init_from=<checkpoint.pt>`): fine-tuning.

For example forward plans from a policy that already stands (docs/learning.md, seventh
session). What is taken from the checkpoint: the policy and the learner's learned state (its
networks, target networks, optimizer moments, temperature, observation statistics). What is
not: this run's settings that the learner state also holds (the optimizers' learning rates and
betas, a loss's gamma and target entropy: Learner.load_weights keeps them), the replay buffer,
the frame and update counts, the random streams and the balance assist level;
the run counts its own frames from 0, so a curve's frames are those of this run alone (a
report adds the checkpoint's, `frames_before`, which is logged).

The checkpoint is read as a resume reads one (weights_only, every tensor checked finite, each
part's keys and shapes against this run's models). The settings that decide what the weights
mean must be the checkpoint's own (INIT_MATCHING_KEYS); everything else (the walking modes, the
reward, learning rates, the seed, the budget) may differ, since that is what fine-tuning changes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from footsteps.checkpoint import (
    checked_load,
    checkpoint_entry,
    load_checkpoint,
    load_state_checked,
    upgrade_checkpoint,
)
from footsteps.config import upgrade_saved_config
from footsteps.training.resume_check import config_differences, differences_text, with_current_defaults

# Dotted keys (a trailing ".*" covers a whole group) whose values shape or give meaning to the
# weights: the action map, the decoder, the networks, the observation.
INIT_MATCHING_KEYS = (
    "arch.*",
    "decoder.*",
    "algo.name",
    "algo.variant",
    "algo.hidden_sizes",
    "algo.activation",
    "algo.normalize_observations",
    "algo.critic_type",
    "algo.critic_hidden_sizes",
    "algo.num_critics",
    "env.observation_keys",
    "env.foot_force",
    "env.orientation_frame",
    "env.control_timestep",
    "env.physics_timestep",
)


class InitFromError(RuntimeError):
    """init_from names a checkpoint whose weights this run's settings cannot take."""


def _matching(key: str) -> bool:
    return any(key == p or (p.endswith(".*") and key.startswith(p[:-1])) for p in INIT_MATCHING_KEYS)


def init_differences(saved: dict, new: dict) -> list[tuple[str, Any, Any]]:
    """(key, checkpoint's value, this run's value) for each INIT_MATCHING_KEYS setting that differs."""
    return [(key, old, cur) for key, old, cur in config_differences(saved, new) if _matching(key)]


def check_init_config(saved: dict, new: dict, checkpoint: str | Path) -> None:
    diffs = init_differences(saved, new)
    if not diffs:
        return
    lines = differences_text(diffs)
    raise InitFromError(
        f"init_from={checkpoint}: its weights were trained with other settings in {len(diffs)} "
        f"that decide what they mean (checkpoint -> this run):\n  {lines}\n"
        "Set these to the checkpoint's values (its run folder's config.yaml holds them), or train "
        "from scratch without init_from. Settings that must match: " + ", ".join(INIT_MATCHING_KEYS)
    )


def read_init_state(path: str | Path, config_dict: dict) -> dict:
    """init_from's checkpoint, read safely and checked (footsteps.checkpoint.load_checkpoint), its
    settings against this run's (check_init_config)."""
    path = Path(path).expanduser()
    state = upgrade_checkpoint(load_checkpoint(path))
    saved = with_current_defaults(upgrade_saved_config(checkpoint_entry(state, path, "config", kind=dict)))
    check_init_config(saved, config_dict, path)
    return state


def apply_init_state(policy, learner, state: dict, path: str | Path) -> int:
    """Load the checkpoint's policy and learner state (not its replay files) into this run's;
    returns the frames the checkpoint's policy has been trained on since scratch: its run's own
    and, where that run began from init_from too, the ones before it. A missing entry or a
    tensor of another shape is one CheckpointError naming the file."""
    path = Path(path).expanduser()
    load_state_checked(policy, state["policy"], "the policy", path)
    learner_state = checkpoint_entry(state, path, "learner", kind=dict)
    with checked_load(f"the {state.get('algo', 'ppo')} learner's state", path):
        learner.load_weights(learner_state)  # this run's own lr, gamma, ... stay
    return int(state["frames"]) + int(state.get("frames_before", 0))
