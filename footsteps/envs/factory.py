"""Assemble the env the policy sees: base env, reward sum, optional decoder, observation."""

from __future__ import annotations

from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.transforms import Transform

from footsteps.envs.config import EnvConfig, RewardConfig, TaskConfig
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.envs.transforms import ObservationAssembly, WeightedRewardSum


def make_env(
    env: EnvConfig | None = None,
    task: TaskConfig | None = None,
    reward: RewardConfig | None = None,
    decoder: Transform | None = None,
    seed: int | None = None,
    device: str = "cpu",
) -> TransformedEnv:
    """FootstepEnv + WeightedRewardSum (+ LowLevelDecoder) + ObservationAssembly.

    The decoder is an action transform: the policy's action is its latent, and the decoder
    reads the raw observation entries, which the assembly keeps in the tensordict.
    """
    env, reward = env or EnvConfig(), reward or RewardConfig()
    base = FootstepEnv(env, task, reward, seed=seed, device=device)
    weights = {name: term.weight for name, term in reward.terms.items()}
    # The decoder goes first: it keeps its own copy of the proprioception it decodes from.
    transforms = [] if decoder is None else [decoder]
    transforms += [WeightedRewardSum(weights), ObservationAssembly(env.observation_keys)]
    return TransformedEnv(base, Compose(*transforms))
