"""The random draws of meta-training: every method and BRAC draw torch noise through this module.

Why not call ``torch.randn`` directly: `benchmark.learning.stacked_seeds` trains S seeds in one process by running
the losses of one seed under ``torch.func.vmap`` over stacked weights. Inside vmap, torch's own random
functions either draw one value for all seeds (``randomness="same"``) or draw from one shared stream
(``"different"``), and neither is what S separate runs draw. A `NoiseSource` holds one ``torch.Generator``
per seed; inside vmap it draws each seed's noise from that seed's generator, in the order a single run
would, and hands every seed its own slice. With one generator and no vmap it is a plain draw.

Outside training (the figures, a test calling ``encode(..., sample=True)``) no source is active and the
functions below draw from torch's global generator.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence

import torch
from torch import Tensor


class NoiseSource:
    """One generator per seed; ``seed_index`` (a batched 0-d index inside vmap) picks each seed's draw."""

    def __init__(self, generators: Sequence[torch.Generator]) -> None:
        if not generators:
            raise ValueError("a NoiseSource needs at least one generator")
        self.generators = list(generators)
        self.seed_index: Tensor | None = None

    def draw(self, sample: Callable[[torch.Generator], Tensor]) -> Tensor:
        """``sample(generator)`` per seed; inside vmap each seed sees its own draw."""
        if self.seed_index is None:
            if len(self.generators) != 1:
                raise RuntimeError("a NoiseSource of several seeds draws only inside vmap (bind a seed index)")
            return sample(self.generators[0])
        return torch.stack([sample(g) for g in self.generators])[self.seed_index]

    def state(self) -> list[Tensor]:
        return [g.get_state() for g in self.generators]

    def load_state(self, states: Sequence[Tensor]) -> None:
        for generator, state in zip(self.generators, states, strict=True):
            # A generator's state is a CPU byte tensor, even a GPU generator's; a checkpoint loaded with
            # map_location="cuda" has moved it.
            generator.set_state(state.cpu())


_active: NoiseSource | None = None


@contextlib.contextmanager
def drawing_from(source: NoiseSource, seed_index: Tensor | None = None) -> Iterator[None]:
    """Route the draws below to ``source`` (and, inside vmap, bind the batched seed index)."""
    global _active
    previous, previous_index = _active, source.seed_index
    _active, source.seed_index = source, seed_index
    try:
        yield
    finally:
        _active, source.seed_index = previous, previous_index


def _draw(sample: Callable[[torch.Generator | None], Tensor]) -> Tensor:
    return sample(None) if _active is None else _active.draw(sample)


def randn(shape: Sequence[int], like: Tensor) -> Tensor:
    """Standard normal noise of ``shape`` with ``like``'s dtype and device."""
    shape = tuple(shape)
    return _draw(lambda g: torch.randn(shape, generator=g, dtype=like.dtype, device=like.device))


def randn_like(like: Tensor) -> Tensor:
    return randn(like.shape, like)


def randperm(n: int, device: torch.device) -> Tensor:
    """A uniformly random permutation of ``range(n)``."""
    return _draw(lambda g: torch.randperm(n, generator=g, device=device))


def randint(low: int, high: int, shape: Sequence[int], device: torch.device) -> Tensor:
    """Integers uniform in ``[low, high)``."""
    shape = tuple(shape)
    return _draw(lambda g: torch.randint(low, high, shape, generator=g, device=device))
