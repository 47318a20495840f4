"""Actor and critic: MLPs over the assembled observation, with a shared observation norm.

The actor is a Gaussian with a state-independent std (SB3 / MoCapAct transfer style): its
samples are clipped to the action box by the env (simple) or by the decoder (hierarchical),
and their log-probabilities are those of the unclipped samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs.utils import ExplorationType
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator

from footsteps.learners.normalization import ObservationNorm

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}


class GaussianHead(nn.Module):
    """loc from the network, scale from a learned log-std that ignores the state."""

    def __init__(self, net: nn.Module, action_dim: int, init_std: float, min_std: float = 0.0):
        super().__init__()
        self.net = net
        self.log_std = nn.Parameter(torch.full((action_dim,), math.log(init_std)))
        # A floor on the std (algo.min_std): exploration that the smoothness penalties or the
        # clipped objective cannot drive to zero. 0: none.
        self.min_log_std = math.log(min_std) if min_std > 0 else None

    def effective_log_std(self) -> torch.Tensor:
        if self.min_log_std is None:
            return self.log_std
        return self.log_std.clamp(min=self.min_log_std)

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.net(observation)
        return loc, self.effective_log_std().exp().expand_as(loc)


def _mlp(in_features: int, out_features: int, hidden: list[int], activation: str) -> MLP:
    if activation not in ACTIVATIONS:
        raise ValueError(f"algo.activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
    return MLP(
        in_features=in_features,
        out_features=out_features,
        num_cells=list(hidden),
        activation_class=ACTIVATIONS[activation],
    )


def orthogonal_init(mlp: MLP, head_gain: float) -> MLP:
    """SB3's `ortho_init` (the PPO of MoCapAct and the thesis): orthogonal weights with gain
    sqrt(2) in the hidden layers and `head_gain` in the output layer, zero biases. The policy
    head's gain 0.01 makes the initial mean action about 0 in every state, so the first policy
    holds the action offset (arch.action_offset) instead of a random posture of about 0.25 per
    joint that PyTorch's default init gives a 256-unit layer."""
    layers = [m for m in mlp.modules() if isinstance(m, nn.Linear)]
    for layer in layers:
        nn.init.orthogonal_(layer.weight, gain=head_gain if layer is layers[-1] else math.sqrt(2))
        nn.init.zeros_(layer.bias)
    return mlp


@dataclass
class PPOModels:
    """The parts of the PPO models by name, so no caller indexes into module internals."""

    actor: ProbabilisticActor  # observation -> loc, scale, action, log-prob
    critic: ValueOperator  # observation -> state_value
    obs_norm: ObservationNorm  # shared by both (inside their networks)
    head: GaussianHead  # head.net: observation -> mean action; head.log_std

    def __iter__(self):  # actor, critic, obs_norm = make_models(...)
        return iter((self.actor, self.critic, self.obs_norm))


def make_models(
    observation_size: int,
    action_spec,
    hidden_sizes: list[int],
    activation: str,
    init_std: float,
    normalize_observations: bool = True,
    ortho_init: bool = True,
    min_std: float = 0.0,
) -> PPOModels:
    """The policy (observation -> action distribution) and the critic (observation -> value).

    Both networks are MLPs behind one shared ObservationNorm (the same module in both).

    Args:
        observation_size: width of the assembled "observation" vector.
        action_spec: the env's action spec (a Bounded box, possibly batched [num_envs, dim]);
            its last dimension is the action size and it becomes the actor's `spec`.
        hidden_sizes: hidden layer widths, shared by actor and critic (algo.hidden_sizes).
        activation: "tanh" | "relu" | "elu" (algo.activation).
        init_std: the initial std of every action dimension, in action units (arch.init_std;
            must be > 0).
        normalize_observations: False makes the ObservationNorm the identity.
        ortho_init: SB3's orthogonal init (orthogonal_init: policy head gain 0.01, critic head
            1.0, hidden layers sqrt(2), zero biases); False: PyTorch's default init.
        min_std: a floor on the std (the log-std is clamped to log(min_std)); 0: none.

    Returns:
        PPOModels: `actor` a ProbabilisticActor reading "observation" and writing "loc",
        "scale" (exp of a learned state-independent log-std, floored at min_std), "action"
        (IndependentNormal: a sample under ExplorationType.RANDOM, the default, "loc" under
        DETERMINISTIC; not clipped to the spec's box) and its log-probability
        ("action_log_prob"); `critic` a ValueOperator "observation" -> "state_value";
        `obs_norm` the shared normalizer; `head` the GaussianHead (head.net: observation ->
        mean action, head.log_std). Unpacking gives (actor, critic, obs_norm).

    Raises:
        ValueError: `activation` is not tanh / relu / elu, or `init_std` <= 0 (math.log's
            domain error).
    """
    obs_norm = ObservationNorm(observation_size, enabled=normalize_observations)
    action_dim = action_spec.shape[-1]
    actor_mlp = _mlp(observation_size, action_dim, hidden_sizes, activation)
    critic_mlp = _mlp(observation_size, 1, hidden_sizes, activation)
    if ortho_init:
        orthogonal_init(actor_mlp, head_gain=0.01)
        orthogonal_init(critic_mlp, head_gain=1.0)
    actor_net = nn.Sequential(obs_norm, actor_mlp)
    head = GaussianHead(actor_net, action_dim, init_std, min_std)
    actor = ProbabilisticActor(
        TensorDictModule(
            head,
            in_keys=["observation"],
            out_keys=["loc", "scale"],
        ),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=IndependentNormal,
        return_log_prob=True,
        default_interaction_type=ExplorationType.RANDOM,
    )
    critic = ValueOperator(
        nn.Sequential(obs_norm, critic_mlp),
        in_keys=["observation"],
    )
    return PPOModels(actor, critic, obs_norm, head)
