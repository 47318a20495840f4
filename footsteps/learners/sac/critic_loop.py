"""The critic ensemble evaluated as a plain loop over its members, inside TorchRL's SAC losses.

SACLoss and CrossQLoss keep the ensemble's parameters stacked (one TensorDict, leading dim
num_critics) and evaluate the critic network over them through `_vmap_qnetworkN0`: torch.vmap,
or with `deactivate_vmap` TorchRL's pseudo-vmap, a Python loop that unbinds the input and
parameter TensorDicts, swaps each member's tensors into the module with `to_module` and stacks
the output TensorDicts. On the CPU at batch 256 that bookkeeping is ~2 ms of a ~25 ms gradient
step (benchmarks/README.md). `CriticLoop` computes the same thing with less of it: the shared
observation norm and the (observation, action) concatenation once per call rather than once
per member, then each member's network through torch.func.functional_call on views of the
stacked tensors, so gradients and batch-renorm statistic updates land in the stacked tensors
as before. The losses' math is TorchRL's; only this evaluation step is replaced
(`LoopedSACLoss`, `LoopedCrossQLoss`: algo.critic_vmap=false). tests/test_sac.py holds it equal
to TorchRL's pseudo-vmap: critic, actor and alpha losses, gradients, batch-renorm statistics.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torch.func import functional_call
from torchrl.objectives import CrossQLoss, SACLoss

from footsteps.learners.sac.models import QNet


class CriticLoop:
    """(td, stacked params) -> TensorDict [num, *td.batch_size] with the critics' values, as the
    losses' `_vmap_qnetworkN0` returns them (the key they read: the critic's out_key)."""

    def __init__(self, qvalue_network, num: int):
        qnet = getattr(qvalue_network, "module", None)
        if not isinstance(qnet, QNet) or list(qvalue_network.in_keys) != ["observation", "action"]:
            raise TypeError(
                "CriticLoop evaluates the ValueOperator(QNet) critics of footsteps.learners.sac.models; "
                f"got {type(qvalue_network).__name__} over {type(qnet).__name__}"
            )
        self.qnet, self.num = qnet, int(num)
        self.out_key = qvalue_network.out_keys[0]

    def __call__(self, td: TensorDictBase, params: TensorDictBase) -> TensorDictBase:
        x = self.qnet.inputs(td.get("observation"), td.get("action"))
        stacked = dict(params.get("module").get("net").flatten_keys(".").items())
        values = [
            functional_call(self.qnet.net, {name: t[i] for name, t in stacked.items()}, (x,)) for i in range(self.num)
        ]
        return TensorDict({self.out_key: torch.stack(values)}, batch_size=[self.num, *td.batch_size], device=td.device)


class _CriticLoopVmap:
    """A loss mixin: with deactivate_vmap, the ensemble's evaluation is CriticLoop."""

    def _make_vmap(self):
        super()._make_vmap()
        if self.deactivate_vmap:
            self._vmap_qnetworkN0 = CriticLoop(self.qvalue_network, self.num_qvalue_nets)


class LoopedSACLoss(_CriticLoopVmap, SACLoss):
    """TorchRL's SACLoss whose critic ensemble, with deactivate_vmap, runs through CriticLoop."""


class LoopedCrossQLoss(_CriticLoopVmap, CrossQLoss):
    """TorchRL's CrossQLoss whose critic ensemble, with deactivate_vmap, runs through CriticLoop."""
