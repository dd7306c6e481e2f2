"""The one MLP builder the task encoders share, and the rlkit initialisation the baselines' code uses.

Kept minimal on purpose: `benchmark.data.sac` has its own batched networks. Everything here is a plain
``nn.Sequential`` so that ``state_dict`` keys stay readable (``0.weight``, ``2.bias``, ...).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}
"""Hidden-layer activations a config may name."""


def mlp(in_dim: int, hidden_sizes: Sequence[int], out_dim: int, activation: str = "relu",
        output_activation: str | None = None) -> nn.Sequential:
    """Linear -> activation -> ... -> Linear [-> output_activation], with PyTorch's default initialisation."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"unknown activation {activation!r}; allowed: {sorted(ACTIVATIONS)}")
    layers: list[nn.Module] = []
    width = in_dim
    for hidden in hidden_sizes:
        layers += [nn.Linear(width, hidden), ACTIVATIONS[activation]()]
        width = hidden
    layers.append(nn.Linear(width, out_dim))
    if output_activation is not None:
        layers.append(ACTIVATIONS[output_activation]())
    return nn.Sequential(*layers)


def rlkit_init_(network: nn.Sequential, hidden_bias: float = 0.1, last_layer_bound: float = 3e-3) -> nn.Sequential:
    """Initialise ``network`` in place as rlkit's ``FlattenMlp`` does (FOCAL, CSRO, PEARL/oyster, CORRO).

    Hidden layers: weights U(-1/sqrt(fan_in), 1/sqrt(fan_in)) (rlkit ``fanin_init``; its fan_in is the
    weight's ``size(0)``, which for ``nn.Linear`` is the *output* width: we copy that quirk so the
    initial scale matches the published code), biases ``hidden_bias``. Last layer: weights and biases
    U(-last_layer_bound, last_layer_bound), so initial outputs are close to zero.
    """
    linears = [m for m in network if isinstance(m, nn.Linear)]
    with torch.no_grad():
        for layer in linears[:-1]:
            bound = 1.0 / math.sqrt(layer.weight.size(0))
            layer.weight.uniform_(-bound, bound)
            layer.bias.fill_(hidden_bias)
        linears[-1].weight.uniform_(-last_layer_bound, last_layer_bound)
        linears[-1].bias.uniform_(-last_layer_bound, last_layer_bound)
    return network
