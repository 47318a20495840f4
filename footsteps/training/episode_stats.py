"""Episode statistics of collected batches, counting the episodes still running.

A mean over finished episodes only hides long episodes: while a policy learns to stand, the
800-step episodes are the ones that have not finished yet. So the mean episode length here is
the renewal estimate, env-frames per ended episode, in which every frame of every env counts,
finished or not; in a steady state it is the mean episode length whatever the batch size. It is
bounded by what has been seen (the mean finished length, or the mean length so far of the
episodes running at the end), so that the synchronized first episodes of a run, none of which
has ended yet, read as their length so far rather than as `max_steps`. Rates (fall, truncation,
each termination cause), footsteps reached, the return and each reward term's sum over an
episode (unweighted, like the per-step `reward_terms`: its share of the return is weight x sum)
are over the episodes that ended. With the plan's mode in the batch (the env's task state), the
ended episodes' mean length and footsteps reached are also kept per walking mode
(`by_mode/<mode>/...`): in a run of mixed modes, the standing episodes' footsteps would hide
whether the forward ones step.

`EpisodeCounts` holds sums, so batches merge (a benchmark averages over a fixed frame window,
the same for every batch size).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from tensordict import TensorDictBase

# Every cause the env publishes under ("termination", name) (footsteps.task.termination):
# height, self_collision, diverged, tilt (terminated) and step_limit (truncated); each becomes
# `termination/<name>`, its share of the episodes that ended.
from footsteps.task.planner import PLAN_MODES
from footsteps.task.termination import TERMINATION_CAUSES  # noqa: E402


@dataclass
class EpisodeCounts:
    frames: int = 0
    ended: int = 0
    finished_steps: float = 0.0  # sum of the ended episodes' lengths
    terminated: int = 0
    truncated: int = 0
    footsteps: float = 0.0  # sum of footsteps reached over the ended episodes
    episode_reward: float = 0.0  # sum over the ended episodes
    reward: float = 0.0  # sum of per-step rewards
    causes: dict[str, int] = field(default_factory=dict)
    term_sums: dict[str, float] = field(default_factory=dict)  # per term: sum over the ended episodes
    # per walking mode: [ended episodes, sum of their lengths, sum of their footsteps reached]
    modes: dict[str, list[float]] = field(default_factory=dict)
    running_length: float = math.nan  # mean length so far of the episodes running at the end
    running_footsteps: float = math.nan

    @classmethod
    def from_batch(cls, data: TensorDictBase) -> EpisodeCounts:
        """`data`: a collected batch [num_envs, T] in time order (or [T] for one env)."""
        nxt = data.get("next")
        done = nxt.get("done").squeeze(-1)
        if done.dim() == 1:
            nxt, done = nxt.unsqueeze(0), done.unsqueeze(0)
        counts = cls(frames=done.numel(), ended=int(done.sum()))
        steps = nxt.get("step_count").squeeze(-1)
        reached = nxt.get("footsteps_reached").squeeze(-1).float()
        counts.finished_steps = float(steps[done].float().sum())
        counts.terminated = int(nxt.get("terminated").squeeze(-1)[done].sum())
        counts.truncated = int(nxt.get("truncated").squeeze(-1)[done].sum())
        counts.footsteps = float(reached[done].sum())
        if "episode_reward" in nxt.keys():
            counts.episode_reward = float(nxt.get("episode_reward").squeeze(-1)[done].sum())
        terms = nxt.get("episode_reward_terms", None)  # footsteps.rollouts.env's RewardSum
        if terms is not None:
            counts.term_sums = {name: float(terms.get(name).squeeze(-1)[done].sum()) for name in terms.keys()}
        reward = nxt.get("reward_raw", None)
        if reward is None:
            reward = nxt.get("reward")
        counts.reward = float(reward.sum())
        causes = nxt.get("termination", None)
        if causes is not None:
            for name in TERMINATION_CAUSES:
                if name in causes.keys():
                    counts.causes[name] = int(causes.get(name).squeeze(-1)[done].sum())
        mode = nxt.get(("task", "mode"), None)  # the env's task state
        if mode is not None:
            counts.modes = _per_mode(mode.reshape(done.shape)[done], steps[done], reached[done])
        last_running = ~done[:, -1]
        if last_running.any():
            counts.running_length = float(steps[:, -1][last_running].float().mean())
            counts.running_footsteps = float(reached[:, -1][last_running].mean())
        return counts

    def merge(self, later: EpisodeCounts) -> EpisodeCounts:
        """This batch's counts followed by a later batch's (the running ones are the later's)."""
        causes = {k: self.causes.get(k, 0) + later.causes.get(k, 0) for k in {*self.causes, *later.causes}}
        names = {*self.term_sums, *later.term_sums}
        terms = {k: self.term_sums.get(k, 0.0) + later.term_sums.get(k, 0.0) for k in names}
        modes = {
            m: [a + b for a, b in zip(self.modes.get(m, [0, 0.0, 0.0]), later.modes.get(m, [0, 0.0, 0.0]))]
            for m in {*self.modes, *later.modes}
        }
        return EpisodeCounts(
            modes=modes,
            frames=self.frames + later.frames,
            ended=self.ended + later.ended,
            finished_steps=self.finished_steps + later.finished_steps,
            terminated=self.terminated + later.terminated,
            truncated=self.truncated + later.truncated,
            footsteps=self.footsteps + later.footsteps,
            episode_reward=self.episode_reward + later.episode_reward,
            reward=self.reward + later.reward,
            causes=causes,
            term_sums=terms,
            running_length=later.running_length,
            running_footsteps=later.running_footsteps,
        )

    def summary(self, max_steps: int) -> dict[str, float]:
        renewal = self.frames / self.ended if self.ended else math.inf
        finished = self.finished_steps / self.ended if self.ended else math.nan
        seen = max(x for x in (finished, self.running_length, 0.0) if not math.isnan(x))
        out = {
            "episode_length": float(min(max_steps, renewal, seen)),
            "finished_length": finished,
            "running_length": self.running_length,
            "episodes": float(self.ended),
            "reward": self.reward / max(self.frames, 1),
        }
        if self.ended:
            out["fall_rate"] = self.terminated / self.ended
            out["truncation_rate"] = self.truncated / self.ended
            for name, n in self.causes.items():
                out[f"termination/{name}"] = n / self.ended
            out["footsteps_reached"] = self.footsteps / self.ended
            out["episode_reward"] = self.episode_reward / self.ended
            for name, total in sorted(self.term_sums.items()):
                out[f"episode_reward_terms/{name}"] = total / self.ended
            for mode, (ended, steps, footsteps) in sorted(self.modes.items()):
                out[f"by_mode/{mode}/episodes"] = float(ended)
                out[f"by_mode/{mode}/finished_length"] = steps / ended
                out[f"by_mode/{mode}/footsteps_reached"] = footsteps / ended
        else:
            out["footsteps_reached"] = self.running_footsteps
        return out


def _per_mode(mode, steps, reached) -> dict[str, list[float]]:
    """The ended episodes' [count, length sum, footsteps sum] per mode (PLAN_MODES indices)."""
    out = {}
    for index in mode.unique().tolist():
        chosen = mode == index
        out[PLAN_MODES[index]] = [int(chosen.sum()), float(steps[chosen].float().sum()), float(reached[chosen].sum())]
    return out


def episode_stats(data: TensorDictBase, max_steps: int) -> dict[str, float]:
    """The summary of one collected batch."""
    return EpisodeCounts.from_batch(data).summary(max_steps)
