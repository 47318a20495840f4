"""The balance assist's success schedule (task.balance_assist.schedule=success): the scale the
trainer keeps, lowered as the policy's episodes at the current scale get long enough.

The assist itself (its force, its frames schedule) is task logic, footsteps/task/balance_assist.py;
this level is the trainer's, judged from its episode statistics (footsteps.training.episode_stats).
"""

from __future__ import annotations

from footsteps.task.balance_assist import BalanceAssist
from footsteps.training.episode_stats import EpisodeCounts


class AssistLevel:
    """The success schedule's scale, kept by the trainer (and in its checkpoints): lowered by
    `step` once the episodes at the current scale reach `success_length` on average.

    `observe(counts, frames, max_steps)` takes each update's episode counts and returns the new
    value.
    """

    def __init__(self, assist: BalanceAssist, value: float = 1.0):
        self.assist, self.value = assist, float(value)
        # The latest updates' counts at this scale, as few as hold min_episodes ended episodes:
        # a trailing mean, so a bad start at a new scale is forgotten once the policy adapts.
        # (Not checkpointed: a resumed run gathers its evidence again.)
        self._recent: list[EpisodeCounts] = []

    def observe(self, counts: EpisodeCounts, frames: float, max_steps: int) -> float:
        assist = self.assist
        if assist.schedule != "success" or not assist.enabled or frames < assist.hold_frames:
            return self.value
        self._recent.append(counts)
        while len(self._recent) > 1 and sum(c.ended for c in self._recent[1:]) >= assist.min_episodes:
            self._recent.pop(0)
        merged = self._recent[0]
        for later in self._recent[1:]:
            merged = merged.merge(later)
        if merged.ended >= assist.min_episodes and merged.summary(max_steps)["episode_length"] >= assist.success_length:
            self.value = max(0.0, round(self.value - assist.step, 9))
            self._recent = []
        return self.value
