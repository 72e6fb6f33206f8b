"""The barrier kinds, by the `type` their configs carry: a new kind is one file whose model class
is decorated with `register_barrier("name", config=ItsConfig)`, and is then built by name from any
record or checkpoint that names it.

A config dict without a `type` (every record published before kinds had names) is the paper's
barrier, `DEFAULT_TYPE`. The kinds shipped with the package register when first named (their
modules load torch, so they are imported then, not with the package).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import MISSING, fields
from typing import Any

DEFAULT_TYPE = "dcbf-lstm"
"""The kind of a config that names none: the paper's LSTM barrier (`modeling_dcbf`)."""

_SHIPPED = {
    DEFAULT_TYPE: ("dcbf_zoo.barriers.configuration_dcbf:BarrierConfig", "dcbf_zoo.barriers.modeling_dcbf"),
    "dcbf-onnx": ("dcbf_zoo.barriers.modeling_onnx:OnnxBarrierConfig", "dcbf_zoo.barriers.modeling_onnx"),
}
"""Each kind shipped with the package: its config class (light) and the module that registers its
model (torch), imported the first time a config or a model of it is asked for."""

_KINDS: dict[str, tuple[type, type]] = {}
"""type -> (model class, config class)."""


def _default_type(config: type) -> Any:
    """The default of a config class's `type` field (MISSING when it has none)."""
    found = [f for f in fields(config) if f.name == "type"]
    return found[0].default if found else MISSING


def register_barrier(name: str, config: type) -> Callable[[type], type]:
    """Class decorator: the model class is the kind `name`, built from `config` (a dataclass whose
    `type` field defaults to `name` and that has `from_dict`, `to_dict`, `history`, `uses_geometry`)."""
    if _default_type(config) != name:
        raise ValueError(f"{config.__name__}.type defaults to {_default_type(config)!r}; expected {name!r}, the kind it registers")

    def register(model: type) -> type:
        known = _KINDS.get(name)
        if known is not None and known[0].__qualname__ != model.__qualname__:
            raise ValueError(f"barrier type {name!r} is already {known[0].__module__}.{known[0].__qualname__}")
        _KINDS[name] = (model, config)
        return model

    return register


def barrier_types() -> list[str]:
    """Every kind that can be named: registered, or shipped and registered when first named."""
    return sorted(set(_KINDS) | set(_SHIPPED))


def _unknown(name: str) -> ValueError:
    return ValueError(f"unknown barrier type {name!r}; expected one of {barrier_types()}")


def barrier_kind(name: str) -> tuple[type, type]:
    """(model class, config class) of the kind `name`; ValueError naming the known kinds."""
    if name not in _KINDS and name in _SHIPPED:
        importlib.import_module(_SHIPPED[name][1])  # registers it
    if name not in _KINDS:
        raise _unknown(name)
    return _KINDS[name]


def config_class(name: str) -> type:
    """The config class of the kind `name`, without loading its model (nor torch) for a shipped kind."""
    if name in _KINDS:
        return _KINDS[name][1]
    if name in _SHIPPED:
        module, qualname = _SHIPPED[name][0].split(":")
        return getattr(importlib.import_module(module), qualname)
    raise _unknown(name)


def barrier_config(values: Mapping[str, Any]):
    """The config a dict describes (a record's or a checkpoint's), of the kind its `type` names
    (`DEFAULT_TYPE` when it names none)."""
    if not isinstance(values, Mapping):
        raise ValueError(f"barrier config is a {type(values).__name__}; expected a mapping")
    name = values.get("type", DEFAULT_TYPE)
    if not isinstance(name, str):
        raise ValueError(f"barrier config type {name!r}: expected the name of a barrier kind, one of {barrier_types()}")
    return config_class(name).from_dict(dict(values))


def build_barrier(config):
    """A new barrier of the kind its config names, from a config or its dict."""
    if isinstance(config, Mapping):
        config = barrier_config(config)
    return barrier_kind(config.type)[0](config)
