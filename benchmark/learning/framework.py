"""What a method is made of, read off its implementation: the input of Fig. 4 (the framework diagram).

The figure is drawn from the code rather than from the paper, so that it shows what this suite trains. The
description is plain data (lists, numbers, names) because the drawing lives in `benchmark.analysis`, which
imports no torch.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch

from benchmark.learning.config import MetaTrainConfig
from benchmark.learning.registry import build_encoder
from benchmark.learning.training import phase_schedule


def describe_method(method: str = "catal", config: Any = None, obs_dim: int = 17, action_dim: int = 6
                    ) -> dict[str, Any]:
    """Fig. 4's input: build ``method``'s encoder (its registered defaults unless ``config``) and read the
    diagram off it. Sizes only change layer widths, not what is drawn (defaults: HalfCheetah's).

    The keys are the fields of `benchmark.analysis.figures.fig4.FrameworkSpec`; ``evaluation`` names the
    meta-testing step (`benchmark.pipeline.runs.evaluate_run`).
    """
    state = torch.random.get_rng_state()
    try:
        encoder = build_encoder(method, obs_dim, action_dim, config)
    finally:
        torch.random.set_rng_state(state)  # building must not move anyone's random stream
    phases = tuple(span.name for span in phase_schedule(encoder, MetaTrainConfig()))
    objectives = [{"name": o.name, "phase": o.phase.value, "terms": [(k, float(w)) for k, w in o.weights.items()]}
                  for o in encoder.objectives()]
    probe = torch.arange(encoder.latent_dim, dtype=torch.float32)[None, :]
    policy_dims = tuple(int(d) for d in encoder.policy_input(probe)[0].to(torch.int64).tolist())
    split = getattr(encoder, "split", None)
    latent_split: tuple[tuple[str, int], ...] = ()
    if split is not None and dataclasses.is_dataclass(split):
        latent_split = tuple((f.name.removesuffix("_dim"), int(getattr(split, f.name)))
                             for f in dataclasses.fields(split) if f.name.endswith("_dim"))
    switches: tuple[tuple[str, bool], ...] = ()
    if dataclasses.is_dataclass(encoder.config):
        switches = tuple((f.name, bool(getattr(encoder.config, f.name))) for f in dataclasses.fields(encoder.config)
                         if isinstance(getattr(encoder.config, f.name), bool))
    return dict(method=method, phases=phases,
                modules=[(name, type(module).__name__) for name, module in encoder.named_children()],
                objectives=objectives, latent_dim=int(encoder.latent_dim), policy_dims=policy_dims,
                latent_split=latent_split, switches=switches, evaluation="evaluate_run")
