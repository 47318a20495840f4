"""Write small checkpoints in the exact format of MoCapAct's released ``model.ckpt``.

For tests (here and elsewhere in footsteps) that need a decoder without the 107 MB
download. The pickle references the same classes as a real file: stand-ins for
stable_baselines3's ``RunningMeanStd``, gym's ``Box``/``Dict``, ml_collections'
``ConfigDict`` and mocapact's ``CmuHumanoidFeaturesExtractor`` are registered under the
real module paths only while pickling, and numpy globals are written with numpy 1.x
names (``numpy.core.multiarray``), as in the released files. Weights are small random
tensors; only the first decoder layer (205 + embed inputs) and the output (56) have the
real sizes.
"""

from __future__ import annotations

import contextlib
import sys
import types
import zipfile
from collections import OrderedDict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .checkpoint import ACTION_SIZE, DECODER_OBSERVABLES

__all__ = ["fake_mocapact_modules", "make_checkpoint_dict", "save_checkpoint", "write_mocapact_checkpoint"]

# A few non-decoder observables, as in the dataset's full observation space.
_OTHER_OBSERVABLES = (("walker/body_height", 1), ("walker/reference_rel_bodies_pos_local", 9))
_FAKE_PACKAGES = ("mocapact", "stable_baselines3", "gym", "ml_collections")


class RunningMeanStd:  # stable_baselines3.common.running_mean_std
    def __init__(self, epsilon: float = 1e-4, shape: tuple[int, ...] = ()):
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = epsilon


class Space:  # gym.spaces.space (0.21)
    def __init__(self, shape=None, dtype=None):
        self._shape = None if shape is None else tuple(shape)
        self.dtype = None if dtype is None else np.dtype(dtype)
        self._np_random = None


class Box(Space):  # gym.spaces.box
    def __init__(self, low, high, shape, dtype=np.float32):
        super().__init__(shape, dtype)
        self.low = np.full(shape, low, dtype=self.dtype)
        self.high = np.full(shape, high, dtype=self.dtype)
        self.bounded_below = -np.inf < self.low
        self.bounded_above = np.inf > self.high


class Dict(Space):  # gym.spaces.dict
    def __init__(self, spaces: dict):
        super().__init__(None, None)
        self.spaces = OrderedDict(sorted(spaces.items()))


class ConfigDict:  # ml_collections.config_dict.config_dict
    def __init__(self, fields: dict):
        self._fields = dict(fields)
        self._locked = False
        self._type_safe = True
        self._convert_dict = True


class CmuHumanoidFeaturesExtractor:  # mocapact.sb3.features_extractor
    pass


_FAKE_CLASSES = {
    "stable_baselines3.common.running_mean_std": [RunningMeanStd],
    "gym.spaces.space": [Space],
    "gym.spaces.box": [Box],
    "gym.spaces.dict": [Dict],
    "ml_collections.config_dict.config_dict": [ConfigDict],
    "mocapact.sb3.features_extractor": [CmuHumanoidFeaturesExtractor],
}


@contextlib.contextmanager
def fake_mocapact_modules() -> Iterator[types.SimpleNamespace]:
    """Register the stand-in classes under their real module paths, then remove them."""
    names = _module_names()
    present = [name for name in names if sys.modules.get(name) is not None]
    if present:
        raise RuntimeError(f"refusing to shadow already imported modules {present}")
    blocked = {name: sys.modules[name] for name in names if name in sys.modules}  # None: import blocked
    saved_modules = {}
    try:
        for name in names:
            sys.modules[name] = types.ModuleType(name)
        for module_name, classes in _FAKE_CLASSES.items():
            for cls in classes:
                saved_modules[cls] = cls.__module__
                cls.__module__ = module_name
                setattr(sys.modules[module_name], cls.__name__, cls)
        yield types.SimpleNamespace(**{cls.__name__: cls for c in _FAKE_CLASSES.values() for cls in c})
    finally:
        for cls, module in saved_modules.items():
            cls.__module__ = module
        for name in names:
            sys.modules.pop(name, None)
        sys.modules.update(blocked)


def _module_names() -> list[str]:
    names = set()
    for module_name in _FAKE_CLASSES:
        parts = module_name.split(".")
        names.update(".".join(parts[: i + 1]) for i in range(len(parts)))
    return sorted(names)


def make_checkpoint_dict(
    fakes: types.SimpleNamespace,
    embed_size: int = 4,
    hidden_sizes: tuple[int, ...] = (16, 16, 16),
    layer_norm: bool = True,
    activation_fn: Any = "torch.nn.ELU",
    seed: int = 0,
) -> dict:
    """A Lightning checkpoint dict shaped like NpmpPolicy's (call inside fake_mocapact_modules)."""
    obs_rms = _observation_statistics(fakes, np.random.default_rng(seed))
    hyper_parameters = _hyper_parameters(fakes, obs_rms, embed_size, hidden_sizes, layer_norm, activation_fn)
    state_dict = _policy_weights(embed_size, hidden_sizes, layer_norm, torch.Generator().manual_seed(seed))
    return _lightning_checkpoint(state_dict, hyper_parameters)


def _observation_statistics(fakes, rng: np.random.Generator) -> dict:
    """The features extractor's RunningMeanStd per observable (decoder's and the others)."""
    return {key: _running_mean_std(fakes, size, rng) for key, size in DECODER_OBSERVABLES + _OTHER_OBSERVABLES}


def _hyper_parameters(fakes, obs_rms: dict, embed_size, hidden_sizes, layer_norm, activation_fn) -> dict:
    """NpmpPolicy's saved hyper-parameters: its spaces, observables, sizes and training settings."""
    observables = DECODER_OBSERVABLES + _OTHER_OBSERVABLES
    # One ConfigDict, referenced twice, as the released pickle has it.
    observable_keys = fakes.ConfigDict(
        {
            "ref_encoder": tuple(k for k, _ in DECODER_OBSERVABLES) + tuple(k for k, _ in _OTHER_OBSERVABLES),
            "decoder": tuple(k for k, _ in DECODER_OBSERVABLES),
        }
    )
    return {
        "observation_space": fakes.Dict({key: fakes.Box(-np.inf, np.inf, (size,)) for key, size in observables}),
        "action_space": fakes.Box(-1.0, 1.0, (ACTION_SIZE,)),
        "observables": observable_keys,
        "ref_steps": (1, 2, 3, 4, 5),
        "learning_rate": 0.0005,
        "embed_size": embed_size,
        "ref_encoder_n_layers": 2,
        "ref_encoder_layer_size": 8,
        "decoder_n_layers": len(hidden_sizes),
        "decoder_layer_size": hidden_sizes[0],
        "recurrent_encoder": True,
        "layer_norm": layer_norm,
        "embedding_kl_weight": 0.1,
        "embedding_correlation": 0.0,
        "seq_steps": 30,
        "activation_fn": activation_fn,
        "squash_output": False,
        "std_dev": 0.1,
        "features_extractor_class": fakes.CmuHumanoidFeaturesExtractor,
        "features_extractor_kwargs": {"observable_keys": observable_keys, "obs_rms": obs_rms},
        "optimizer_class": torch.optim.Adam,
        "optimizer_kwargs": {},
        "optimizer_scheduler_class": None,
        "optimizer_scheduler_kwargs": None,
    }


def _lightning_checkpoint(state_dict: OrderedDict, hyper_parameters: dict) -> dict:
    """The weights and hyper-parameters in PyTorch Lightning 1.6's checkpoint, with its training records."""
    return {
        "epoch": 3,
        "global_step": 1000,
        "pytorch-lightning_version": "1.6.4",
        "state_dict": state_dict,
        "loops": {"fit_loop": {"state_dict": {}, "epoch_loop.state_dict": {"_batches_that_stepped": 1000}}},
        "callbacks": {
            "ModelCheckpoint{'monitor': None, 'mode': 'min'}": {
                "best_model_score": None,
                "kth_value": torch.tensor(float("inf")),
                "dirpath": "multi_clip/all/model",
                "last_model_path": "multi_clip/all/model/last.ckpt",
            },
            "Timer": {"time_elapsed": {"train": 3600.0}},
        },
        "optimizer_states": [
            {
                "state": {0: {"step": torch.tensor(1000.0), "exp_avg": torch.zeros(3)}},
                "param_groups": [{"lr": 0.0005, "betas": (0.9, 0.999), "params": [0]}],
            }
        ],
        "lr_schedulers": [],
        "hparams_name": "kwargs",
        "hyper_parameters": hyper_parameters,
    }


def _running_mean_std(fakes, size: int, rng: np.random.Generator):
    rms = fakes.RunningMeanStd(shape=(size,))
    rms.mean = rng.normal(size=size).astype(np.float32)
    rms.var = rng.uniform(0.05, 3.0, size=size).astype(np.float32)
    rms.count = np.float64(1.5e6)
    return rms


def _policy_weights(embed_size, hidden_sizes, layer_norm, generator: torch.Generator) -> OrderedDict:
    """The state dict: the reference encoder's weights, then the action decoder's."""
    state_dict = OrderedDict()
    state_dict.update(_encoder_weights(embed_size, generator))
    proprio = sum(size for _, size in DECODER_OBSERVABLES)
    state_dict.update(
        _mlp_weights("action_decoder", proprio + embed_size, hidden_sizes, ACTION_SIZE, layer_norm, generator)
    )
    return state_dict


def _encoder_weights(embed_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
    # Present in real files, ignored by the loader.
    return _mlp_weights("reference_encoder.encoder", 8 + embed_size, (8, 8), 2 * embed_size, True, generator)


def _mlp_weights(prefix, in_size, hidden_sizes, out_size, layer_norm, generator) -> dict[str, torch.Tensor]:
    # create_mlp layout: Linear, [LayerNorm], activation per hidden layer; final Linear.
    weights, index = {}, 0
    for layer, size in enumerate((*hidden_sizes, out_size)):
        weights[f"{prefix}.{index}.weight"] = torch.randn(size, in_size, generator=generator) / in_size**0.5
        weights[f"{prefix}.{index}.bias"] = 0.1 * torch.randn(size, generator=generator)
        if layer_norm and layer < len(hidden_sizes):
            weights[f"{prefix}.{index + 1}.weight"] = 1 + 0.1 * torch.randn(size, generator=generator)
            weights[f"{prefix}.{index + 1}.bias"] = 0.1 * torch.randn(size, generator=generator)
        index += 3 if layer_norm else 2
        in_size = size
    return weights


def save_checkpoint(checkpoint: dict, path: str | Path, numpy1_names: bool = True) -> Path:
    """torch.save, then (optionally) rename numpy globals to their numpy 1.x modules."""
    path = Path(path)
    torch.save(checkpoint, path)
    if numpy1_names:
        _rewrite_pickle(path, lambda data: data.replace(b"cnumpy._core.", b"cnumpy.core."))
    return path


def _rewrite_pickle(path: Path, edit: Callable[[bytes], bytes]) -> None:
    with zipfile.ZipFile(path) as archive:
        records = [(name, archive.read(name)) for name in archive.namelist()]
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as archive:
        for name, data in records:
            archive.writestr(name, edit(data) if name.endswith("/data.pkl") else data)


def write_mocapact_checkpoint(
    path: str | Path,
    edit: Callable[[dict], None] | None = None,
    numpy1_names: bool = True,
    **kwargs: Any,
) -> tuple[Path, dict]:
    """Build, optionally ``edit`` (in place), and save a fake MoCapAct checkpoint."""
    with fake_mocapact_modules() as fakes:
        checkpoint = make_checkpoint_dict(fakes, **kwargs)
        if edit is not None:
            edit(checkpoint)
        save_checkpoint(checkpoint, path, numpy1_names=numpy1_names)
    return Path(path), checkpoint
