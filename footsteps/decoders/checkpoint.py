"""Read the low-level decoder out of a MoCapAct multi-clip (NpmpPolicy) checkpoint.

What the real files hold (from MoCapAct's source: ``mocapact/distillation/model.py``,
``train.py``, ``config.py``, ``sb3/features_extractor.py``, ``sb3/torch_layers.py``,
``observables.py``; PyTorch Lightning 1.6, stable-baselines3 1.5, gym < 0.24):

* The ``.ckpt`` is Lightning's ``torch.save`` zip of a dict: ``state_dict``,
  ``hyper_parameters``, ``hparams_name``, ``epoch``, ``global_step``,
  ``pytorch-lightning_version``, ``optimizer_states``, ``lr_schedulers``, ``callbacks``,
  ``loops``. Only the first two matter here.
* ``state_dict``: ``action_decoder.<i>.{weight,bias}`` is the decoder, an
  ``nn.Sequential`` from ``create_mlp``: per hidden layer Linear, LayerNorm (when
  ``layer_norm``), activation; then a final Linear to the 56 actions, plus a Tanh only
  when ``squash_output`` (off for the released models). With LayerNorm the Linear
  indices are 0, 3, 6, 9 and the LayerNorms 1, 4, 7. ``reference_encoder.encoder.*``
  (the clip-tracking encoder) is ignored.
* ``hyper_parameters`` is ``dict(model.hparams)``: every NpmpPolicy ``__init__``
  argument (Lightning's ``save_hyperparameters``): ``observation_space`` /
  ``action_space`` (gym ``Dict``/``Box``), ``observables`` (an ml_collections
  ``ConfigDict`` with ``ref_encoder`` and ``decoder`` tuples, because train.py passes
  ``**FLAGS.model.config``), ``ref_steps``, ``learning_rate``, ``embed_size``,
  ``ref_encoder_n_layers``, ``ref_encoder_layer_size``, ``decoder_n_layers``,
  ``decoder_layer_size``, ``recurrent_encoder``, ``layer_norm``,
  ``embedding_kl_weight``, ``embedding_correlation``, ``seq_steps``,
  ``activation_fn`` (a string such as ``'torch.nn.ELU'``), ``squash_output``,
  ``std_dev``, ``features_extractor_class`` (a class reference),
  ``features_extractor_kwargs``, ``optimizer_class`` (``torch.optim.Adam``),
  ``optimizer_kwargs``, ``optimizer_scheduler_class``, ``optimizer_scheduler_kwargs``.
* ``features_extractor_kwargs`` = ``{'observable_keys': <observables>, 'obs_rms': ...}``;
  ``obs_rms`` maps every ``'walker/<key>'`` of the dataset to a stable-baselines3
  ``RunningMeanStd`` (attributes ``mean``, ``var`` float arrays, ``count``).
* The decoder's input is the ``'decoder'`` sub-extractor of
  ``CmuHumanoidFeaturesExtractor``: the keys of ``observables['decoder']``
  (``BASE_OBSERVABLES``) concatenated in that order, each normalized as
  ``(x - mean) / sqrt(var + 1e-8)``; then ``cat[proprio, z]`` feeds the MLP.

The pickle is read with :mod:`footsteps.decoders.restricted_pickle`, so loading needs
none of mocapact, stable_baselines3, gym, ml_collections or pytorch_lightning.

This layout was derived from the source; no released file could be opened where this
was written (no internet). The loader therefore reads sizes from the weights, takes
``embed_size`` from ``hyper_parameters``, cross-checks the rest, and fails loudly rather
than guessing; ``footsteps.decoders.testing`` writes files in this format for tests.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from footsteps.safe_files import UnsafeFileError, check_regular_file, python3_name, refuse_torchscript

from .layout import mlp_module_index
from .restricted_pickle import (
    UnknownPickledClassError,
    restricted_pickle_module,
    stand_in_name,
)

__all__ = [
    "ACTION_SIZE",
    "DECODER_OBSERVABLES",
    "DecoderCheckpoint",
    "DecoderCheckpointError",
    "DecoderCheckpointNotFoundError",
    "SUPPORTED_ACTIVATIONS",
    "load_decoder_checkpoint",
]

# MoCapAct's BASE_OBSERVABLES (the decoder's proprioception) and their sizes on the
# position-controlled V2020 CMU humanoid: 205 values in this order.
DECODER_OBSERVABLES: tuple[tuple[str, int], ...] = (
    ("walker/joints_pos", 56),
    ("walker/joints_vel", 56),
    ("walker/sensors_velocimeter", 3),
    ("walker/sensors_gyro", 3),
    ("walker/end_effectors_pos", 12),
    ("walker/world_zaxis", 3),
    ("walker/actuator_activation", 56),
    ("walker/sensors_touch", 10),
    ("walker/sensors_torque", 6),
)
ACTION_SIZE = 56
NORMALIZATION_EPS = 1e-8  # CmuHumanoidFeaturesExtractor: std = sqrt(var + 1e-8)
SUPPORTED_ACTIVATIONS = ("ELU", "Tanh", "ReLU", "LeakyReLU", "GELU", "SiLU", "Sigmoid", "Softplus")
_DEFAULT_ACTIVATION = "torch.nn.Tanh"  # NpmpPolicy's default activation_fn
_DECODER_PREFIX = "action_decoder."


class DecoderCheckpointError(ValueError):
    """The file is not a usable MoCapAct low-level policy checkpoint."""


class DecoderCheckpointNotFoundError(DecoderCheckpointError, FileNotFoundError):
    """The checkpoint path does not exist."""


@dataclass(frozen=True)
class DecoderCheckpoint:
    """Everything needed to rebuild the frozen decoder, read from one ``.ckpt``."""

    path: Path
    embed_size: int
    activation: str  # torch.nn class name, e.g. "ELU"
    layer_norm: bool
    hidden_sizes: tuple[int, ...]
    obs_keys: tuple[str, ...]  # "walker/<key>", MoCapAct order
    obs_sizes: tuple[int, ...]
    obs_mean: dict[str, torch.Tensor] = field(repr=False)  # per key, float32
    obs_var: dict[str, torch.Tensor] = field(repr=False)
    state_dict: dict[str, torch.Tensor] = field(repr=False)  # keys of MocapActDecoder.mlp
    action_size: int = ACTION_SIZE
    squash_output: bool = False
    std_dev: float = 0.1  # the decoder Gaussian's fixed std (we use its mean)

    @property
    def proprio_size(self) -> int:
        return sum(self.obs_sizes)

    @property
    def input_size(self) -> int:
        return self.proprio_size + self.embed_size


@dataclass(frozen=True)
class _DecoderLayer:
    index: int
    weight: torch.Tensor
    bias: torch.Tensor
    norm_weight: torch.Tensor | None = None
    norm_bias: torch.Tensor | None = None


def load_decoder_checkpoint(path: str | Path) -> DecoderCheckpoint:
    """Load and validate the decoder part of a MoCapAct NpmpPolicy ``.ckpt``."""
    path = Path(path).expanduser()
    raw = _read_checkpoint_file(path)
    state_dict = _require_mapping(raw, "state_dict", path, where="the checkpoint")
    hparams = _require_mapping(raw, "hyper_parameters", path, where="the checkpoint")

    embed_size = _embed_size(hparams, path)
    layers = _decoder_layers(state_dict, path)
    layer_norm = _layer_norm(layers, hparams, path)
    hidden_sizes = tuple(int(layer.weight.shape[0]) for layer in layers[:-1])
    _check_hidden_hparams(hidden_sizes, hparams, path)

    obs_keys = _decoder_observables(hparams, path)
    obs_sizes = tuple(dict(DECODER_OBSERVABLES)[key] for key in obs_keys)
    _check_io_sizes(layers, sum(obs_sizes), embed_size, path)
    obs_mean, obs_var = _obs_normalization(hparams, obs_keys, obs_sizes, path)

    return DecoderCheckpoint(
        path=path,
        embed_size=embed_size,
        activation=_activation_name(hparams, path),
        layer_norm=layer_norm,
        hidden_sizes=hidden_sizes,
        obs_keys=obs_keys,
        obs_sizes=obs_sizes,
        obs_mean=obs_mean,
        obs_var=obs_var,
        state_dict=_renumbered_state_dict(layers, layer_norm),
        action_size=int(layers[-1].weight.shape[0]),
        squash_output=bool(hparams.get("squash_output", False)),
        std_dev=float(hparams.get("std_dev", 0.1)),
    )


# --- reading the file -------------------------------------------------------------


def _read_checkpoint_file(path: Path) -> Mapping:
    if not path.exists():
        raise DecoderCheckpointNotFoundError(f"decoder checkpoint {path} does not exist")
    try:
        check_regular_file(path, "decoder checkpoint")  # a directory, a FIFO, a socket
        refuse_torchscript(path, "decoder checkpoint")  # torch.load would hand it to torch.jit.load
    except UnsafeFileError as err:
        raise DecoderCheckpointError(str(err)) from None
    with path.open("rb") as f:
        magic = f.read(2)
    if magic == b"\x1f\x8b":
        raise DecoderCheckpointError(
            f"{path} is a gzip archive, not a checkpoint; extract model.ckpt from it "
            "(`python -m footsteps.decoders fetch` does this for MoCapAct's multiclip_policy.tar.gz)"
        )
    try:
        raw = torch.load(path, map_location="cpu", pickle_module=restricted_pickle_module, weights_only=False)
    except UnknownPickledClassError as err:
        raise DecoderCheckpointError(
            f"{path}: refusing to unpickle {python3_name(err.module, err.name)}: it is not among the "
            "classes a MoCapAct checkpoint references, so the file may not be a MoCapAct checkpoint"
        ) from None
    except Exception as err:  # torch/zip/pickle all raise their own types here
        raise DecoderCheckpointError(
            f"{path} is not a readable PyTorch checkpoint (torch.save zip or pickle): {type(err).__name__}: {err}"
        ) from err
    if not isinstance(raw, Mapping):
        raise DecoderCheckpointError(f"{path} holds a {type(raw).__name__}, not a Lightning checkpoint dict")
    return raw


def _require_mapping(container: Mapping, key: str, path: Path, where: str) -> Mapping:
    if key not in container:
        keys = ", ".join(sorted(map(str, container.keys()))) or "nothing"
        raise DecoderCheckpointError(
            f"{path}: {where} has no {key!r} (it has: {keys}); "
            "expected a MoCapAct Lightning checkpoint (multiclip_policy/.../model.ckpt)"
        )
    value = _as_mapping(container[key])
    if value is None:
        raise DecoderCheckpointError(f"{path}: {key!r} in {where} is a {type(container[key]).__name__}, not a dict")
    return value


def _as_mapping(obj: Any) -> Mapping | None:
    """A dict view of a dict, an ml_collections ConfigDict stand-in, or None."""
    if isinstance(obj, Mapping):
        return obj
    state = getattr(obj, "__dict__", {})
    if isinstance(state.get("_fields"), Mapping):  # ConfigDict
        return state["_fields"]
    if "_configdict" in state:  # FrozenConfigDict
        return _as_mapping(state["_configdict"])
    return None


# --- hyper-parameters ---------------------------------------------------------------


def _embed_size(hparams: Mapping, path: Path) -> int:
    if "embed_size" not in hparams:
        raise DecoderCheckpointError(
            f"{path}: hyper_parameters has no 'embed_size'; is this an NpmpPolicy (multi-clip) "
            "checkpoint? Clip experts and MLP policies have no latent decoder"
        )
    embed_size = hparams["embed_size"]
    if isinstance(embed_size, bool) or not isinstance(embed_size, (int, np.integer)) or embed_size <= 0:
        raise DecoderCheckpointError(
            f"{path}: hyper_parameters['embed_size'] = {embed_size!r} is not a positive integer"
        )
    return int(embed_size)


def _activation_name(hparams: Mapping, path: Path) -> str:
    activation = hparams.get("activation_fn", _DEFAULT_ACTIVATION)
    if isinstance(activation, str):
        name = activation.rsplit(".", 1)[-1]
    elif stand_in_name(activation):
        name = stand_in_name(activation).rsplit(".", 1)[-1]
    else:
        name = getattr(activation, "__name__", repr(activation))
    if name not in SUPPORTED_ACTIVATIONS:
        raise DecoderCheckpointError(
            f"{path}: unsupported activation_fn {activation!r}; supported: " + ", ".join(SUPPORTED_ACTIVATIONS)
        )
    return name


def _decoder_observables(hparams: Mapping, path: Path) -> tuple[str, ...]:
    """The checkpoint's decoder keys, which must be MoCapAct's BASE_OBSERVABLES."""
    expected = tuple(key for key, _ in DECODER_OBSERVABLES)
    found = _stored_decoder_observables(hparams)
    if found is not None and found != expected:
        raise DecoderCheckpointError(
            f"{path}: the decoder reads observables {list(found)}, but this loader supports "
            f"MoCapAct's BASE_OBSERVABLES {list(expected)}"
        )
    return expected


def _stored_decoder_observables(hparams: Mapping) -> tuple[str, ...] | None:
    kwargs = _as_mapping(hparams.get("features_extractor_kwargs")) or {}
    for candidate in (hparams.get("observables"), kwargs.get("observable_keys")):
        observables = _as_mapping(candidate)
        keys = observables.get("decoder") if observables is not None else None
        if isinstance(keys, (list, tuple)) and all(isinstance(key, str) for key in keys):
            return tuple(keys)
    return None  # not stored in a readable form: MoCapAct's default applies


def _obs_normalization(
    hparams: Mapping, obs_keys: tuple[str, ...], obs_sizes: tuple[int, ...], path: Path
) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    kwargs = _as_mapping(hparams.get("features_extractor_kwargs"))
    if kwargs is None or "obs_rms" not in kwargs:
        raise DecoderCheckpointError(
            f"{path}: hyper_parameters['features_extractor_kwargs'] has no 'obs_rms' "
            "(the decoder's observation normalization)"
        )
    obs_rms = _as_mapping(kwargs["obs_rms"])
    if obs_rms is None:
        raise DecoderCheckpointError(
            f"{path}: features_extractor_kwargs['obs_rms'] is {kwargs['obs_rms']!r}, not a dict of "
            "RunningMeanStd; the model was trained without --normalize_obs, which this loader "
            "does not support"
        )
    missing = [key for key in obs_keys if key not in obs_rms]
    if missing:
        raise DecoderCheckpointError(f"{path}: obs_rms has no statistics for {missing}")
    means, variances = {}, {}
    for key, size in zip(obs_keys, obs_sizes):
        means[key], variances[key] = _mean_var(obs_rms[key], key, size, path)
    return means, variances


def _mean_var(rms: Any, key: str, size: int, path: Path) -> tuple[torch.Tensor, torch.Tensor]:
    stats = rms if isinstance(rms, Mapping) else getattr(rms, "__dict__", {})
    if "mean" not in stats or "var" not in stats:
        raise DecoderCheckpointError(f"{path}: obs_rms[{key!r}] has no mean/var ({rms!r})")
    mean = np.asarray(stats["mean"], dtype=np.float64).reshape(-1)
    var = np.asarray(stats["var"], dtype=np.float64).reshape(-1)
    if mean.shape != (size,) or var.shape != (size,):
        raise DecoderCheckpointError(
            f"{path}: obs_rms[{key!r}] has mean {mean.shape} / var {var.shape}, expected ({size},)"
        )
    if not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all()):
        raise DecoderCheckpointError(f"{path}: obs_rms[{key!r}] has non-finite or negative values")
    return torch.tensor(mean, dtype=torch.float32), torch.tensor(var, dtype=torch.float32)


# --- decoder weights ------------------------------------------------------------------


def _decoder_layers(state_dict: Mapping, path: Path) -> list[_DecoderLayer]:
    """The decoder's Linear layers in order, each with the LayerNorm that follows it."""
    modules = _decoder_modules(state_dict, path)
    layers: list[_DecoderLayer] = []
    for index, params in modules:
        weight, bias = params["weight"], params["bias"]
        if weight.ndim == 2:
            if bias.shape != (weight.shape[0],):
                raise DecoderCheckpointError(
                    f"{path}: action_decoder.{index} weight {tuple(weight.shape)} and bias "
                    f"{tuple(bias.shape)} do not match"
                )
            if layers and layers[-1].weight.shape[0] != weight.shape[1]:
                raise DecoderCheckpointError(
                    f"{path}: action_decoder.{index} takes {weight.shape[1]} inputs but the "
                    f"previous layer gives {layers[-1].weight.shape[0]}"
                )
            layers.append(_DecoderLayer(index, weight, bias))
        elif weight.ndim == 1:
            layers[-1:] = [_with_norm(layers, index, weight, bias, path)]
        else:
            raise DecoderCheckpointError(
                f"{path}: action_decoder.{index}.weight has shape {tuple(weight.shape)}, "
                "neither a Linear nor a LayerNorm"
            )
    if layers[-1].norm_weight is not None:
        raise DecoderCheckpointError(f"{path}: the decoder ends in a LayerNorm, not a Linear")
    if len(layers) < 2:
        raise DecoderCheckpointError(f"{path}: the decoder has no hidden layer")
    return layers


def _decoder_modules(state_dict: Mapping, path: Path) -> list[tuple[int, dict[str, torch.Tensor]]]:
    """Group ``action_decoder.<i>.<param>`` tensors by module index, in index order."""
    modules: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in state_dict.items():
        if not (isinstance(key, str) and key.startswith(_DECODER_PREFIX)):
            continue
        index, _, param = key[len(_DECODER_PREFIX) :].partition(".")
        if not index.isdigit() or param not in ("weight", "bias") or not torch.is_tensor(value):
            raise DecoderCheckpointError(f"{path}: unexpected decoder entry {key!r}")
        modules.setdefault(int(index), {})[param] = value.detach().to(torch.float32).clone()
    if not modules:
        prefixes = sorted({str(k).split(".", 1)[0] for k in state_dict})
        raise DecoderCheckpointError(
            f"{path}: state_dict has no action_decoder.* weights (found: {', '.join(prefixes) or 'nothing'}); "
            "is this a MoCapAct multi-clip (NpmpPolicy) checkpoint?"
        )
    for index, params in modules.items():
        if set(params) != {"weight", "bias"}:
            raise DecoderCheckpointError(f"{path}: action_decoder.{index} lacks a weight or a bias")
    return sorted(modules.items())


def _with_norm(layers: list[_DecoderLayer], index: int, weight, bias, path: Path) -> _DecoderLayer:
    if not layers or layers[-1].norm_weight is not None:
        raise DecoderCheckpointError(f"{path}: action_decoder.{index} is a LayerNorm without a Linear before it")
    linear = layers[-1]
    if weight.shape != (linear.weight.shape[0],) or bias.shape != weight.shape:
        raise DecoderCheckpointError(
            f"{path}: LayerNorm action_decoder.{index} has size {tuple(weight.shape)}, "
            f"expected ({linear.weight.shape[0]},)"
        )
    return _DecoderLayer(linear.index, linear.weight, linear.bias, weight, bias)


def _layer_norm(layers: list[_DecoderLayer], hparams: Mapping, path: Path) -> bool:
    norms = {layer.norm_weight is not None for layer in layers[:-1]}
    if len(norms) != 1:
        raise DecoderCheckpointError(f"{path}: only some decoder hidden layers have a LayerNorm")
    layer_norm = norms.pop()
    if "layer_norm" in hparams and bool(hparams["layer_norm"]) != layer_norm:
        raise DecoderCheckpointError(
            f"{path}: hyper_parameters['layer_norm'] = {hparams['layer_norm']!r} but the decoder "
            f"weights {'have' if layer_norm else 'have no'} LayerNorm"
        )
    return layer_norm


def _check_hidden_hparams(hidden_sizes: tuple[int, ...], hparams: Mapping, path: Path) -> None:
    n_layers, layer_size = hparams.get("decoder_n_layers"), hparams.get("decoder_layer_size")
    if n_layers is not None and int(n_layers) != len(hidden_sizes):
        raise DecoderCheckpointError(
            f"{path}: hyper_parameters say {n_layers} decoder layers, the weights have {len(hidden_sizes)}"
        )
    if layer_size is not None and any(size != int(layer_size) for size in hidden_sizes):
        raise DecoderCheckpointError(
            f"{path}: hyper_parameters say decoder layers of {layer_size}, the weights have {list(hidden_sizes)}"
        )


def _check_io_sizes(layers: list[_DecoderLayer], proprio_size: int, embed_size: int, path: Path) -> None:
    inputs = int(layers[0].weight.shape[1])
    if inputs != proprio_size + embed_size:
        raise DecoderCheckpointError(
            f"{path}: the first decoder layer takes {inputs} inputs, expected {proprio_size} "
            f"proprioceptive values + embed_size {embed_size} = {proprio_size + embed_size}"
        )
    outputs = int(layers[-1].weight.shape[0])
    if outputs != ACTION_SIZE:
        raise DecoderCheckpointError(
            f"{path}: the decoder outputs {outputs} actions, expected {ACTION_SIZE} (CMU humanoid V2020 actuators)"
        )


def _renumbered_state_dict(layers: list[_DecoderLayer], layer_norm: bool) -> dict[str, torch.Tensor]:
    """Parameters keyed by their position in MocapActDecoder.mlp."""
    state: dict[str, torch.Tensor] = {}
    for i, layer in enumerate(layers):
        linear = mlp_module_index(i, layer_norm)
        state[f"{linear}.weight"], state[f"{linear}.bias"] = layer.weight, layer.bias
        if layer.norm_weight is not None:
            norm = mlp_module_index(i, layer_norm, norm=True)
            state[f"{norm}.weight"], state[f"{norm}.bias"] = layer.norm_weight, layer.norm_bias
    return state


def normalization_std(var: torch.Tensor) -> torch.Tensor:
    """The std MoCapAct divides by: sqrt(var + 1e-8)."""
    return torch.sqrt(var + NORMALIZATION_EPS)
