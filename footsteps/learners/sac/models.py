"""SAC's actor and critics, over one observation normalizer that the actor owns.

The actor is a TorchRL `ProbabilisticActor` with a `TanhNormal` whose low / high are the env's
action box (`env.action_spec`): [-1, 1]^56 for arch=simple (the env applies arch.action_offset /
action_scale itself), the +-decoder.max_latent latent box for arch=locomotion|general (the env's
LowLevelDecoder transform decodes it). Under ExplorationType.DETERMINISTIC it returns the tanh of
the mean, scaled to the box.

Observation normalization that replay can use: the replay buffer stores raw observations, and an
`ObservationNorm` at the input of the actor and of every critic normalizes at forward time, so a
replayed observation and a fresh one see the same, current statistics. The normalizer is a
submodule of the actor only (its statistics are in the policy's state_dict, the checkpoint's
"policy", and travel to collector workers with the policy's weights). The critics hold a plain
reference to it (`SharedNorm`), not a submodule, so the losses' stacked critic parameters and the
target critics hold no copy of the statistics that could drift from the actor's (a copy would be
stacked, and SoftUpdate would average it).

Critic types (algo.critic_type): mlp, layernorm (Linear-LayerNorm-activation), simba (Lee et al.
2024: a linear embedding, residual blocks x + MLP(LayerNorm(x)) with a 4x inner width, a final
LayerNorm) and batchrenorm (CrossQ, Bhatt et al. 2024: batch renormalization at the input and
after every hidden layer).
"""

from __future__ import annotations

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.envs.utils import ExplorationType
from torchrl.modules import MLP, BatchRenorm1d, ProbabilisticActor, TanhNormal, ValueOperator

from footsteps.learners.normalization import ObservationNorm

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
CRITIC_TYPES = ("mlp", "layernorm", "simba", "batchrenorm")
MIN_SCALE = 1e-4  # NormalParamExtractor's scale_lb; the biased softplus's own floor (0.01) sits above it


def activation_class(name: str) -> type[nn.Module]:
    if name not in ACTIVATIONS:
        raise ValueError(f"algo.activation must be one of {sorted(ACTIVATIONS)}, got {name!r}")
    return ACTIVATIONS[name]


class SharedNorm(nn.Module):
    """Applies the actor's ObservationNorm without owning it (no parameters, no buffers)."""

    def __init__(self, norm: ObservationNorm):
        super().__init__()
        self.__dict__["norm"] = norm  # not a submodule: its buffers stay the actor's alone

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x)


class BatchRenorm(BatchRenorm1d):
    """TorchRL's BatchRenorm1d, with two measured fixes, the same computation otherwise.

    - Its warm-up counter is kept at warmup_steps: TorchRL 0.14.1 calls
      `num_batches_tracked.clamp_max(warmup_steps)` out of place, so the counter grows without
      bound and the warm-up factor (counter // warmup_steps) reaches 2, 3, ... after 2x, 3x
      warmup_steps, multiplying the renormalization's r - 1 and d instead of holding them at the
      batch-renorm values. Clamping in place keeps the factor at 1 after the warm-up.
    - In training on [batch, features], the batch variance is the mean of squared deviations:
      torch's `x.var(0)` takes a slow path on the CPU (0.8-1.1 ms against 0.06 ms for [512, 256]
      on the 2-core machine, forward; 6 calls a CrossQ gradient step). Evaluation, and inputs of
      other shapes, go through TorchRL's forward unchanged.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self._train_forward(x) if self.training and x.dim() == 2 else super().forward(x)
        if self.training and self.warmup_steps > 0:
            self.num_batches_tracked.clamp_(max=self.warmup_steps)
        return out

    def _train_forward(self, x: torch.Tensor) -> torch.Tensor:
        """BatchRenorm1d.forward's training branch (torchrl/modules/models/batchrenorm.py)."""
        running_std = (self.running_var + self.eps).sqrt()
        b_mean = x.mean(0)
        b_var = (x - b_mean).square().mean(0)
        b_std = (b_var + self.eps).sqrt()
        r = torch.clamp(b_std.detach() / running_std, 1 / self.max_r, self.max_r)
        d = torch.clamp((b_mean.detach() - self.running_mean) / running_std, -self.max_d, self.max_d)
        if self.warmup_steps > 0:
            steps = self.num_batches_tracked
            factor = steps / self.warmup_steps if self.smooth else steps // self.warmup_steps
            r = 1.0 + (r - 1.0) * factor
            d = d * factor
        y = (x - b_mean) / b_std * r + d
        unbiased_var = b_var.detach() * x.shape[0] / (x.shape[0] - 1)
        with torch.no_grad():
            self.running_var += self.momentum * (unbiased_var - self.running_var)
            self.running_mean += self.momentum * (b_mean.detach() - self.running_mean)
            self.num_batches_tracked += 1
        return self.weight * y + self.bias


class ResidualBlock(nn.Module):
    """SimBa's block: x + Linear(act(Linear(LayerNorm(x)))), inner width 4x."""

    def __init__(self, width: int, activation: type[nn.Module]):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.mlp = nn.Sequential(nn.Linear(width, 4 * width), activation(), nn.Linear(4 * width, width))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.mlp(self.norm(x))


def critic_net(
    critic_type: str,
    in_features: int,
    hidden: list[int],
    activation: str,
    renorm_momentum: float = 0.01,
    renorm_warmup: int = 100_000,
) -> nn.Module:
    """in_features -> 1, of algo.critic_type."""
    act = activation_class(activation)
    hidden = list(hidden)
    if not hidden:
        raise ValueError("algo.critic_hidden_sizes must name at least one hidden layer, e.g. [256, 256]")
    if critic_type == "mlp":
        return MLP(in_features=in_features, out_features=1, num_cells=hidden, activation_class=act)
    if critic_type == "layernorm":
        layers, width = [], in_features
        for h in hidden:
            layers += [nn.Linear(width, h), nn.LayerNorm(h), act()]
            width = h
        return nn.Sequential(*layers, nn.Linear(width, 1))
    if critic_type == "simba":
        if len(set(hidden)) != 1:
            raise ValueError(
                f"algo.critic_type=simba uses residual blocks of one width: critic_hidden_sizes "
                f"lists one width per block and they must be equal, got {hidden} (e.g. [512, 512])"
            )
        width = hidden[0]
        blocks = [ResidualBlock(width, act) for _ in hidden]
        return nn.Sequential(nn.Linear(in_features, width), *blocks, nn.LayerNorm(width), nn.Linear(width, 1))
    if critic_type == "batchrenorm":

        def renorm(n):
            return BatchRenorm(n, momentum=renorm_momentum, warmup_steps=renorm_warmup)

        layers, width = [renorm(in_features)], in_features
        for h in hidden:
            layers += [nn.Linear(width, h), act(), renorm(h)]
            width = h
        return nn.Sequential(*layers, nn.Linear(width, 1))
    raise ValueError(f"algo.critic_type must be one of {list(CRITIC_TYPES)}, got {critic_type!r}")


class QNet(nn.Module):
    """Q(observation, action): the shared observation norm, then the critic network."""

    def __init__(self, norm: ObservationNorm, net: nn.Module):
        super().__init__()
        self.norm = SharedNorm(norm)
        self.net = net

    def inputs(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The critic network's input: the normalized observation and the raw action."""
        return torch.cat([self.norm(observation), action], dim=-1)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(self.inputs(observation, action))


def action_box(action_spec) -> tuple[torch.Tensor, torch.Tensor]:
    """One env's low / high (a batched env's spec repeats them per env)."""
    dim = action_spec.shape[-1]
    low = action_spec.space.low.reshape(-1, dim)[0].clone().float()
    high = action_spec.space.high.reshape(-1, dim)[0].clone().float()
    return low, high


def make_actor(
    observation_size: int,
    action_spec,
    hidden_sizes: list[int],
    activation: str,
    init_std: float,
    normalize_observations: bool = True,
    safe_tanh: bool = True,
) -> tuple[ProbabilisticActor, ObservationNorm]:
    """observation -> TanhNormal over the env's action box; returns (actor, its normalizer).

    The pre-tanh std starts at init_std / half the box's width (arch.init_std is in action
    units: 0.5 of [-1, 1] for simple, 2.5 of +-3 for the latent archs), through a biased
    softplus so that a zero network output gives it.

    Args:
        observation_size: width of the assembled "observation" vector.
        action_spec: the env's action spec, a Bounded box (batched or not); low / high are
            taken from its first row (action_box) and the spec itself becomes the actor's.
        hidden_sizes: hidden layer widths of the MLP (algo.hidden_sizes).
        activation: "tanh" | "relu" | "elu" (algo.activation).
        init_std: the initial std in action units (arch.init_std); the pre-tanh std starts at
            max(init_std / mean half-width of the box, 2 * MIN_SCALE). A start below 0.01 (the
            biased softplus's min_val) is not reachable: it starts at about 0.01 instead.
        normalize_observations: False makes the ObservationNorm the identity.
        safe_tanh: TorchRL's TanhNormal safe_tanh (clamps the tanh away from +-1); off for
            torch.compile, which it breaks.

    Returns:
        (actor, obs_norm): `actor` a ProbabilisticActor whose network (ObservationNorm, MLP,
        NormalParamExtractor) reads "observation" and writes "loc" and "scale" (pre-tanh; scale
        > 0.01, the biased softplus's own floor, so scale_lb=MIN_SCALE never binds), then
        "action" from a TanhNormal(low, high, tanh_loc=False): a sample under
        ExplorationType.RANDOM (the default), the tanh of the mean scaled to the box under
        DETERMINISTIC; no log-probability is written (return_log_prob=False). `obs_norm` is
        the actor's input ObservationNorm (its first layer), for the critics to share.

    Raises:
        ValueError: `activation` is not tanh / relu / elu.
    """
    low, high = action_box(action_spec)
    half = float(((high - low) / 2).mean())
    scale0 = max(init_std / half, 2 * MIN_SCALE)
    obs_norm = ObservationNorm(observation_size, enabled=normalize_observations)
    mlp = MLP(
        in_features=observation_size,
        out_features=2 * action_spec.shape[-1],
        num_cells=list(hidden_sizes),
        activation_class=activation_class(activation),
    )
    net = nn.Sequential(
        obs_norm, mlp, NormalParamExtractor(scale_mapping=f"biased_softplus_{scale0}", scale_lb=MIN_SCALE)
    )
    actor = ProbabilisticActor(
        TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high, "tanh_loc": False, "safe_tanh": safe_tanh},
        default_interaction_type=ExplorationType.RANDOM,
        return_log_prob=False,
    )
    return actor, obs_norm


def actor_norm(actor: ProbabilisticActor) -> ObservationNorm:
    """The ObservationNorm at the actor's input (make_actor puts it first)."""
    norm = actor.module[0].module[0]
    if not isinstance(norm, ObservationNorm):
        raise TypeError(
            f"the actor's first layer is {type(norm).__name__}, not the ObservationNorm make_actor puts there"
        )
    return norm


def make_critics(
    norm: ObservationNorm,
    observation_size: int,
    action_dim: int,
    num: int,
    critic_type: str,
    hidden: list[int],
    activation: str,
    renorm_momentum: float = 0.01,
    renorm_warmup: int = 100_000,
) -> list[ValueOperator]:
    """`num` independently initialized Q networks (the loss stacks their parameters).

    Args:
        norm: the actor's ObservationNorm (make_actor); each critic applies it through a
            SharedNorm reference, so its statistics are not in the critics' parameters/buffers.
        observation_size: width of the "observation" vector.
        action_dim: the action size (one env's; the critic input is observation_size +
            action_dim wide).
        num: how many Q networks (algo.num_critics).
        critic_type: "mlp" | "layernorm" | "simba" | "batchrenorm" (algo.critic_type; see
            critic_net).
        hidden: hidden widths (algo.critic_hidden_sizes); for simba one width per residual
            block, all equal.
        activation: "tanh" | "relu" | "elu" (algo.activation).
        renorm_momentum: batchrenorm's running-statistics momentum (algo.renorm_momentum).
        renorm_warmup: batchrenorm's gradient steps of plain batch norm before renormalization
            (algo.renorm_warmup_steps).

    Returns:
        A list of `num` ValueOperators, each reading "observation" and "action" and writing
        "state_action_value" [..., 1] (QNet: the shared norm on the observation, concatenated
        with the raw action, then the critic network).

    Raises:
        ValueError: `num` < 1, `critic_type` or `activation` not known, `hidden` empty, or
            unequal widths for simba.
    """
    if num < 1:
        raise ValueError(f"algo.num_critics must be at least 1, got {num}")
    return [
        ValueOperator(
            QNet(
                norm,
                critic_net(
                    critic_type, observation_size + action_dim, hidden, activation, renorm_momentum, renorm_warmup
                ),
            ),
            in_keys=["observation", "action"],
        )
        for _ in range(num)
    ]


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


__all__ = [
    "CRITIC_TYPES",
    "BatchRenorm",
    "QNet",
    "ResidualBlock",
    "SharedNorm",
    "actor_norm",
    "action_box",
    "critic_net",
    "make_actor",
    "make_critics",
    "count_parameters",
]
