"""Which torch device a config names, checked before any work starts."""

from __future__ import annotations

from typing import Any

from benchmark.common.errors import ConfigError

DEVICE_PATTERN = r"cpu|cuda(:[0-9]+)?"
"""The devices a profile may name (``collect.device``, ``metatrain.device``)."""


def resolve_device(name: str, field_name: str) -> Any:
    """The ``torch.device`` a config names; a GPU that this machine lacks is a `ConfigError` naming the field,
    raised before any work starts rather than deep inside the first tensor operation."""
    import torch  # here, so that reading a params file does not need torch

    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(field_name, "names a GPU, but torch finds no CUDA device on this machine", got=name,
                          allowed=["cpu"])
    return device
