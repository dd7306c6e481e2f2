"""The one training loop every method shares: encoder pretraining, then BRAC meta-training.

Schedule (DESIGN.md, "Meta-training"), as one sequence of iterations so that a checkpoint can sit anywhere:

1. ``generator:<name>`` phases: each `Phase.GENERATOR` objective of the method (CORRO's CVAE), on its own.
2. ``encoder``: every `Phase.ENCODER` objective steps once per iteration on a shared meta-batch of contexts
   (CATAL's losses; FOCAL's metric loss; CSRO's CLUB network, then its encoder; CORRO's InfoNCE). Afterwards
   the encoder is frozen, except `TaskEncoder.critic_parameters`.
3. ``behaviour``: π_β fitted by maximum likelihood.
4. ``meta``: BRAC on meta-batches of training tasks. Each task's code z comes from a context of random
   transitions of that task; the critic's gradient reaches `critic_parameters` (PEARL's encoder, CORRO's
   aggregator) together with the `Phase.META_TRAINING` objectives (PEARL's KL), and the actor sees z detached.
   Every ``eval_every`` iterations the policy is evaluated on the curve's test tasks (the learning curve).

There is no method-specific branch: what differs between methods is read off the `TaskEncoder` interface.

Determinism and resumption: every random draw comes from the numpy generator of the run (batches) or from
torch's global generator (network noise), both seeded from the run's seed and both saved in the checkpoint
with every weight and optimizer moment; a run killed at any point and resumed from its last checkpoint ends
with the same files as an uninterrupted run. A non-finite loss stops the run, naming the iteration and loss.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from benchmark import seeding
from benchmark.brac import BRAC, BRACConfig
from benchmark.errors import TrainingDivergedError
from benchmark.evaluation import Evaluator
from benchmark.io import atomic_open, atomic_write_text, csv_text, remove_interrupted_writes
from benchmark.meta_batches import MultiTaskData
from benchmark.optim import Adam
from benchmark.task_encoder import Objective, Phase, TaskEncoder

CHECKPOINT_NAME = "checkpoint.pt"
LOSSES_NAME = "losses.csv"
CURVE_NAME = "curve.csv"
RUN_NAME = "run.json"


@dataclass(frozen=True)
class MetaTrainConfig:
    """Sizes of encoder pretraining and BRAC meta-training (every profile sets them in params.yaml)."""

    pretrain_steps: int = 2000
    """Iterations of the encoder phase (and of a generator objective that names no step count)."""
    behaviour_steps: int = 2000
    """Maximum-likelihood steps of the behaviour policy π_β."""
    meta_steps: int = 10000
    """BRAC iterations."""
    meta_batch_tasks: int = 16
    """Tasks per meta-batch, drawn with replacement from the training tasks (CORRO: 16)."""
    context_size: int = 64
    """Transitions in a task's training context (DESIGN.md: 64)."""
    batch_per_task: int = 16
    """Transitions per task in each BRAC or behaviour-cloning batch (16 x 16 = 256 in all)."""
    eval_every: int = 1000
    """Meta-training iterations between evaluations of the learning curve (and one after the last)."""
    eval_episodes: int = 3
    """Deterministic episodes per test task, each with its own context trajectory (DESIGN.md: 3)."""
    score_last_k: int = 3
    """The alternative score rule: the mean of the last k evaluations of the curve."""
    checkpoint_every: int = 500
    """Iterations between checkpoints (and one at every phase end)."""
    log_every: int = 10
    """Iterations between rows of the loss log."""
    torch_threads: int = 1
    """Torch threads per run; recorded, because results differ between thread counts."""
    brac: BRACConfig = field(default_factory=BRACConfig)
    """The meta-learner."""


@dataclass(frozen=True)
class PhaseSpan:
    name: str
    start: int
    stop: int


def phase_schedule(encoder: TaskEncoder, config: MetaTrainConfig) -> list[PhaseSpan]:
    """The run's phases as consecutive iteration ranges."""
    lengths = [(f"generator:{o.name}", o.steps if o.steps is not None else config.pretrain_steps)
               for o in encoder.objectives_in(Phase.GENERATOR)]
    if any(True for _ in encoder.objectives_in(Phase.ENCODER)):
        lengths.append(("encoder", config.pretrain_steps))
    lengths += [("behaviour", config.behaviour_steps), ("meta", config.meta_steps)]
    spans, start = [], 0
    for name, length in lengths:
        spans.append(PhaseSpan(name, start, start + length))
        start += length
    return spans


class MetaTrainer:
    """Trains one method on one family with one seed, writing into ``run_dir``.

    Args:
        encoder: a freshly built `TaskEncoder` (build it, and ``brac``, through `benchmark.runs`, which seeds
            torch first so that initial weights are a function of the seed).
        brac: a freshly built `BRAC`.
        train_data: the training tasks' offline data.
        curve_data: the test tasks evaluated along the learning curve.
        config: sizes.
        seed: the run's seed (batches, noise); ``eval_seed`` the evaluation's (contexts, resets).
        identity: what the run is (method, config, tasks); a checkpoint is resumed only under an equal identity.
    """

    def __init__(self, encoder: TaskEncoder, brac: BRAC, train_data: MultiTaskData, curve_data: MultiTaskData,
                 config: MetaTrainConfig, seed: int, eval_seed: int, run_dir: str | os.PathLike[str],
                 identity: Mapping[str, Any]) -> None:
        self.encoder, self.brac, self.config = encoder, brac, config
        self.train_data, self.curve_data = train_data, curve_data
        self.eval_seed = eval_seed
        self.run_dir = Path(run_dir)
        self.identity = json.loads(json.dumps(identity, sort_keys=True))
        self.schedule = phase_schedule(encoder, config)
        self.total_iterations = self.schedule[-1].stop
        self.rng = seeding.rng(seed, "batches")
        self.objectives = {o.name: o for o in encoder.objectives()}
        self.objective_optimizers = {
            o.name: Adam(o.parameters, lr=o.learning_rate)
            for o in encoder.objectives() if o.phase in (Phase.GENERATOR, Phase.ENCODER)}
        self.meta_objectives = list(encoder.objectives_in(Phase.META_TRAINING))
        self.critic_optimizer = Adam(self._critic_param_groups())
        self.iteration = 0
        self.loss_rows: list[tuple[int, str, str, float]] = []
        self.curve_rows: list[tuple[int, str, str, int, float, int]] = []
        self._evaluator: Evaluator | None = None
        self.env_cache: dict = {}
        """Environments of the run's evaluations, shared with the final one (`benchmark.runs.evaluate_run`)."""
        self._pretraining_mode: bool | None = None

    # ------------------------------------------------------------------------------------------- plumbing
    def _critic_param_groups(self) -> list[dict[str, Any]]:
        """BRAC's critics, plus what the critic trains in the encoder (at the method's learning rate)."""
        groups = [{"params": list(self.brac.critic.parameters()), "lr": self.config.brac.critic_learning_rate}]
        seen = {id(p) for p in groups[0]["params"]}
        encoder_params = [p for p in self.encoder.critic_parameters() if id(p) not in seen]
        for objective in self.meta_objectives:
            encoder_params += [p for p in objective.parameters if id(p) not in {id(q) for q in encoder_params}]
        if encoder_params:
            groups.append({"params": encoder_params, "lr": self.encoder.config.learning_rate})
        return groups

    def phase_at(self, iteration: int) -> PhaseSpan:
        return next(span for span in self.schedule if span.start <= iteration < span.stop)

    def _set_trainable(self, phase: str) -> None:
        """During pretraining the encoder trains; from then on only what the critic reaches (its optimiser's
        encoder group) keeps gradients, so a frozen encoder costs no backward pass."""
        pretraining = phase.startswith("generator:") or phase == "encoder"
        if pretraining == self._pretraining_mode:
            return
        self._pretraining_mode = pretraining
        self.encoder.requires_grad_(pretraining)
        if not pretraining:
            for group in self.critic_optimizer.param_groups[1:]:
                for parameter in group["params"]:
                    parameter.requires_grad_(True)

    def _check_finite(self, phase: str, losses: Mapping[str, torch.Tensor]) -> None:
        values = torch.stack([v.detach().reshape(()) for v in losses.values()])
        if not bool(torch.isfinite(values).all()):
            name, value = next((k, float(v)) for k, v in losses.items() if not torch.isfinite(v).all())
            raise TrainingDivergedError(
                f"{self.run_dir}: training diverged at iteration {self.iteration} (phase '{phase}'): "
                f"loss '{name}' = {value}")

    def _log(self, phase: str, losses: Mapping[str, torch.Tensor]) -> None:
        self._check_finite(phase, losses)
        if self.iteration % self.config.log_every == 0:
            self.loss_rows += [(self.iteration, phase, name, float(value)) for name, value in sorted(losses.items())]

    # ---------------------------------------------------------------------------------------------- steps
    def _objective_step(self, objective: Objective, batch) -> dict[str, torch.Tensor]:
        losses = objective.loss(batch)
        total = objective.total(losses)
        optimizer = self.objective_optimizers[objective.name]
        optimizer.zero_grad(set_to_none=True)
        total.backward()
        optimizer.step()
        return {f"{objective.name}/{k}": v.detach() for k, v in losses.items()} | \
            {f"{objective.name}/total": total.detach()}

    def _pretrain_step(self, phase: str) -> dict[str, torch.Tensor]:
        rows = self.train_data.sample_tasks(self.rng, self.config.meta_batch_tasks)
        batch = self.train_data.sample(self.rng, rows, self.config.context_size).transitions
        if phase == "encoder":
            objectives = list(self.encoder.objectives_in(Phase.ENCODER))
        else:
            objectives = [self.objectives[phase.split(":", 1)[1]]]
        losses: dict[str, torch.Tensor] = {}
        for objective in objectives:
            losses |= self._objective_step(objective, batch)
        return losses

    def _behaviour_step(self) -> dict[str, torch.Tensor]:
        rows = self.train_data.sample_tasks(self.rng, self.config.meta_batch_tasks)
        batch = self.train_data.sample(self.rng, rows, self.config.batch_per_task).transitions
        return self.brac.behaviour_step(batch.obs, batch.actions, batch.task_index)

    def _meta_step(self) -> dict[str, torch.Tensor]:
        c = self.config
        rows = self.train_data.sample_tasks(self.rng, c.meta_batch_tasks)
        context = self.train_data.sample(self.rng, rows, c.context_size).transitions
        rl = self.train_data.sample(self.rng, rows, c.batch_per_task)
        with torch.set_grad_enabled(self.encoder.trains_through_critic):
            z = self.encoder.policy_input(self.encoder.encode(context, sample=True).z)
        t, n = rl.terminated.shape
        z_flat = z[:, None, :].expand(t, n, z.shape[-1]).reshape(t * n, -1)
        b = rl.transitions

        def flat(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(t * n, *x.shape[2:])

        losses = {"critic": self.brac.critic_loss_terms(flat(b.obs), flat(b.actions), flat(b.rewards).squeeze(-1),
                                                         flat(b.next_obs), rl.terminated.reshape(-1), z_flat)}
        total = losses["critic"]
        for objective in self.meta_objectives:
            terms = objective.loss(context)
            total = total + objective.total(terms)
            losses |= {f"{objective.name}/{k}": v for k, v in terms.items()}
        self.critic_optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.critic_optimizer.step()
        behaviour_input = self.brac.behaviour_input(b.obs, b.task_index).reshape(t * n, -1)
        losses |= self.brac.actor_step(flat(b.obs), z_flat, behaviour_input)
        self.brac.update_targets()
        return {k: v.detach() for k, v in losses.items()}

    def _evaluate_curve(self, meta_step: int) -> None:
        if self._evaluator is None:
            self._evaluator = Evaluator(self.curve_data, self.config.eval_episodes, self.eval_seed, self.env_cache)
        result = self._evaluator.run(self.encoder, self.brac)
        self.curve_rows += [(meta_step, e.set, e.task_id, e.episode, e.episode_return, e.length)
                            for e in result.episodes]

    # ------------------------------------------------------------------------------------- checkpoints
    def state(self) -> dict[str, Any]:
        return {
            "identity": self.identity,
            "iteration": self.iteration,
            "encoder": self.encoder.state_dict(),
            "brac": self.brac.state_dict(),
            "brac_optimizers": self.brac.optimizer_state(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "objective_optimizers": {k: v.state_dict() for k, v in sorted(self.objective_optimizers.items())},
            "numpy_rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "loss_rows": self.loss_rows,
            "curve_rows": self.curve_rows,
        }

    def save_checkpoint(self) -> None:
        with atomic_open(self.run_dir / CHECKPOINT_NAME, "wb") as handle:
            torch.save(_unshared(self.state()), handle)
        self._write_logs()

    def try_resume(self, log: Callable[[str], None] = print) -> bool:
        """Load the run directory's checkpoint if it belongs to this run; return whether it did."""
        if self.run_dir.exists():
            remove_interrupted_writes(self.run_dir)
        path = self.run_dir / CHECKPOINT_NAME
        if not path.exists():
            return False
        state = torch.load(path, weights_only=False)
        if state["identity"] != self.identity:
            log(f"{path}: made by a different configuration; starting this run from scratch")
            return False
        self.encoder.load_state_dict(state["encoder"])
        self.brac.load_state_dict(state["brac"])
        self.brac.load_optimizer_state(state["brac_optimizers"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        for name, optimizer_state in state["objective_optimizers"].items():
            self.objective_optimizers[name].load_state_dict(optimizer_state)
        self.rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        self.iteration = state["iteration"]
        self.loss_rows, self.curve_rows = list(state["loss_rows"]), list(state["curve_rows"])
        log(f"{path}: resuming at iteration {self.iteration} of {self.total_iterations}")
        return True

    def _write_logs(self) -> None:
        atomic_write_text(self.run_dir / LOSSES_NAME, csv_text(["iteration", "phase", "loss", "value"],
                                                           self.loss_rows))
        atomic_write_text(self.run_dir / CURVE_NAME, csv_text(["step", "set", "task_id", "episode", "return", "length"],
                                                          self.curve_rows))

    # -------------------------------------------------------------------------------------------- the loop
    def train(self, on_iteration: Callable[[int], None] | None = None) -> None:
        """Run (or finish) every phase; checkpoint periodically and at each phase end."""
        meta = self.schedule[-1]
        while self.iteration < self.total_iterations:
            span = self.phase_at(self.iteration)
            self._set_trainable(span.name)
            if span.name == "behaviour":
                losses = self._behaviour_step()
            elif span.name == "meta":
                losses = self._meta_step()
            else:
                losses = self._pretrain_step(span.name)
            self._log(span.name, losses)
            self.iteration += 1
            if span.name == "meta":
                meta_step = self.iteration - meta.start
                if meta_step % self.config.eval_every == 0 or self.iteration == meta.stop:
                    self._evaluate_curve(meta_step)
            if self.iteration % self.config.checkpoint_every == 0 or self.iteration == span.stop:
                self.save_checkpoint()
            if on_iteration is not None:
                on_iteration(self.iteration)
        self.save_checkpoint()
        atomic_write_text(self.run_dir / RUN_NAME, json.dumps(
            {"identity": self.identity, "iterations": self.total_iterations,
             "phases": [asdict(s) for s in self.schedule]}, indent=1, sort_keys=True) + "\n")



def _unshared(obj: Any) -> Any:
    """A copy of a nested state in which no two tensors share storage.

    torch.save writes one record per storage, and pickle one record per distinct object, so the bytes of a
    checkpoint depend on which tensors share memory and which equal strings are one object (a live optimizer's
    state versus one just restored from a file). Cloning every tensor and interning every string makes an
    uninterrupted run and a resumed one write identical bytes.
    """
    if isinstance(obj, torch.Tensor):
        return obj.detach().clone()
    if isinstance(obj, str):
        return sys.intern(obj)
    if isinstance(obj, dict):
        return {_unshared(k): _unshared(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unshared(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_unshared(v) for v in obj)
    return obj
