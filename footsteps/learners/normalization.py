"""Running statistics for observation and reward normalization (thesis Table 7.1).

Both live in modules with buffers, so their statistics travel with the checkpoint and with the
weights sent to collector workers. They are updated by the training loop from each collected
batch, after the update that used it, so a batch is collected and trained on with the same
statistics.
"""

from __future__ import annotations

import torch
from torch import nn


class RunningMeanStd(nn.Module):
    """Mean and variance over everything seen so far (parallel-variance merge)."""

    def __init__(self, shape: tuple[int, ...] = (), eps: float = 1e-8):
        super().__init__()
        self.register_buffer("mean", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("var", torch.ones(shape, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(eps, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, *self.mean.shape).to(torch.float64)
        batch_mean, batch_var, n = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean += delta * n / total
        self.var.copy_((self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total)
        self.count.copy_(total)


class ObservationNorm(nn.Module):
    """(x - mean) / sqrt(var + eps), clipped to +-clip; the identity when disabled."""

    def __init__(self, size: int, enabled: bool = True, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.stats = RunningMeanStd((size,))
        self.enabled, self.clip, self.eps = enabled, clip, eps
        self._cached: tuple | None = None  # (mean, var as computed from; dtype; mean, std in it)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        mean, std = self._mean_std(x.dtype)
        return ((x - mean) / std).clamp(-self.clip, self.clip)

    def _mean_std(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """The statistics in `dtype`, computed once per change of them: a SAC gradient step
        normalizes 8 batches with the same statistics (actor, critics, target critics, s and s').
        The cache is checked against the statistics' values, not their identity or version:
        a collector's weight update writes the buffers through `.data` (no version bump), and a
        loss module's parameter swap puts other tensors with the same values in place."""
        mean, var = self.stats.mean, self.stats.var
        if torch.compiler.is_compiling():  # no Python-side cache inside a compiled graph
            return mean.to(dtype), torch.sqrt(var.to(dtype) + self.eps)
        c = self._cached
        stale = c is None or c[2] != dtype or c[0].device != mean.device
        if stale or not (torch.equal(c[0], mean) and torch.equal(c[1], var)):
            with torch.inference_mode(False), torch.no_grad():  # plain tensors even if built in inference
                c = self._cached = (
                    mean.clone(),
                    var.clone(),
                    dtype,
                    mean.to(dtype),
                    torch.sqrt(var.to(dtype) + self.eps),
                )
        return c[3], c[4]

    def update(self, x: torch.Tensor) -> None:
        if self.enabled:
            self.stats.update(x)


@torch.no_grad()
def update_preserving(norm: ObservationNorm, x: torch.Tensor, layers: list[nn.Linear]) -> None:
    """Update `norm`'s statistics from x, and re-express the Linear `layers` that read its output
    in the new statistics, so that each computes the same function of the raw observation as
    before (exactly, wherever no input is clipped): W' = W diag(s'/s), b' = b + W (m' - m) / s.
    The normalization follows the data without moving the policy (PopArt's idea, at the input)."""
    if not norm.enabled:
        return
    old_mean, old_std = norm.stats.mean.clone(), torch.sqrt(norm.stats.var + norm.eps)
    norm.update(x)
    new_mean, new_std = norm.stats.mean, torch.sqrt(norm.stats.var + norm.eps)
    for layer in layers:
        weight = layer.weight
        layer.bias += weight @ ((new_mean - old_mean) / old_std).to(weight.dtype)  # with the old W
        weight *= (new_std / old_std).to(weight.dtype)


class ReturnNormalizer(nn.Module):
    """Scales rewards by the running std of the discounted return, as SB3's VecNormalize does."""

    def __init__(self, gamma: float, enabled: bool = True, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.stats = RunningMeanStd(())
        self.gamma, self.enabled, self.clip, self.eps = gamma, enabled, clip, eps
        self.returns: torch.Tensor | None = None  # per env, carried across batches

    @torch.no_grad()
    def __call__(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """reward, done: [num_envs, T, 1] in time order; returns the scaled rewards."""
        if not self.enabled:
            return reward
        if self.returns is None or self.returns.shape != reward.shape[:1]:
            self.returns = torch.zeros(reward.shape[0], dtype=torch.float64, device=reward.device)
        discounted = torch.empty(reward.shape[:2], dtype=torch.float64, device=reward.device)
        for t in range(reward.shape[1]):
            self.returns = self.returns * self.gamma + reward[:, t, 0].to(torch.float64)
            discounted[:, t] = self.returns
            self.returns = self.returns * (~done[:, t, 0]).to(torch.float64)
        self.stats.update(discounted)
        scale = torch.sqrt(self.stats.var + self.eps).to(reward.dtype)
        return (reward / scale).clamp(-self.clip, self.clip)
