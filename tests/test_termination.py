"""Termination variants and causes: height-only (thesis section 8.1), the self-collision
schedule, the causes published per step, and the batch episode statistics built on them."""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict
from test_footstep_env import _cross_legs, step_holding

from footsteps.envs.config import EnvConfig, TerminationConfig
from footsteps.envs.footstep_env import TERMINATION_CAUSES, FootstepEnv
from footsteps.training.episode_stats import EpisodeCounts, episode_stats


def _collide_env0(env, td):
    env.reset()
    _cross_legs(env, 0)
    env.physics.arrays.gather(0, env.physics.datas[0])
    return step_holding(env, td)


def test_self_collision_termination_turns_on_after_n_frames():
    term = TerminationConfig(self_collision=True, self_collision_after_frames=1000)
    env = FootstepEnv(EnvConfig(num_envs=2, num_threads=1, termination=term), seed=0)
    try:
        td = env.reset()
        assert not env.self_collision_terminates
        td = _collide_env0(env, td)
        assert env.physics.contacts.self_collision.tolist() == [True, False]
        assert not td["terminated"].any()  # before the schedule: height only
        assert not any(td["termination", c].any() for c in TERMINATION_CAUSES)
        env.curriculum_frames = 1000
        assert env.self_collision_terminates
        td = _collide_env0(env, env.reset())
        assert td["terminated"].flatten().tolist() == [True, False]
        assert td["termination", "self_collision"].flatten().tolist() == [True, False]
        assert not td["termination", "height"].any() and not td["termination", "diverged"].any()
    finally:
        env.close()


def test_a_fall_is_a_height_termination():
    term = TerminationConfig(min_root_height=5.0, self_collision=False)
    env = FootstepEnv(EnvConfig(num_envs=2, num_threads=1, termination=term), seed=0)
    try:
        td = step_holding(env, env.reset())
        assert td["termination", "height"].all() and td["terminated"].all()
        assert not td["termination", "self_collision"].any()
    finally:
        env.close()


def _batch(done_rows, truncated_rows, steps):
    """A [2, T] batch whose envs end episodes where done_rows says, with step counts given."""
    done = torch.tensor(done_rows, dtype=torch.bool).unsqueeze(-1)
    truncated = torch.tensor(truncated_rows, dtype=torch.bool).unsqueeze(-1)
    nxt = TensorDict(
        {
            "done": done,
            "terminated": done & ~truncated,
            "truncated": truncated,
            "step_count": torch.tensor(steps).unsqueeze(-1),
            "footsteps_reached": torch.ones(done.shape, dtype=torch.int64),
            "reward": torch.full(done.shape, 0.5),
            "termination": TensorDict(
                {
                    "height": done & ~truncated,
                    "self_collision": torch.zeros_like(done),
                    "diverged": torch.zeros_like(done),
                },
                batch_size=done.shape[:2],
            ),
        },
        batch_size=done.shape[:2],
    )
    return TensorDict({"next": nxt}, batch_size=done.shape[:2])


def test_episode_length_counts_the_unfinished_episodes():
    # env 0 falls at steps 2 and 4 (lengths 2 and 2); env 1 runs all 4 steps of a long episode.
    data = _batch([[0, 1, 0, 1], [0, 0, 0, 0]], [[0, 0, 0, 0], [0, 0, 0, 0]], [[1, 2, 1, 2], [301, 302, 303, 304]])
    stats = episode_stats(data, max_steps=800)
    assert stats["finished_length"] == 2.0  # what a finished-only mean reports
    assert stats["episode_length"] == 8 / 2  # env-frames per ended episode
    assert stats["running_length"] == 304.0
    assert stats["fall_rate"] == 1.0 and stats["termination/height"] == 1.0
    # No episode has ended yet (synchronized starts): the length so far, not max_steps.
    start = _batch([[0, 0], [0, 0]], [[0, 0], [0, 0]], [[1, 2], [1, 2]])
    assert episode_stats(start, max_steps=800)["episode_length"] == 2.0
    assert "fall_rate" not in episode_stats(start, max_steps=800)
    # Merged batches are the batches' sums: a truncation later makes a mixed rate.
    later = _batch([[0, 0], [0, 1]], [[0, 0], [0, 1]], [[3, 4], [305, 306]])
    merged = EpisodeCounts.from_batch(data).merge(EpisodeCounts.from_batch(later)).summary(800)
    assert merged["episode_length"] == 12 / 3 and math.isclose(merged["fall_rate"], 2 / 3)
    assert math.isclose(merged["truncation_rate"], 1 / 3) and merged["reward"] == 0.5


def test_self_collision_pair_set_by_tree_distance():
    from footsteps.sim.batch import self_collision_pairs
    from footsteps.sim.model import build_humanoid_model, tree_distance

    hm = build_humanoid_model(num_step_boxes=0)
    model = hm.model
    body = {model.body(b).name.split("/")[-1]: b for b in range(model.nbody)}
    assert tree_distance(model, body["lhipjoint"], body["root"]) == 1
    assert tree_distance(model, body["lfemur"], body["root"]) == 2  # through lhipjoint
    assert tree_distance(model, body["lfemur"], body["lowerback"]) == 3
    assert tree_distance(model, body["lfemur"], body["rfemur"]) == 4
    geoms = {name: np.flatnonzero(model.geom_bodyid == b) for name, b in body.items()}

    def counts(table, a, b):
        return bool(table[np.ix_(geoms[a], geoms[b])].any())

    every, distal = self_collision_pairs(hm, 1), self_collision_pairs(hm, 4)
    for a, b in (("thorax", "lhumerus"), ("lfemur", "lowerback"), ("lowerneck", "head")):
        assert counts(every, a, b) and not counts(distal, a, b), (a, b)
    for a, b in (("lfemur", "rfemur"), ("lfoot", "rfoot"), ("lfemur", "lhand")):
        assert counts(every, a, b) and counts(distal, a, b), (a, b)
    assert not distal[~hm.walker_geom].any()  # only walker geoms
    np.testing.assert_array_equal(every, every.T)
    np.testing.assert_array_equal(distal, distal.T)


def _smoke_rollout(overrides: list[str], steps: int, seed: int):
    """(config, rollout) of the smoke experiment's env, random actions (no policy), ended envs reset."""
    from footsteps.rollouts.env import make_env
    from footsteps.testing import compose_train_config

    cfg = compose_train_config(["experiment=smoke", *overrides])
    env = make_env(cfg, seed=seed)
    try:
        return cfg, env.rollout(steps, break_when_any_done=False)
    finally:
        env.close()


def test_episode_sums_of_each_reward_term_over_the_ended_episodes():
    """The built env sums each reward term over an episode (RewardSum, reset with it); the batch
    statistics average those sums over the episodes that ended, and at the thesis weights the
    weighted sums add up to the return."""
    from footsteps.training.loop import episode_metrics

    cfg, data = _smoke_rollout(["env.num_envs=2", "env.termination.max_steps=25"], steps=60, seed=0)
    nxt = data["next"]
    done = nxt["done"].squeeze(-1)
    assert done.sum() >= 2  # each env ended at least one episode (truncated at 25 steps if not earlier)
    expected = {}
    for name in nxt["reward_terms"].keys():
        per_step = nxt["reward_terms", name].squeeze(-1)
        sums = []
        for env_index in range(2):
            start = 0
            for end in done[env_index].nonzero().flatten().tolist():
                sums.append(float(per_step[env_index, start : end + 1].sum()))
                start = end + 1
        expected[name] = sum(sums) / len(sums)
    stats = episode_stats(data, max_steps=25)
    metrics = episode_metrics(data, max_steps=25)
    for name, value in expected.items():
        assert math.isclose(stats[f"episode_reward_terms/{name}"], value, rel_tol=1e-4, abs_tol=1e-5)
        assert metrics[f"train/episode_reward_terms/{name}"] == stats[f"episode_reward_terms/{name}"]
    weights = {name: term.weight for name, term in cfg.reward.terms.items()}
    weighted = sum(weights[name] * stats[f"episode_reward_terms/{name}"] for name in expected)
    assert math.isclose(weighted, stats["episode_reward"], rel_tol=1e-4)


def test_episode_statistics_per_walking_mode():
    """In a run of mixed modes the ended episodes' length and footsteps are also kept per mode,
    read from the plan's mode in the batch; they add up to the overall numbers."""
    from footsteps.task.planner import PLAN_MODES

    mixed = "task.planner.mode_probs={standing: 0.5, forward: 0.5, backward: 0, lateral: 0, curved: 0}"
    _, data = _smoke_rollout(["env.num_envs=4", "env.termination.max_steps=20", mixed], steps=70, seed=1)
    nxt = data["next"]
    done = nxt["done"].squeeze(-1)
    mode = nxt["task", "mode"].reshape(done.shape)[done]
    steps = nxt["step_count"].squeeze(-1)[done].float()
    reached = nxt["footsteps_reached"].squeeze(-1)[done].float()
    stats = episode_stats(data, max_steps=20)
    seen = sorted({PLAN_MODES[i] for i in mode.tolist()})
    assert seen == ["forward", "standing"]  # 4 envs x 3+ episodes each: both modes ended
    for name in seen:
        chosen = mode == PLAN_MODES.index(name)
        assert stats[f"by_mode/{name}/episodes"] == int(chosen.sum())
        assert math.isclose(stats[f"by_mode/{name}/finished_length"], float(steps[chosen].mean()), rel_tol=1e-6)
        assert math.isclose(stats[f"by_mode/{name}/footsteps_reached"], float(reached[chosen].mean()), abs_tol=1e-6)
    assert sum(stats[f"by_mode/{m}/episodes"] for m in seen) == stats["episodes"]
    total = sum(stats[f"by_mode/{m}/footsteps_reached"] * stats[f"by_mode/{m}/episodes"] for m in seen)
    assert math.isclose(total / stats["episodes"], stats["footsteps_reached"], rel_tol=1e-6)
    merged = EpisodeCounts.from_batch(data).merge(EpisodeCounts.from_batch(data)).summary(20)
    assert merged["by_mode/forward/episodes"] == 2 * stats["by_mode/forward/episodes"]
