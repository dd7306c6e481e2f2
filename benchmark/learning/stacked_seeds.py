"""Batched seeds: S runs of one method on one family, meta-trained in one process with stacked weights.

The runs' networks are stacked along a leading seed dimension and every loss of `benchmark.learning.training` is
evaluated for all seeds at once by ``torch.func.vmap`` over ``torch.func.functional_call``: a loss is still
written once, for one seed, and each matrix product becomes one batched product over the seeds. Each seed
keeps what makes it that seed's run:

- its initial weights (built by `benchmark.pipeline.runs.build_networks` from its own seed, then stacked);
- its batches (its own numpy generator, as in a separate run);
- its network noise (its own torch generator, drawn through `benchmark.learning.noise` in the order a separate run
  draws it);
- its optimiser moments: Adam is elementwise, so one Adam over the stacked weights is S Adams.

So S stacked runs compute what S separate runs compute, up to floating-point rounding (a batched matrix
product sums in another order); `tests/test_stacked_seeds.py` states and checks the tolerance. Each seed still
writes its own run directory, in the format of a separate run (checkpoints, losses, learning curve), through
its own `MetaTrainer`, which holds that seed's copy of the networks for evaluation and checkpoints.

``metatrain.seed_batch`` chooses this path for a grid. It is part of each run's identity, because stacked
and separate runs agree only to rounding.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.func import functional_call, vmap

from benchmark.learning.brac import BRAC
from benchmark.learning.noise import NoiseSource, drawing_from
from benchmark.learning.optim import Adam
from benchmark.learning.task_encoder import TaskEncoder
from benchmark.learning.training import Inputs, LossFunction, MetaTrainer, PhaseSpan

_SEED_FIELDS = ("seed_index",)
"""Identity fields in which the runs of one stacked group may differ."""


class _Networks(nn.Module):
    """One seed's encoder and BRAC as one module whose forward runs a given loss, so that
    ``functional_call`` can swap in one seed's slice of the stacked weights for that call."""

    def __init__(self, encoder: TaskEncoder, brac: BRAC) -> None:
        super().__init__()
        self.encoder, self.brac = encoder, brac

    def forward(self, loss: LossFunction, *inputs: Any) -> Any:
        return loss(*inputs)


class _Stacked:
    """One input of a loss, one value per seed (a tensor or a `TransitionBatch` / `RLBatch`), as stacked
    leaves; inside vmap `rebuild` turns one seed's leaves back into that seed's value."""

    def __init__(self, values: Sequence[Any]) -> None:
        self.template = values[0]
        self.leaves = [torch.stack(column) for column in zip(*(list(_leaves(v)) for v in values), strict=True)]

    def rebuild(self, leaves: Sequence[Tensor]) -> Any:
        return _rebuild(self.template, iter(leaves))


def _leaves(value: Any) -> Iterator[Tensor]:
    if isinstance(value, Tensor):
        yield value
    elif dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            yield from _leaves(getattr(value, f.name))
    else:
        raise TypeError(f"a loss input must be a tensor or a dataclass of tensors, not {type(value).__name__}")


def _rebuild(template: Any, leaves: Iterator[Tensor]) -> Any:
    if isinstance(template, Tensor):
        return next(leaves)
    return type(template)(**{f.name: _rebuild(getattr(template, f.name), leaves)
                             for f in dataclasses.fields(template)})


class StackedSeedsTrainer(MetaTrainer):
    """Trains the runs of ``members`` (one `MetaTrainer` per seed, same method, family, config and tasks)
    together; each member's run directory ends with the files a separate run of it would write, up to rounding.

    The members stay the runs' owners: their numpy generators draw the batches, their torch generators the
    noise, their `MetaTrainer._log` keeps the loss log, and before every evaluation and checkpoint their
    networks and optimisers receive their seed's slice of the stacked state (`_sync_members`).
    """

    def __init__(self, members: Sequence[MetaTrainer]) -> None:
        if not members:
            raise ValueError("a stacked group needs at least one run")
        first = members[0]
        for member in members[1:]:
            if _without_seed(member.identity) != _without_seed(first.identity):
                raise ValueError(f"{member.run_dir} and {first.run_dir} differ in more than their seed; only "
                                 "runs of one method, config, family and code can be stacked")
        self.members = list(members)
        self._member_networks = networks = [_Networks(m.encoder, m.brac) for m in members]
        self.networks = networks[0]
        """The first member's networks: the module every seed's loss is evaluated on (with swapped weights)."""
        by_name = [dict(n.named_parameters()) for n in networks]
        buffers = [dict(n.named_buffers()) for n in networks]
        with torch.no_grad():
            self.stacked_parameters = {name: torch.stack([p[name] for p in by_name]).requires_grad_(True)
                                       for name in by_name[0]}
            self.stacked_buffers = {name: torch.stack([b[name] for b in buffers]) for name in buffers[0]}
        self._name_of = {id(p): name for name, p in self.networks.named_parameters()}
        self.seed_indices = torch.arange(len(members), device=first.train_data.device)
        # The group runs MetaTrainer's loop on the first member's networks and data; its own batch generator
        # (seed 0) is never drawn from, because `_inputs` draws every seed's batch from that seed's member.
        super().__init__(first.encoder, first.brac, first.train_data, first.curve_data, first.config, seed=0,
                         noise_generator=first.noise.generators[0], eval_seed=first.eval_seed,
                         run_dir=first.run_dir, identity=first.identity)
        self.noise = NoiseSource([m.noise.generators[0] for m in members])
        # Each stacked optimiser and its counterpart in every member (both built by `_build_optimizers`).
        self._optimizer_pairs: list[tuple[Adam, list[Adam]]] = [
            (mine, [m.optimizers()[name] for m in members]) for name, mine in self.optimizers().items()]

    # ------------------------------------------------------------------------ what MetaTrainer delegates
    def _trained(self, parameters: Iterable[Tensor]) -> list[Tensor]:
        return [self.stacked_parameters[self._name_of[id(p)]] for p in parameters]

    def _set_trainable(self, span: PhaseSpan) -> None:
        """Nothing to switch: `_minimise` passes every parameter that the step's optimisers do not train as
        detached, which is what switching gradients off does for a separate run."""

    def _inputs(self, sample: Callable[[np.random.Generator], Inputs]) -> Inputs:
        per_seed = [sample(m.rng) for m in self.members]
        return tuple(_Stacked(values) for values in zip(*per_seed, strict=True))

    def _minimise(self, optimizers: Sequence[Adam], loss: LossFunction,
                  *inputs: Any) -> tuple[dict[str, Tensor], Any]:
        trained = {id(t) for o in optimizers for group in o.param_groups for t in group["params"]}
        weights = {name: t if id(t) in trained else t.detach() for name, t in self.stacked_parameters.items()}
        weights |= self.stacked_buffers
        stacked = [x if isinstance(x, _Stacked) else None for x in inputs]
        leaves = [x.leaves if isinstance(x, _Stacked) else [x] for x in inputs]

        def one_seed(weights: Mapping[str, Tensor], seed_index: Tensor, leaves: list[list[Tensor]]) -> Any:
            args = [s.rebuild(ls) if s is not None else ls[0] for s, ls in zip(stacked, leaves, strict=True)]
            with drawing_from(self.noise, seed_index):
                return functional_call(self.networks, weights, (loss, *args), strict=True)

        # randomness="same": `benchmark.learning.noise` draws each seed's noise from its own generator itself.
        total, terms, aux = vmap(one_seed, randomness="same")(weights, self.seed_indices, leaves)
        for optimizer in optimizers:
            optimizer.zero_grad(set_to_none=True)
        # The seeds' losses depend on disjoint slices of the weights, so the gradient of their sum is, slice by
        # slice, each seed's own gradient.
        total.sum().backward()
        for optimizer in optimizers:
            optimizer.step()
        return {k: v.detach() for k, v in terms.items()}, aux

    @torch.no_grad()
    def _update_targets(self) -> None:
        pairs = self.brac.target_pairs()
        torch._foreach_lerp_([self.stacked_parameters[f"brac.{t}"] for t, _ in pairs],
                             [self.stacked_parameters[f"brac.{s}"] for _, s in pairs], self.config.brac.tau)

    def _log(self, phase: str, losses: Mapping[str, Tensor]) -> None:
        for index, member in enumerate(self.members):
            member.iteration = self.iteration
            member._log(phase, {k: v[index] for k, v in losses.items()})

    def _evaluate_curve(self, meta_step: int) -> None:
        self._sync_members()
        for member in self.members:
            member._evaluate_curve(meta_step)

    def save_checkpoint(self) -> None:
        self._sync_members()
        for member in self.members:
            member.save_checkpoint()

    def write_run_record(self) -> None:
        for member in self.members:
            member.write_run_record()

    def try_resume(self, log: Callable[[str], None] = print) -> bool:
        """Resume when every member has a checkpoint of its run at one same iteration; otherwise leave all
        members as built, and the group starts from scratch (a kill between two members' checkpoint writes)."""
        states = [m.read_checkpoint(log) for m in self.members]
        if any(s is None for s in states) or len({s["iteration"] for s in states}) != 1:
            if any(s is not None for s in states):
                log(f"{self.run_dir.parent}: the stacked runs' checkpoints disagree; starting them from scratch")
            return False
        for member, state in zip(self.members, states, strict=True):
            member.load_state(state)
        self._restack()
        self.iteration = states[0]["iteration"]
        log(f"{self.run_dir.parent}: resuming {len(self.members)} stacked seeds at iteration {self.iteration} of "
            f"{self.total_iterations}")
        return True

    # ----------------------------------------------------------------------------- members <-> stack
    @torch.no_grad()
    def _sync_members(self) -> None:
        """Give every member its seed's slice of the weights and Adam moments, and the group's iteration."""
        for index, (member, networks) in enumerate(zip(self.members, self._member_networks, strict=True)):
            member.iteration = self.iteration
            for name, tensor in networks.named_parameters():
                tensor.copy_(self.stacked_parameters[name][index])
            for name, tensor in networks.named_buffers():
                tensor.copy_(self.stacked_buffers[name][index])
        for stacked, per_member in self._optimizer_pairs:
            for index, theirs in enumerate(per_member):
                for own_group, their_group in zip(stacked.state, theirs.state, strict=True):
                    for own, their in zip(own_group, their_group, strict=True):
                        their["step"] = own["step"]
                        their["exp_avg"].copy_(own["exp_avg"][index])
                        their["exp_avg_sq"].copy_(own["exp_avg_sq"][index])

    @torch.no_grad()
    def _restack(self) -> None:
        """The inverse of `_sync_members`, after the members were restored from their checkpoints."""
        networks = [dict(n.named_parameters()) for n in self._member_networks]
        buffers = [dict(n.named_buffers()) for n in self._member_networks]
        for name, tensor in self.stacked_parameters.items():
            tensor.copy_(torch.stack([n[name] for n in networks]))
        for name, tensor in self.stacked_buffers.items():
            tensor.copy_(torch.stack([b[name] for b in buffers]))
        for stacked, per_member in self._optimizer_pairs:
            for group_index, own_group in enumerate(stacked.state):
                for param_index, own in enumerate(own_group):
                    theirs = [m.state[group_index][param_index] for m in per_member]
                    own["step"] = theirs[0]["step"]
                    own["exp_avg"].copy_(torch.stack([t["exp_avg"] for t in theirs]))
                    own["exp_avg_sq"].copy_(torch.stack([t["exp_avg_sq"] for t in theirs]))


def _without_seed(identity: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in identity.items() if k not in _SEED_FIELDS}
