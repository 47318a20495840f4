"""TorchRL's SoftUpdate, with the per-step Polyak average in one foreach call.

SoftUpdate.step walks the loss's source and target parameter TensorDicts and calls one
`lerp_` per parameter, about 1.2 ms of Python per gradient step for twin 2 x 256 critics
(some 5 % of a step at batch 256, torch.profiler / cProfile). The pairs of tensors do not
change after the loss is built (the optimizers and load_state_dict update them in place), so
this subclass collects them once and averages them all with `torch._foreach_lerp_`: the same
target <- target + tau (source - target) on the same tensors, as TorchRL's own optimizers'
foreach paths do.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.objectives import SoftUpdate


class ForeachSoftUpdate(SoftUpdate):
    """SoftUpdate(loss, tau=...) whose step() is one torch._foreach_lerp_ over all pairs."""

    _pairs: tuple[list[torch.Tensor], list[torch.Tensor]] | None = None

    def _collect_pairs(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        sources, targets = [], []
        for key, source in self._sources.items():
            target = self._targets.get(f"target_{key}")
            if isinstance(source, TensorDictBase):
                leaves = list(source.keys(True, True))
                sources += [source.get(k).data for k in leaves]
                targets += [target.get(k).data for k in leaves]
            else:
                sources.append(source.data)
                targets.append(target.data)
        if any(t.requires_grad for t in targets):
            raise RuntimeError("the target parameter is part of a graph.")
        return sources, targets

    def step(self) -> None:
        if not self.initialized:
            super().step()  # TorchRL's own error
        for name in self._target_names:  # as SoftUpdate.step: the loss's target properties
            getattr(self.loss_module, name)
        if self._pairs is None:
            self._pairs = self._collect_pairs()
        sources, targets = self._pairs
        torch._foreach_lerp_(targets, sources, 1 - self.eps)
