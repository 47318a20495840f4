"""What the Trainer knows of a learner: one small object per algorithm (footsteps/learners/<name>/).

The Trainer (footsteps/training/loop.py) owns everything learners share: the env and collector,
episode statistics, curricula and the balance assist, logging and videos, checkpoints, resume,
the run lock and stop requests. A learner owns its networks, losses, optimizers, normalizers and
(off-policy) its replay buffer, and exposes only this interface.
"""

from __future__ import annotations

import abc
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule


class Learner(abc.ABC):
    """One learning algorithm behind the Trainer.

    `policy` is the module the collector runs: "observation" -> "action" (and whatever else the
    learner needs in its batches), sampling under ExplorationType.RANDOM and taking the mean (or
    mode) under DETERMINISTIC, which the evaluation and the videos use. Its state_dict is the
    checkpoint's "policy" entry, rebuilt by `make_policy(cfg, env)` of the learner's module, so
    evaluation never needs the rest of the learner. Its buffers (observation statistics) travel
    with the weights sent to collector workers.
    """

    policy: TensorDictModule

    def prepare(self, env) -> None:  # noqa: B027 - optional hook, nothing to do by default
        """Called once before the first batch of a fresh run (not on resume), with the
        trainer's env: e.g. warm-start the observation statistics from a short rollout."""

    @abc.abstractmethod
    def update(self, batch: TensorDictBase, stop) -> dict[str, float] | None:
        """Learn from one collected batch ([envs, time], with ("next", ...) entries).

        Returns the metrics to log (namespaces train/, loss/, time/), or None when `stop` (a
        truthy StopRequest) cut it short; the learner has then put itself back as it was before
        this batch, so the checkpoint written next describes one point and the batch is
        collected again on resume."""

    @abc.abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to go on exactly (tensors and plain values only: the checkpoint is
        read with torch.load(weights_only=True)), except "policy", which the trainer saves."""

    @abc.abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what state_dict returned (the trainer has already loaded "policy")."""

    def named_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The learner's optimizers by name (their hyperparameters are this run's settings)."""
        return {}

    def settings_state(self) -> dict[str, torch.Tensor]:
        """Tensors in state_dict() that hold settings of this run's config rather than learned
        state (a loss module's gamma, a target entropy): load_weights keeps them."""
        return {}

    def load_weights(self, state: dict[str, Any]) -> None:
        """Another run's learned state for a fresh run (init_from): load_state_dict(state), then
        this run's own settings back: each optimizer's hyperparameters (lr, betas, ...) and the
        tensors of settings_state(). A checkpoint's learner state holds both, and a fine-tuning
        run may change the settings (a gamma, a learning rate) but not be overruled by them."""
        groups = {
            name: [{k: v for k, v in g.items() if k != "params"} for g in opt.param_groups]
            for name, opt in self.named_optimizers().items()
        }
        settings = {name: t.detach().clone() for name, t in self.settings_state().items()}
        self.load_state_dict(state)
        for name, opt in self.named_optimizers().items():
            for group, own in zip(opt.param_groups, groups[name]):
                group.update(own)
        with torch.no_grad():
            for name, t in self.settings_state().items():
                t.copy_(settings[name])

    def save_files(self, folder) -> None:  # noqa: B027 - optional hook
        """Write large state (a replay buffer) beside the checkpoint in `folder`, atomically,
        before the checkpoint that refers to it."""

    def load_files(self, folder, state: dict[str, Any]) -> None:  # noqa: B027 - optional hook
        """Read back what save_files wrote, checked against `state` (what state_dict gave)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release what the learner holds (worker pools, memmaps)."""
