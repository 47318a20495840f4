"""MoCapAct's frozen low-level decoder: loading, module, TorchRL transform, download.

``LowLevelDecoder`` (the TorchRL transform) is imported lazily so that
``python -m footsteps.decoders fetch`` does not pay for importing torchrl.
"""

from .checkpoint import (
    DECODER_OBSERVABLES,
    DecoderCheckpoint,
    DecoderCheckpointError,
    DecoderCheckpointNotFoundError,
    load_decoder_checkpoint,
)
from .decoder import MocapActDecoder, load_decoder
from .fetch import (
    MOCAPACT_MODELS_URL,
    DecoderFetchError,
    cached_checkpoint_path,
    default_cache_dir,
    fetch_decoders,
    resolve_checkpoint,
)

__all__ = [
    "DECODER_OBSERVABLES",
    "DecoderCheckpoint",
    "DecoderCheckpointError",
    "DecoderCheckpointNotFoundError",
    "DecoderFetchError",
    "LowLevelDecoder",
    "MOCAPACT_MODELS_URL",
    "MocapActDecoder",
    "cached_checkpoint_path",
    "default_cache_dir",
    "fetch_decoders",
    "load_decoder",
    "load_decoder_checkpoint",
    "resolve_checkpoint",
]


def __getattr__(name: str):
    if name == "LowLevelDecoder":
        from .transform import LowLevelDecoder

        return LowLevelDecoder
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
