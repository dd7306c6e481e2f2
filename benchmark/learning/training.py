"""The one training loop every method shares: encoder pretraining, then BRAC meta-training.

Schedule (docs/protocol.md, "Meta-training: BRAC"), as one sequence of iterations so that a checkpoint can sit anywhere:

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
the run's torch generator (network noise, drawn through `benchmark.learning.noise`), both seeded from the run's seed
and both saved in the checkpoint with every weight and optimizer moment; a run killed at any point and
resumed from its last checkpoint ends with the same files as an uninterrupted run. A non-finite loss stops
the run, naming the iteration and loss.

Checkpoints: each is sealed with its own sha256 (`benchmark.common.run_files.seal_checkpoint`), written under a
temporary name and read back before it replaces the last one, which becomes `PREVIOUS_CHECKPOINT_NAME` only if
it is the checkpoint this trainer itself wrote or loaded: a damaged last checkpoint is reported, passed over and
replaced, and never rotated over the good one before it.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from benchmark.common import seeding
from benchmark.common.errors import DataIntegrityError, TrainingDivergedError
from benchmark.common.io import atomic_write_bytes, atomic_write_text, csv_text, remove_interrupted_writes
from benchmark.common.run_files import (
    CHECKPOINT_NAME,
    CURVE_NAME,
    LOSSES_NAME,
    PREVIOUS_CHECKPOINT_NAME,
    RUN_NAME,
    seal_checkpoint,
    unseal_checkpoint,
)
from benchmark.learning.brac import BRAC
from benchmark.learning.config import MetaTrainConfig
from benchmark.learning.evaluation import Evaluator
from benchmark.learning.meta_batches import MultiTaskData, RLBatch
from benchmark.learning.noise import NoiseSource, drawing_from
from benchmark.learning.optim import Adam
from benchmark.learning.task_encoder import Objective, Phase, TaskEncoder, TransitionBatch


@dataclass(frozen=True)
class PhaseSpan:
    name: str
    start: int
    stop: int

    @property
    def pretraining(self) -> bool:
        """A generator objective's phase or the encoder's: the encoder trains, the critic does not exist yet."""
        return self.name.startswith("generator:") or self.name == "encoder"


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


Inputs = tuple[Any, ...]
"""The data of one loss evaluation: tensors and `TransitionBatch` / `RLBatch` values."""
LossFunction = Callable[..., tuple[Tensor, dict[str, Tensor], Any]]
"""``loss(*inputs) -> (total to minimise, named terms to log, auxiliary output)``: one seed's loss, written
once; `MetaTrainer` evaluates it on the networks, `benchmark.learning.stacked_seeds` on stacked weights under vmap."""


class MetaTrainer:
    """Trains one method on one family with one seed, writing into ``run_dir``.

    Each iteration is a sequence of loss functions, each minimised by its own optimisers (`_minimise`); how a
    loss is evaluated and how inputs are sampled are the only things `benchmark.learning.stacked_seeds` changes.

    Args:
        encoder: a freshly built `TaskEncoder` (build it, and ``brac``, through `benchmark.pipeline.runs`, which seeds
            torch first so that initial weights are a function of the seed).
        brac: a freshly built `BRAC`.
        train_data: the training tasks' offline data.
        curve_data: the test tasks evaluated along the learning curve.
        config: sizes.
        seed: the run's seed (batches); ``noise_generator`` the torch generator of its network noise;
            ``eval_seed`` the evaluation's (contexts, resets).
        identity: what the run is (method, config, tasks); a checkpoint is resumed only under an equal identity.
    """

    def __init__(self, encoder: TaskEncoder, brac: BRAC, train_data: MultiTaskData, curve_data: MultiTaskData,
                 config: MetaTrainConfig, seed: int, noise_generator: torch.Generator, eval_seed: int,
                 run_dir: str | os.PathLike[str], identity: Mapping[str, Any]) -> None:
        self.encoder, self.brac, self.config = encoder, brac, config
        self.train_data, self.curve_data = train_data, curve_data
        self.eval_seed = eval_seed
        self.run_dir = Path(run_dir)
        self.identity = json.loads(json.dumps(identity, sort_keys=True))
        self.schedule = phase_schedule(encoder, config)
        self.total_iterations = self.schedule[-1].stop
        self.rng = seeding.rng(seed, "batches")
        self.noise = NoiseSource([noise_generator])
        self.iteration = 0
        self.loss_rows: list[tuple[int, str, str, float]] = []
        self.curve_rows: list[tuple[int, str, str, int, float, int]] = []
        self._evaluator: Evaluator | None = None
        self.env_cache: dict = {}
        """Environments of the run's evaluations, shared with the final one (`benchmark.pipeline.runs.evaluate_run`)."""
        self._pretraining_mode: bool | None = None
        self._checkpoint_sha256: str | None = None
        """sha256 of the `CHECKPOINT_NAME` this trainer last wrote or loaded: the one file it may rotate."""
        self.checkpoint_source: Path | None = None
        """The file the last `read_checkpoint` loaded (`CHECKPOINT_NAME`, or `PREVIOUS_CHECKPOINT_NAME` after a
        fallback)."""
        self._build_optimizers()

    # ------------------------------------------------------------------------------------------- plumbing
    def _trained(self, parameters: Iterable[Tensor]) -> list[Tensor]:
        """The tensors an optimiser steps for these network parameters (here: the parameters themselves)."""
        return list(parameters)

    def _build_optimizers(self) -> None:
        b, config = self.brac, self.config.brac
        self.objectives = {o.name: o for o in self.encoder.objectives()}
        self.objective_optimizers = {
            o.name: Adam(self._trained(o.parameters), lr=o.learning_rate)
            for o in self.encoder.objectives() if o.phase in (Phase.GENERATOR, Phase.ENCODER)}
        self.meta_objectives = list(self.encoder.objectives_in(Phase.META_TRAINING))
        self.critic_optimizer = Adam(self._critic_param_groups())
        self.actor_optimizer = Adam(self._trained(b.actor.parameters()), lr=config.actor_learning_rate)
        self.alpha_optimizer = Adam(self._trained([b.log_alpha]), lr=config.alpha_learning_rate)
        self.behaviour_optimizer = Adam(self._trained(b.behaviour.parameters()), lr=config.behaviour_learning_rate)

    def _critic_param_groups(self) -> list[dict[str, Any]]:
        """BRAC's critics, plus what the critic trains in the encoder (at the method's learning rate)."""
        critic = list(self.brac.critic.parameters())
        seen = {id(p) for p in critic}
        encoder_params = [p for p in self.encoder.critic_parameters() if id(p) not in seen]
        for objective in self.meta_objectives:
            encoder_params += [p for p in objective.parameters if id(p) not in {id(q) for q in encoder_params}]
        groups = [{"params": self._trained(critic), "lr": self.config.brac.critic_learning_rate}]
        if encoder_params:
            groups.append({"params": self._trained(encoder_params), "lr": self.encoder.config.learning_rate})
        return groups

    def phase_at(self, iteration: int) -> PhaseSpan:
        return next(span for span in self.schedule if span.start <= iteration < span.stop)

    def _set_trainable(self, span: PhaseSpan) -> None:
        """During pretraining the encoder trains; from then on only what the critic reaches (its optimiser's
        encoder group) keeps gradients, so a frozen encoder costs no backward pass."""
        pretraining = span.pretraining
        if pretraining == self._pretraining_mode:
            return
        self._pretraining_mode = pretraining
        self.encoder.requires_grad_(pretraining)
        if not pretraining:
            for group in self.critic_optimizer.param_groups[1:]:
                for parameter in group["params"]:
                    parameter.requires_grad_(True)

    def _check_finite(self, phase: str, losses: Mapping[str, Tensor]) -> None:
        values = torch.stack([v.detach().reshape(()) for v in losses.values()])
        if not bool(torch.isfinite(values).all()):
            name, value = next((k, float(v)) for k, v in losses.items() if not torch.isfinite(v).all())
            raise TrainingDivergedError(
                f"{self.run_dir}: training diverged at iteration {self.iteration} (phase '{phase}'): "
                f"loss '{name}' = {value}")

    def _log(self, phase: str, losses: Mapping[str, Tensor]) -> None:
        self._check_finite(phase, losses)
        if self.iteration % self.config.log_every == 0:
            self.loss_rows += [(self.iteration, phase, name, float(value)) for name, value in sorted(losses.items())]

    # ------------------------------------------------------------------------------- evaluating a loss
    def _inputs(self, sample: Callable[[np.random.Generator], Inputs]) -> Inputs:
        """One iteration's data, drawn from the run's batch generator."""
        return sample(self.rng)

    def _minimise(self, optimizers: Sequence[Adam], loss: LossFunction,
                  *inputs: Any) -> tuple[dict[str, Tensor], Any]:
        """One step of ``optimizers`` on ``loss(*inputs)``; returns its detached terms and auxiliary output."""
        with drawing_from(self.noise):
            total, terms, aux = loss(*inputs)
        for optimizer in optimizers:
            optimizer.zero_grad(set_to_none=True)
        total.backward()
        for optimizer in optimizers:
            optimizer.step()
        return {k: v.detach() for k, v in terms.items()}, aux

    def _update_targets(self) -> None:
        self.brac.update_targets()

    # ---------------------------------------------------------------------------------- inputs and losses
    def _context_batch(self, rng: np.random.Generator) -> Inputs:
        rows = self.train_data.sample_tasks(rng, self.config.meta_batch_tasks,
                                            self.encoder.meta_batch_with_replacement)
        return (self.train_data.sample(rng, rows, self.config.context_size).transitions,)

    def _behaviour_batch(self, rng: np.random.Generator) -> Inputs:
        rows = self.train_data.sample_tasks(rng, self.config.meta_batch_tasks)
        return (self.train_data.sample(rng, rows, self.config.batch_per_task).transitions,)

    def _meta_batch(self, rng: np.random.Generator) -> Inputs:
        """A context and an RL batch of the same meta-batch of tasks."""
        c = self.config
        rows = self.train_data.sample_tasks(rng, c.meta_batch_tasks, self.encoder.meta_batch_with_replacement)
        context = self.train_data.sample(rng, rows, c.context_size).transitions
        return context, self.train_data.sample(rng, rows, c.batch_per_task)

    @staticmethod
    def _objective_loss(objective: Objective) -> LossFunction:
        def loss(batch: TransitionBatch) -> tuple[Tensor, dict[str, Tensor], tuple[()]]:
            terms = objective.loss(batch)
            total = objective.total(terms)
            logged = {f"{objective.name}/{k}": v for k, v in terms.items()} | {f"{objective.name}/total": total}
            return total, logged, ()
        return loss

    def _behaviour_loss(self, batch: TransitionBatch) -> tuple[Tensor, dict[str, Tensor], tuple[()]]:
        loss = self.brac.behaviour_loss(batch.obs, batch.actions, batch.task_index)
        return loss, {"behaviour_nll": loss}, ()

    def _critic_loss(self, context: TransitionBatch, rl: RLBatch) -> tuple[Tensor, dict[str, Tensor], Tensor]:
        """BRAC's TD loss with each row's code z from its context, plus the `Phase.META_TRAINING` objectives;
        the auxiliary output is the per-transition z the actor step reuses (detached)."""
        with torch.set_grad_enabled(self.encoder.trains_through_critic):
            z = self.encoder.policy_input(self.encoder.encode(context, sample=True).z)
        t, n = rl.terminated.shape
        z_flat = z[:, None, :].expand(t, n, z.shape[-1]).reshape(t * n, -1)
        b = rl.transitions
        total = self.brac.critic_loss_terms(_flat(b.obs), _flat(b.actions), _flat(b.rewards).squeeze(-1),
                                            _flat(b.next_obs), rl.terminated.reshape(-1), z_flat)
        terms = {"critic": total}
        for objective in self.meta_objectives:
            objective_terms = objective.loss(context)
            total = total + objective.total(objective_terms)
            terms |= {f"{objective.name}/{k}": v for k, v in objective_terms.items()}
        return total, terms, z_flat.detach()

    def _actor_loss(self, rl: RLBatch, z_flat: Tensor) -> tuple[Tensor, dict[str, Tensor], tuple[()]]:
        b = rl.transitions
        behaviour_input = self.brac.behaviour_input(b.obs, b.task_index)
        total, terms = self.brac.actor_loss_terms(_flat(b.obs), z_flat, _flat(behaviour_input))
        return total, terms, ()

    # ---------------------------------------------------------------------------------------------- steps
    def _pretrain_step(self, phase: str) -> dict[str, Tensor]:
        batch = self._inputs(self._context_batch)
        if phase == "encoder":
            objectives = list(self.encoder.objectives_in(Phase.ENCODER))
        else:
            objectives = [self.objectives[phase.split(":", 1)[1]]]
        losses: dict[str, Tensor] = {}
        for objective in objectives:
            terms, _ = self._minimise([self.objective_optimizers[objective.name]], self._objective_loss(objective),
                                      *batch)
            losses |= terms
        return losses

    def _behaviour_step(self) -> dict[str, Tensor]:
        batch = self._inputs(self._behaviour_batch)
        terms, _ = self._minimise([self.behaviour_optimizer], self._behaviour_loss, *batch)
        return terms

    def _meta_step(self) -> dict[str, Tensor]:
        context, rl = self._inputs(self._meta_batch)
        critic_terms, z_flat = self._minimise([self.critic_optimizer], self._critic_loss, context, rl)
        actor_terms, _ = self._minimise([self.actor_optimizer, self.alpha_optimizer], self._actor_loss, rl, z_flat)
        self._update_targets()
        return critic_terms | actor_terms

    def _evaluate_curve(self, meta_step: int) -> None:
        if self._evaluator is None:
            self._evaluator = Evaluator(self.curve_data, self.config.eval_episodes, self.eval_seed,
                                        self.config.context_size, self.env_cache)
        result = self._evaluator.run(self.encoder, self.brac)
        self.curve_rows += [(meta_step, e.set, e.task_id, e.episode, e.episode_return, e.length)
                            for e in result.episodes]

    # ------------------------------------------------------------------------------------- checkpoints
    def optimizers(self) -> dict[str, Adam]:
        """Every optimiser of the run by name (an objective's as ``objective:<name>``)."""
        return {"critic": self.critic_optimizer, "actor": self.actor_optimizer, "alpha": self.alpha_optimizer,
                "behaviour": self.behaviour_optimizer,
                **{f"objective:{k}": v for k, v in sorted(self.objective_optimizers.items())}}

    def optimizer_states(self) -> dict[str, Any]:
        return {
            "brac_optimizers": {"actor": self.actor_optimizer.state_dict(),
                                "behaviour": self.behaviour_optimizer.state_dict(),
                                "alpha": self.alpha_optimizer.state_dict()},
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "objective_optimizers": {k: v.state_dict() for k, v in sorted(self.objective_optimizers.items())},
        }

    def load_optimizer_states(self, state: Mapping[str, Any]) -> None:
        brac = state["brac_optimizers"]
        self.actor_optimizer.load_state_dict(brac["actor"])
        self.behaviour_optimizer.load_state_dict(brac["behaviour"])
        self.alpha_optimizer.load_state_dict(brac["alpha"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        for name, optimizer_state in state["objective_optimizers"].items():
            self.objective_optimizers[name].load_state_dict(optimizer_state)

    def state(self) -> dict[str, Any]:
        return {
            "identity": self.identity,
            "iteration": self.iteration,
            "encoder": self.encoder.state_dict(),
            "brac": self.brac.state_dict(),
            **self.optimizer_states(),
            "numpy_rng": self.rng.bit_generator.state,
            "torch_rng": self.noise.state()[0],
            "loss_rows": self.loss_rows,
            "curve_rows": self.curve_rows,
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        self.encoder.load_state_dict(state["encoder"])
        self.brac.load_state_dict(state["brac"])
        self.load_optimizer_states(state)
        self.rng.bit_generator.state = state["numpy_rng"]
        self.noise.load_state([state["torch_rng"]])
        self.iteration = state["iteration"]
        self.loss_rows, self.curve_rows = list(state["loss_rows"]), list(state["curve_rows"])

    def save_checkpoint(self) -> None:
        """Write the checkpoint, keeping the last good one before it as `PREVIOUS_CHECKPOINT_NAME`, so that a
        checkpoint damaged after it was written (a truncated copy, a bad disk) costs one interval, not the run.

        The sealed bytes go to a temporary file that is read back and compared first; only then is the current
        `CHECKPOINT_NAME` rotated, and only if it is the one this trainer wrote or loaded, byte for byte (else
        it is damaged or not this run's, and is replaced while the previous checkpoint stays)."""
        buffer = io.BytesIO()
        torch.save(_unshared(self.state()), buffer)
        data = seal_checkpoint(buffer.getvalue())
        path = self.run_dir / CHECKPOINT_NAME
        staged = self.run_dir / f".{CHECKPOINT_NAME}.staged.tmp"  # removed by `remove_interrupted_writes`
        atomic_write_bytes(staged, data)
        try:
            if staged.read_bytes() != data:
                raise DataIntegrityError(f"{staged}: a checkpoint read back differs from what was written (a "
                                         "failing disk?); the last checkpoint is kept")
            if path.exists() and _sha256(path.read_bytes()) == self._checkpoint_sha256:
                os.replace(path, self.run_dir / PREVIOUS_CHECKPOINT_NAME)
            os.replace(staged, path)
        finally:
            staged.unlink(missing_ok=True)
        self._checkpoint_sha256 = _sha256(data)
        self.write_logs()

    def read_checkpoint(self, log: Callable[[str], None] = print,
                        otherwise: str = "starting this run from scratch") -> dict[str, Any] | None:
        """The newest intact checkpoint of the run directory if it belongs to this run (same identity), else
        None. Each checkpoint passed over is reported in one line that says what comes instead: the previous
        checkpoint, or ``otherwise``."""
        if self.run_dir.exists():
            remove_interrupted_writes(self.run_dir)
        names = (CHECKPOINT_NAME, PREVIOUS_CHECKPOINT_NAME)
        for index, name in enumerate(names):
            path = self.run_dir / name
            if not path.exists():
                continue
            later = [n for n in names[index + 1:] if (self.run_dir / n).exists()]
            fallback = f"falling back to {later[0]}" if later else otherwise
            data = path.read_bytes()
            try:
                archive = unseal_checkpoint(data)
            except ValueError as exc:
                log(f"{path}: unreadable checkpoint ({exc}); {fallback}")
                continue
            try:
                state = torch.load(io.BytesIO(archive), weights_only=False, map_location=self.config.device)
                if not isinstance(state, dict) or "identity" not in state:
                    raise ValueError("not a checkpoint of this suite")
            except Exception as exc:  # torch raises many types for a damaged file; each means "unreadable"
                detail = (str(exc).splitlines() or [""])[0][:80]
                log(f"{path}: unreadable checkpoint ({type(exc).__name__}: {detail}); {fallback}")
                continue
            if state["identity"] != self.identity:
                log(f"{path}: made by a different configuration; {otherwise}")
                return None
            if name == CHECKPOINT_NAME:
                self._checkpoint_sha256 = _sha256(data)
            self.checkpoint_source = path
            return state
        return None

    def try_resume(self, log: Callable[[str], None] = print) -> bool:
        """Load the run directory's checkpoint if it belongs to this run; return whether it did."""
        state = self.read_checkpoint(log)
        if state is None:
            return False
        self.load_state(state)
        log(f"{self.checkpoint_source}: resuming at iteration {self.iteration} of {self.total_iterations}")
        return True

    def restore_files(self) -> list[str]:
        """Rewrite the trainer's files of a finished run from the state in memory: `CHECKPOINT_NAME` unless it is
        the one this trainer last wrote or loaded, `RUN_NAME`, `LOSSES_NAME` and `CURVE_NAME`. Returns the
        names of those whose bytes changed (they were damaged or missing); an intact run changes none."""
        before = {name: _bytes_or_none(self.run_dir / name) for name in (RUN_NAME, LOSSES_NAME, CURVE_NAME)}
        restored = []
        checkpoint = self.run_dir / CHECKPOINT_NAME
        if _sha256(_bytes_or_none(checkpoint) or b"") != self._checkpoint_sha256:
            self.save_checkpoint()
            restored.append(CHECKPOINT_NAME)
        self.write_logs()
        self.write_run_record()
        return restored + [name for name, data in before.items() if (self.run_dir / name).read_bytes() != data]

    def write_logs(self) -> None:
        """Write the loss log and the learning curve from the rows so far (at every checkpoint)."""
        atomic_write_text(self.run_dir / LOSSES_NAME, csv_text(["iteration", "phase", "loss", "value"],
                                                           self.loss_rows))
        atomic_write_text(self.run_dir / CURVE_NAME, csv_text(["step", "set", "task_id", "episode", "return", "length"],
                                                          self.curve_rows))

    def write_run_record(self) -> None:
        atomic_write_text(self.run_dir / RUN_NAME, json.dumps(
            {"identity": self.identity, "iterations": self.total_iterations,
             "phases": [asdict(s) for s in self.schedule]}, indent=1, sort_keys=True) + "\n")

    # -------------------------------------------------------------------------------------------- the loop
    def pretrain_only(self) -> TaskEncoder:
        """Run only the pretraining phases (the generator objectives, then `Phase.ENCODER`) with this run's own
        meta-batches, optimisers and noise, write nothing to the run directory, and return the encoder in eval
        mode: how `benchmark.pipeline.identifiability` scores a method's code as its runs pretrain it."""
        for span in self.schedule:
            if not span.pretraining:
                break
            self._set_trainable(span)
            for _ in range(span.start, span.stop):
                self._pretrain_step(span.name)
        self.encoder.eval()
        return self.encoder

    def train(self, on_iteration: Callable[[int], None] | None = None) -> None:
        """Run (or finish) every phase; checkpoint periodically and at each phase end."""
        meta = self.schedule[-1]
        while self.iteration < self.total_iterations:
            span = self.phase_at(self.iteration)
            self._set_trainable(span)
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
        self.write_run_record()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _bytes_or_none(path: Path) -> bytes | None:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        return None


def _flat(x: Tensor) -> Tensor:
    """``[T, N, ...] -> [T * N, ...]``: a meta-batch as one flat batch for BRAC."""
    return x.reshape(x.shape[0] * x.shape[1], *x.shape[2:])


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
