"""Adam, written out: the optimizer of every network in the suite.

Kingma & Ba, "Adam: A Method for Stochastic Optimization" (2015), exactly the update of ``torch.optim.Adam``
with its defaults (no weight decay, no AMSGrad):

    m ← β1 m + (1 − β1) g,   v ← β2 v + (1 − β2) g²,
    θ ← θ − lr / (1 − β1^t) · m / (sqrt(v) / sqrt(1 − β2^t) + ε).

Why not ``torch.optim.Adam``: its methods are wrapped to switch TorchDynamo off, and the first call imports
``torch._dynamo``, which costs about 1.5 s per process on this machine. The pipeline starts one process per
grid cell and per collection worker, so that import alone was a tenth of the smoke profile's run time. This
class is a plain object with the same update, ``zero_grad``, ``step``, ``state_dict`` and
``load_state_dict``; `tests/test_optim.py` checks it against ``torch.optim.Adam``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import torch
from torch import Tensor


class Adam:
    """Adam over ``params``: an iterable of tensors, or of ``{"params": [...], "lr": float}`` groups."""

    def __init__(self, params: Iterable[Tensor] | Iterable[Mapping[str, Any]], lr: float = 1e-3,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        params = list(params)
        groups = params if params and isinstance(params[0], Mapping) else [{"params": params}]
        self.param_groups = [{"params": list(g["params"]), "lr": float(g.get("lr", lr))} for g in groups]
        self.betas, self.eps = betas, eps
        self.state: list[list[dict[str, Any]]] = [
            [{"step": 0, "exp_avg": torch.zeros_like(p), "exp_avg_sq": torch.zeros_like(p)} for p in g["params"]]
            for g in self.param_groups]

    def zero_grad(self, set_to_none: bool = True) -> None:
        for group in self.param_groups:
            for parameter in group["params"]:
                if set_to_none:
                    parameter.grad = None
                elif parameter.grad is not None:
                    parameter.grad.zero_()

    @torch.no_grad()
    def step(self) -> None:
        """One update of every parameter that has a gradient (others, and their moments, are left alone)."""
        beta1, beta2 = self.betas
        for group, states in zip(self.param_groups, self.state, strict=True):
            for parameter, state in zip(group["params"], states, strict=True):
                if parameter.grad is None:
                    continue
                state["step"] += 1
                grad, exp_avg, exp_avg_sq = parameter.grad, state["exp_avg"], state["exp_avg_sq"]
                exp_avg.lerp_(grad, 1.0 - beta1)
                exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1.0 - beta2)
                bias_correction1 = 1.0 - beta1 ** state["step"]
                bias_correction2_sqrt = math.sqrt(1.0 - beta2 ** state["step"])
                denominator = (exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(self.eps)
                parameter.addcdiv_(exp_avg, denominator, value=-group["lr"] / bias_correction1)

    def state_dict(self) -> dict[str, Any]:
        """Learning rates and moments (copies, so a snapshot never follows later steps)."""
        return {"lr": [g["lr"] for g in self.param_groups], "betas": self.betas, "eps": self.eps,
                "state": [[{"step": s["step"], "exp_avg": s["exp_avg"].clone(), "exp_avg_sq": s["exp_avg_sq"].clone()}
                           for s in states] for states in self.state]}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if [len(s) for s in state["state"]] != [len(g["params"]) for g in self.param_groups]:
            raise ValueError("the optimizer state is for a different set of parameters")
        for group, lr in zip(self.param_groups, state["lr"], strict=True):
            group["lr"] = lr
        self.betas, self.eps = tuple(state["betas"]), state["eps"]
        for own, saved in zip(self.state, state["state"], strict=True):
            for target, source in zip(own, saved, strict=True):
                target["step"] = int(source["step"])
                target["exp_avg"].copy_(source["exp_avg"])
                target["exp_avg_sq"].copy_(source["exp_avg_sq"])
