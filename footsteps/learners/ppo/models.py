"""Actor and critic: MLPs over the assembled observation, with a shared observation norm.

The actor is a Gaussian with a state-independent std (SB3 / MoCapAct transfer style): its
samples are clipped to the action box by the env (simple) or by the decoder (hierarchical),
and their log-probabilities are those of the unclipped samples.

algo.exploration=gsde swaps the white noise for generalized state-dependent exploration (Raffin
et al. 2022, SB3's `use_sde`): the noise is a linear function of the policy's last hidden
features, eps(s) = phi(s) @ E, with the matrix E drawn per env and held for
algo.sde_sample_freq steps, so the exploration is smooth in time and consistent in state (a
perturbed feedback law rather than a fresh kick every 0.03 s). Per state the action is still a
diagonal Gaussian, N(mu(s), sqrt(phi(s)^2 @ sigma^2)), whose log-probability and KL the loss
and footsteps.learners.ppo.kl use as before (SB3's approximation: the steps are scored as if
independent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type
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


class StateDependentHead(nn.Module):
    """gSDE's head: loc from the network, scale(s) = sqrt(phi(s)^2 @ sigma^2) from the last hidden
    features phi (detached, SB3's learn_features=False: the noise does not train the trunk) and a
    learned log-sigma matrix [features, actions]. `net` is Sequential(obs_norm, MLP), as for
    GaussianHead; its MLP's last layer maps phi to loc."""

    def __init__(self, net: nn.Sequential, action_dim: int, init_std: float):
        super().__init__()
        self.net = net
        mlp = net[-1]
        self.feature_dim = mlp[-1].in_features
        # sigma starts so that an input with phi_i^2 = 1/2 on average (tanh units near their
        # middle) gets init_std; LearnerPPO.prepare re-centres it on the warm-up states.
        start = math.log(init_std) - 0.5 * math.log(0.5 * self.feature_dim)
        self.log_std = nn.Parameter(torch.full((self.feature_dim, action_dim), start))

    def _hidden(self, observation: torch.Tensor) -> torch.Tensor:
        hidden = self.net[0](observation)
        for layer in list(self.net[-1])[:-1]:  # the MLP's layers but its output layer
            hidden = layer(hidden)
        return hidden

    def features(self, observation: torch.Tensor) -> torch.Tensor:
        """phi(s): the MLP's last hidden activations, detached."""
        return self._hidden(observation).detach()

    def scale_of(self, features: torch.Tensor) -> torch.Tensor:
        variance = features.square() @ self.log_std.exp().square()
        return (variance + 1e-12).sqrt()

    def center_std(self, observation: torch.Tensor, init_std: float) -> None:
        """Shift log-sigma so that the mean scale over `observation` is init_std."""
        with torch.no_grad():
            mean_scale = self.scale_of(self.features(observation)).mean()
            self.log_std.add_(math.log(init_std) - math.log(float(mean_scale)))

    def parts(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(loc, scale, phi) from one pass through the network."""
        features = self._hidden(observation)
        detached = features.detach()
        return self.net[-1][-1](features), self.scale_of(detached), detached

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, scale, _ = self.parts(observation)
        return loc, scale


class HeldNoise:
    """gSDE's exploration matrices E ~ N(0, sigma^2), one per env, drawn again every `freq`
    draws (SB3's sde_sample_freq) or when the batch of envs changes shape. Exploration state,
    not a weight: not in any state_dict, not sent to collector workers, drawn afresh (from
    torch's random stream) after a resume."""

    def __init__(self, freq: int):
        self.freq, self.calls, self.matrix = int(freq), 0, None

    def get(self, shape: tuple[int, ...], sigma: torch.Tensor) -> torch.Tensor:
        if self.matrix is None or self.matrix.shape != shape or self.calls % self.freq == 0:
            self.matrix = torch.randn(shape, device=sigma.device, dtype=sigma.dtype) * sigma
            self.calls = 0
        self.calls += 1
        return self.matrix


class GSDEActor(ProbabilisticActor):
    """The ProbabilisticActor of a StateDependentHead whose exploring actions are mu(s) + phi(s) @ E
    (E from HeldNoise), their log-probabilities those of N(loc, scale); under a deterministic
    exploration type the action is loc. get_dist, which the loss uses, is the parent's; forward
    runs the network once per call (the parent's would sample a Gaussian action to be replaced)."""

    def __init__(self, head: StateDependentHead, sample_freq: int, **kwargs):
        super().__init__(TensorDictModule(head, in_keys=["observation"], out_keys=["loc", "scale"]), **kwargs)
        self._log_prob_key = next(k for k in self.out_keys if k not in ("loc", "scale", "action"))
        self._noise = HeldNoise(sample_freq)

    @property
    def head(self) -> StateDependentHead:
        return self.module[0].module  # the TensorDictModule __init__ built around it

    def forward(self, tensordict, *args, **kwargs):
        head = self.head
        loc, scale, features = head.parts(tensordict.get("observation"))
        if exploration_type() in (ExplorationType.RANDOM, None):
            with torch.no_grad():
                shape = (*features.shape[:-1], head.feature_dim, head.log_std.shape[-1])
                noise = self._noise.get(shape, head.log_std.exp())
                action = loc + (features.unsqueeze(-2) @ noise).squeeze(-2)
        else:
            action = loc  # the mean (evaluation)
        tensordict.set("loc", loc)
        tensordict.set("scale", scale)
        tensordict.set("action", action)
        tensordict.set(self._log_prob_key, torch.distributions.Normal(loc, scale).log_prob(action).sum(-1))
        return tensordict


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
    head: GaussianHead | StateDependentHead  # head.net: observation -> mean action; head.log_std
    input_layers: tuple[nn.Linear, ...]  # the first layer of each MLP: what reads obs_norm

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
    exploration: str = "white",
    sde_sample_freq: int = 4,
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
        exploration: "white" (GaussianHead) or "gsde" (StateDependentHead and GSDEActor, the
            noise held for `sde_sample_freq` steps; min_std does not apply).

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
    actor_kwargs = {
        "in_keys": ["loc", "scale"],
        "spec": action_spec,
        "distribution_class": IndependentNormal,
        "return_log_prob": True,
        "default_interaction_type": ExplorationType.RANDOM,
    }
    if exploration == "gsde":
        head = StateDependentHead(actor_net, action_dim, init_std)
        actor = GSDEActor(head, sde_sample_freq, **actor_kwargs)
    else:
        head = GaussianHead(actor_net, action_dim, init_std, min_std)
        actor = ProbabilisticActor(
            TensorDictModule(head, in_keys=["observation"], out_keys=["loc", "scale"]), **actor_kwargs
        )
    critic = ValueOperator(
        nn.Sequential(obs_norm, critic_mlp),
        in_keys=["observation"],
    )
    inputs = tuple(next(m for m in mlp.modules() if isinstance(m, nn.Linear)) for mlp in (actor_mlp, critic_mlp))
    return PPOModels(actor, critic, obs_norm, head, inputs)
