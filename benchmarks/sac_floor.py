"""A plain-PyTorch SAC gradient step: the floor that footsteps's SAC update is timed against.

The same math and sizes as footsteps.learners.sac at critic_type=mlp, written the way a
hand-rolled SAC would be, with no TensorDict, vmap or loss module: an observation norm, a
TanhNormal actor (biased-softplus std), `num_critics` separate critic MLPs (LayerNorm after each
hidden Linear when `layernorm`, as critic_type=layernorm) and their target copies; one step =
critic loss (min over the target critics of Q(s', a') - alpha log pi, masked by terminated) -> Adam;
actor loss with the critics frozen -> Adam; alpha loss -> Adam; Polyak update by
torch._foreach_lerp_. Every step updates the actor (policy_delay 1).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def mlp(inp: int, out: int, hidden: list[int], layernorm: bool = False) -> nn.Sequential:
    layers, width = [], inp
    for h in hidden:
        layers += [nn.Linear(width, h), *([nn.LayerNorm(h)] if layernorm else []), nn.ReLU()]
        width = h
    return nn.Sequential(*layers, nn.Linear(width, out))


class PlainSAC:
    def __init__(
        self,
        obs: int,
        act: int,
        hidden: list[int],
        critic_hidden: list[int],
        num_critics: int = 2,
        lr: float = 3e-4,
        gamma: float = 0.99,
        tau: float = 0.005,
        fused: bool = False,
        layernorm: bool = False,
    ):
        self.act, self.gamma, self.tau = act, gamma, tau
        self.mean, self.std = torch.zeros(obs), torch.ones(obs)
        self.actor = mlp(obs, 2 * act, hidden)
        self.critics = nn.ModuleList(mlp(obs + act, 1, critic_hidden, layernorm) for _ in range(num_critics))
        self.targets = nn.ModuleList(mlp(obs + act, 1, critic_hidden, layernorm) for _ in range(num_critics))
        self.targets.load_state_dict(self.critics.state_dict())
        self.targets.requires_grad_(False)
        self.log_alpha = torch.zeros((), requires_grad=True)
        self.target_entropy = -float(act)
        self.bias = math.log(math.expm1(0.5))  # biased softplus: softplus(x + bias) = 0.5 at x = 0
        fused = True if fused else None
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr, fused=fused)
        self.opt_critic = torch.optim.Adam(self.critics.parameters(), lr, fused=fused)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr, fused=fused)

    def norm(self, x):
        return ((x - self.mean) / self.std).clamp(-10, 10)

    def pi(self, obs):
        loc, raw = self.actor(self.norm(obs)).chunk(2, -1)
        scale = F.softplus(raw + self.bias).clamp_min(1e-4)
        u = loc + scale * torch.randn_like(loc)
        a = torch.tanh(u)
        logp = (-((u - loc) ** 2) / (2 * scale**2) - scale.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        logp = logp - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return a, logp

    def q(self, nets, obs, a):
        x = torch.cat([self.norm(obs), a], -1)
        return torch.stack([n(x).squeeze(-1) for n in nets])

    def step(self, b: dict) -> None:
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            a2, logp2 = self.pi(b["next_observation"])
            q2 = self.q(self.targets, b["next_observation"], a2).min(0).values - alpha * logp2
            y = b["reward"] + self.gamma * (~b["terminated"]).float() * q2
        q = self.q(self.critics, b["observation"], b["action"])
        loss_q = ((q - y) ** 2).mean(-1).sum()
        self.opt_critic.zero_grad(set_to_none=True)
        loss_q.backward()
        self.opt_critic.step()

        self.critics.requires_grad_(False)
        a, logp = self.pi(b["observation"])
        loss_pi = (alpha * logp - self.q(self.critics, b["observation"], a).min(0).values).mean()
        self.opt_actor.zero_grad(set_to_none=True)
        loss_pi.backward()
        self.opt_actor.step()
        self.critics.requires_grad_(True)

        loss_alpha = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.opt_alpha.zero_grad(set_to_none=True)
        loss_alpha.backward()
        self.opt_alpha.step()

        with torch.no_grad():
            torch._foreach_lerp_(list(self.targets.parameters()), list(self.critics.parameters()), self.tau)


def random_batch(n: int, obs: int, act: int) -> dict:
    return {
        "observation": torch.randn(n, obs),
        "action": torch.rand(n, act) * 2 - 1,
        "next_observation": torch.randn(n, obs),
        "reward": torch.randn(n),
        "terminated": torch.rand(n) < 0.05,
    }
