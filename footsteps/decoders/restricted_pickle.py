"""A restricted unpickler for MoCapAct's Lightning checkpoints.

A MoCapAct ``.ckpt`` is a ``torch.save`` zip whose pickle references classes from
``mocapact``, ``stable_baselines3``, ``gym`` and ``ml_collections`` (inside
``hyper_parameters``). We need none of those packages: only tensors, numpy arrays and
a few plain attributes. So this unpickler

* resolves a short allowlist of real, side-effect-free callables (torch tensor
  rebuilders, numpy array/dtype/scalar reconstruction, ``collections.OrderedDict``,
  ``_codecs.encode`` for latin-1 bytes as written by pickle protocol 2);
* maps every class of the packages above to an inert :class:`PickledStandIn` that
  merely records its pickled state (it never runs third-party code, so a class from
  those namespaces cannot do anything on load);
* refuses everything else with :class:`UnknownPickledClassError`, naming the class.

``torch.load(weights_only=True)`` is not used because its allowlist cannot express
"inert stand-in for a whole namespace", numpy-1 module names (``numpy.core.*``, what
the released files contain) need remapping under numpy 2, and numpy 2's per-dtype
classes (``numpy.dtypes.Float64DType``) trip its ``BUILD`` check.
"""

from __future__ import annotations

import builtins
import codecs
import collections
import importlib
import pickle
import types
from typing import Any

import torch

from footsteps.safe_files import python3_global

__all__ = [
    "PickledStandIn",
    "UnknownPickledClassError",
    "restricted_pickle_module",
    "stand_in_name",
]


class UnknownPickledClassError(pickle.UnpicklingError):
    """The pickle references a global that is neither allowlisted nor stood in for."""

    def __init__(self, module: str, name: str):
        self.module = module
        self.name = name
        super().__init__(f"unknown pickled class or function {module}.{name}")


class PickledStandIn:
    """Inert placeholder for a class of mocapact / stable_baselines3 / gym / ...

    Instances keep whatever the pickle hands them: constructor args in ``_args`` and
    the ``BUILD`` state as attributes (dict state) or in ``_state`` (other state).
    The class itself may also appear as a plain value (e.g. ``features_extractor_class``).
    """

    _pickled_from = "PickledStandIn"

    def __new__(cls, *args: Any, **kwargs: Any):
        instance = super().__new__(cls)
        instance.__dict__["_args"] = args
        return instance

    def __init__(self, *args: Any, **kwargs: Any):
        pass  # state arrives through __setstate__; args were kept by __new__

    def __setstate__(self, state: Any) -> None:
        # Mirrors pickle's default BUILD: dict state, or a (dict, slots dict) pair.
        if isinstance(state, tuple) and len(state) == 2 and all(s is None or isinstance(s, dict) for s in state):
            for part in state:
                if part:
                    self.__dict__.update(part)
        elif isinstance(state, dict):
            self.__dict__.update(state)
        else:
            self.__dict__["_state"] = state

    def __repr__(self) -> str:
        return f"<stand-in for {self._pickled_from}>"


class PickledDictStandIn(dict):
    """Stand-in for dict subclasses (Lightning's ``AttributeDict``): items go in the dict."""

    _pickled_from = "PickledDictStandIn"

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, dict):
            self.__dict__.update(state)


def stand_in_name(obj: Any) -> str | None:
    """'module.Class' a stand-in class (or instance) was pickled as, else None."""
    return getattr(obj, "_pickled_from", None) if _is_stand_in(obj) else None


def _is_stand_in(obj: Any) -> bool:
    kinds = (PickledStandIn, PickledDictStandIn)
    return isinstance(obj, kinds) or (isinstance(obj, type) and issubclass(obj, kinds))


# Namespaces whose classes the real hyper_parameters pickle references; each class
# becomes an inert stand-in. torch.nn activations / torch.optim classes show up as
# class references (activation_fn, optimizer_class), never as needed behaviour.
_STAND_IN_NAMESPACES = (
    "mocapact",
    "stable_baselines3",
    "sb3_contrib",
    "gym.spaces",
    "gymnasium.spaces",
    "ml_collections",
    "torch.optim",
    "torch.nn.modules.activation",
)

# Dict subclasses must stay dicts so SETITEMS works on them.
_DICT_STAND_INS = {
    ("pytorch_lightning.utilities.parsing", "AttributeDict"),
    ("lightning.pytorch.utilities.parsing", "AttributeDict"),
    ("lightning_fabric.utilities.data", "AttributeDict"),
}

# numpy's RandomState/Generator (a gym space's ``_np_random``) are not needed.
_INERT_FACTORIES = {
    ("numpy.random._pickle", "__randomstate_ctor"),
    ("numpy.random._pickle", "__generator_ctor"),
    ("numpy.random._pickle", "__bit_generator_ctor"),
}


def _numpy_core(submodule: str, name: str) -> Any:
    # numpy 1.x pickles say numpy.core.*, numpy 2 moved it to numpy._core.*
    for package in ("numpy._core", "numpy.core"):
        try:
            return getattr(importlib.import_module(f"{package}.{submodule}"), name)
        except (ImportError, AttributeError):
            continue
    raise UnknownPickledClassError(f"numpy.core.{submodule}", name)


def _latin1_encode(text: str, encoding: str = "latin1") -> bytes:
    # Protocol-2 pickles store bytes as _codecs.encode(str, 'latin1'); allow only that.
    if codecs.lookup(encoding).name != "iso8859-1":
        raise UnknownPickledClassError("_codecs", f"encode(..., {encoding!r})")
    return codecs.encode(text, "latin1")


def _inert_object(*args: Any) -> PickledStandIn:
    return PickledStandIn()


def _torch_allowlist() -> dict[tuple[str, str], Any]:
    allowed: dict[tuple[str, str], Any] = {
        ("torch._utils", name): getattr(torch._utils, name)
        for name in (
            "_rebuild_tensor",
            "_rebuild_tensor_v2",
            "_rebuild_tensor_v3",
            "_rebuild_parameter",
            "_rebuild_parameter_with_state",
        )
        if hasattr(torch._utils, name)
    }
    allowed[("torch.nn.parameter", "Parameter")] = torch.nn.Parameter
    allowed[("torch", "Size")] = torch.Size
    allowed[("torch", "device")] = torch.device
    for name, value in vars(torch).items():  # dtypes, referenced by _rebuild_tensor_v3
        if isinstance(value, torch.dtype):
            allowed[("torch", name)] = value
    return allowed


def _numpy_allowlist() -> dict[tuple[str, str], Any]:
    import numpy as np

    allowed: dict[tuple[str, str], Any] = {
        ("numpy", "ndarray"): np.ndarray,
        ("numpy", "dtype"): np.dtype,
    }
    for package in ("numpy.core", "numpy._core"):
        allowed[(f"{package}.multiarray", "_reconstruct")] = _numpy_core("multiarray", "_reconstruct")
        allowed[(f"{package}.multiarray", "scalar")] = _numpy_core("multiarray", "scalar")
        allowed[(f"{package}.numeric", "_frombuffer")] = _numpy_core("numeric", "_frombuffer")
    return allowed


_ALLOWED: dict[tuple[str, str], Any] | None = None


def _allowed_globals() -> dict[tuple[str, str], Any]:
    global _ALLOWED
    if _ALLOWED is None:
        allowed = {**_torch_allowlist(), **_numpy_allowlist()}
        allowed[("collections", "OrderedDict")] = collections.OrderedDict
        allowed[("_codecs", "encode")] = _latin1_encode
        allowed[("codecs", "encode")] = _latin1_encode
        for builtin in ("set", "frozenset", "slice", "complex", "range"):
            allowed[("builtins", builtin)] = getattr(builtins, builtin)
        _ALLOWED = allowed
    return _ALLOWED


_STAND_IN_CLASSES: dict[tuple[str, str], type] = {}


def _stand_in_class(module: str, name: str) -> type:
    """One stand-in subclass per pickled class, so repr and identity stay meaningful."""
    key = (module, name)
    if key not in _STAND_IN_CLASSES:
        base = PickledDictStandIn if key in _DICT_STAND_INS else PickledStandIn
        cls = type(name.rsplit(".", 1)[-1], (base,), {"_pickled_from": f"{module}.{name}"})
        cls.__module__ = f"footsteps.decoders.stand_in.{module}"
        _STAND_IN_CLASSES[key] = cls
    return _STAND_IN_CLASSES[key]


def _in_stand_in_namespace(module: str) -> bool:
    return any(module == ns or module.startswith(ns + ".") for ns in _STAND_IN_NAMESPACES)


def find_allowed_global(module: str, name: str) -> Any:
    """Resolve a pickled global: allowlisted object, inert stand-in, or an error."""
    module, name = python3_global(module, name)  # protocol 2: __builtin__.set, copy_reg.*
    allowed = _allowed_globals()
    if (module, name) in allowed:
        return allowed[(module, name)]
    if (module, name) in _INERT_FACTORIES:
        return _inert_object
    if (module, name) in _DICT_STAND_INS or _in_stand_in_namespace(module):
        return _stand_in_class(module, name)
    raise UnknownPickledClassError(module, name)


class RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        return find_allowed_global(module, name)


def _restricted_load(file, **kwargs: Any) -> Any:
    return RestrictedUnpickler(file, **kwargs).load()


def _restricted_loads(data: bytes, **kwargs: Any) -> Any:
    import io

    return RestrictedUnpickler(io.BytesIO(data), **kwargs).load()


# What torch.load(pickle_module=...) needs: Unpickler (zip format) and load (legacy).
restricted_pickle_module = types.ModuleType("footsteps_restricted_pickle")
restricted_pickle_module.Unpickler = RestrictedUnpickler
restricted_pickle_module.load = _restricted_load
restricted_pickle_module.loads = _restricted_loads
restricted_pickle_module.UnpicklingError = pickle.UnpicklingError
