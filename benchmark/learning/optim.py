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
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8, foreach: bool = True) -> None:
        params = list(params)
        groups = params if params and isinstance(params[0], Mapping) else [{"params": params}]
        self.param_groups = [{"params": list(g["params"]), "lr": float(g.get("lr", lr))} for g in groups]
        self.betas, self.eps = betas, eps
        self.foreach = foreach
        """False: one tensor at a time (the reference the foreach path is tested and timed against)."""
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
        """One update of every parameter that has a gradient (others, and their moments, are left alone).

        The parameters that share a step count are updated together by ``torch._foreach_*`` operations: one
        call per operation and group instead of one per tensor, the same element-wise arithmetic (so the same
        bits), with a fraction of the dispatch cost that dominates the suite's small networks."""
        beta1, beta2 = self.betas
        for group, states in zip(self.param_groups, self.state, strict=True):
            by_step: dict[int, list[tuple[Tensor, dict[str, Any]]]] = {}
            for parameter, state in zip(group["params"], states, strict=True):
                if parameter.grad is not None:
                    state["step"] += 1
                    by_step.setdefault(state["step"], []).append((parameter, state))
            for step, members in by_step.items():
                if not self.foreach:
                    self._step_each(members, step, group["lr"])
                    continue
                parameters = [p for p, _ in members]
                grads = [p.grad for p in parameters]
                exp_avgs = [s["exp_avg"] for _, s in members]
                exp_avg_sqs = [s["exp_avg_sq"] for _, s in members]
                torch._foreach_lerp_(exp_avgs, grads, 1.0 - beta1)
                torch._foreach_mul_(exp_avg_sqs, beta2)
                torch._foreach_addcmul_(exp_avg_sqs, grads, grads, value=1.0 - beta2)
                bias_correction1 = 1.0 - beta1 ** step
                bias_correction2_sqrt = math.sqrt(1.0 - beta2 ** step)
                denominators = torch._foreach_sqrt(exp_avg_sqs)
                torch._foreach_div_(denominators, bias_correction2_sqrt)
                torch._foreach_add_(denominators, self.eps)
                torch._foreach_addcdiv_(parameters, exp_avgs, denominators, value=-group["lr"] / bias_correction1)

    def _step_each(self, members: list[tuple[Tensor, dict[str, Any]]], step: int, lr: float) -> None:
        """The same update as `step`'s, tensor by tensor."""
        beta1, beta2 = self.betas
        bias_correction1 = 1.0 - beta1 ** step
        bias_correction2_sqrt = math.sqrt(1.0 - beta2 ** step)
        for parameter, state in members:
            grad, exp_avg, exp_avg_sq = parameter.grad, state["exp_avg"], state["exp_avg_sq"]
            exp_avg.lerp_(grad, 1.0 - beta1)
            exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1.0 - beta2)
            denominator = (exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(self.eps)
            parameter.addcdiv_(exp_avg, denominator, value=-lr / bias_correction1)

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
