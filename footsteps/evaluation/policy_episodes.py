"""A trained run's policy, rolled out deterministically in one walking mode.

The run's own env and policy are rebuilt from its config (footsteps.rollouts.env) and the
checkpoint's policy weights, which include the observation normalization statistics; the
episodes are rolled out and read back by footsteps.rollouts.rollout.
"""

from __future__ import annotations

from footsteps.evaluation.runs import RunError
from footsteps.rollouts.modes import mode_config
from footsteps.rollouts.rollout import EpisodeTrace, deterministic_episodes


def rollout_mode(
    run,
    mode: str,
    episodes: int,
    seed: int,
    num_envs: int | None = None,
    max_steps: int | None = None,
    video=None,
) -> tuple[list[EpisodeTrace], list[str], dict]:
    """Roll out `episodes` deterministic episodes of `mode` for a LoadedRun.

    Returns the traces (sorted by episode), the actuator names (Table 8.1's joints) and facts
    about the env (control_timestep, max_steps, num_envs, plan_length, reward term weights).
    `video`: an EpisodeVideo, attached here, that records env 0's first episode.
    """
    from footsteps.learners import make_policy
    from footsteps.rollouts.env import make_env

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    num_envs = int(num_envs or min(episodes, run.config.env.num_envs))
    num_envs = max(1, min(num_envs, episodes))
    cfg, curriculum_frames = mode_config(run.config, mode, num_envs, max_steps)
    env = make_env(cfg, seed=seed)
    try:
        env.base_env.set_progress(frames=curriculum_frames)
        actor = make_policy(cfg, env)
        try:
            actor.load_state_dict(run.state["policy"])
        except RuntimeError as err:
            raise RunError(
                f"{run.files.checkpoint}: the policy weights do not fit the policy built from "
                f"the run's config (arch={cfg.arch.name}): {err}"
            ) from err
        actor.eval()
        if video is not None and video.attach(env):
            env.set_seed(seed)  # the frame spec's probe reset drew starts: draw these again
        elif video is not None:
            video = None
        traces = deterministic_episodes(env, actor, episodes, mode, cfg.env.termination.max_steps, video)
        names = env.actuator_names
        facts = {
            "control_timestep": float(cfg.env.control_timestep),
            "max_steps": int(cfg.env.termination.max_steps),
            "num_envs": num_envs,
            "plan_length": int(cfg.task.planner.num_steps),
            "reward_weights": {k: float(v.weight) for k, v in cfg.reward.terms.items()},
        }
    finally:
        env.close()
    return traces, names, facts
