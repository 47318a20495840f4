"""Where each layer of the decoder MLP sits inside its ``nn.Sequential``.

MoCapAct builds the decoder with ``create_mlp``: per hidden layer ``Linear``, then
``LayerNorm`` if enabled, then the activation; a final ``Linear`` to the action size.
:class:`~footsteps.decoders.decoder.MocapActDecoder` builds the same sequence, so the
loader and the module agree on parameter names through this one function.
"""

from __future__ import annotations


def mlp_module_index(layer: int, layer_norm: bool, norm: bool = False) -> int:
    """Sequential index of hidden/final layer ``layer``'s Linear (or its LayerNorm)."""
    stride = 3 if layer_norm else 2  # Linear, [LayerNorm], activation
    return layer * stride + (1 if norm else 0)
