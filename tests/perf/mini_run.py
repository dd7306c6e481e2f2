"""One whole run of a method at the mini profile's sizes, on synthetic data of the mini store's shapes, timed by
phase; run as a script so that each run is its own process (the allocator's settings are per process).

    python tests/perf/mini_run.py focal            # the suite as it is
    python tests/perf/mini_run.py focal --before   # without the step's speed-ups: the C allocator's own
                                                   # settings (CATAL_BENCH_MALLOC=default) and Adam tensor by
                                                   # tensor

Prints one JSON line: seconds per phase (encoder pretraining, behaviour cloning, BRAC meta-training without
its evaluations, the curve evaluations, checkpoints), updates per second of each phase, and the sha256 of the
final weights, which must not depend on ``--before``. `test_bench_mini_run.py` times these processes with
pytest-benchmark; `tests/test_allocator.py` checks the digest at a few steps.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

PERF = Path(__file__).resolve().parent
sys.path[:0] = [str(PERF.parent.parent), str(PERF)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("method")
    parser.add_argument("--before", action="store_true", help="without the speed-ups (module docstring)")
    parser.add_argument("--scale", type=float, default=1.0, help="every phase's steps times this (tests: 0.01)")
    args = parser.parse_args()
    if args.before:
        os.environ["CATAL_BENCH_MALLOC"] = "default"

    from benchmark.common.allocator import tune_allocator

    tune_allocator()  # as `python -m benchmark` does before its first tensor
    import numpy as np
    import torch

    from benchmark.data.store import TaskDataset
    from benchmark.learning.brac import BRAC
    from benchmark.learning.meta_batches import MultiTaskData
    from benchmark.learning.registry import METHODS, build_encoder, parse_method_config
    from benchmark.learning.training import MetaTrainer
    from benchmark.pipeline.config import load_params
    from benchmark.tasks.families import HORIZON, get_family
    from benchmark.tasks.manifest import make_task

    torch.set_num_threads(1)
    profile = load_params(PERF.parent.parent / "params.yaml").selected("mini")
    config = profile.metatrain
    scale = {name: max(1, round(getattr(config, name) * args.scale))
             for name in ("pretrain_steps", "behaviour_steps", "meta_steps", "eval_every", "checkpoint_every")}
    config = dataclasses.replace(config, **scale)
    family = get_family("halfcheetah-vel")
    rng = np.random.default_rng(0)
    obs_dim, act_dim, transitions = 17, 6, profile.collect.n_trajectories * HORIZON

    def dataset(set_name: str, index: int) -> TaskDataset:
        """A task's data at the mini store's size (values random: speed does not depend on them)."""
        truncated = np.zeros(transitions, dtype=bool)
        truncated[HORIZON - 1::HORIZON] = True
        factors = {**family.defaults(), "velocity": 0.5 + 0.25 * index}
        return TaskDataset(make_task(family.name, set_name, index, factors), {
            "obs": rng.normal(size=(transitions, obs_dim)).astype(np.float32),
            "actions": rng.uniform(-1, 1, (transitions, act_dim)).astype(np.float32),
            "rewards": rng.normal(size=transitions).astype(np.float32),
            "next_obs": rng.normal(size=(transitions, obs_dim)).astype(np.float32),
            "terminated": np.zeros(transitions, dtype=bool), "truncated": truncated,
            "episode": np.repeat(np.arange(transitions // HORIZON, dtype=np.int32), HORIZON)})

    privileged = METHODS[args.method].privileged  # the oracle reads the true factors, as the pipeline gives them
    train = MultiTaskData([dataset("train", i) for i in range(profile.splits.n_train)], task_factors=privileged)
    tests = MultiTaskData([dataset(s, i) for s, n in (("recombination", profile.splits.n_recombination),
                                                       ("id", profile.splits.n_id), ("ood", profile.splits.n_ood))
                           for i in range(n)], task_factors=privileged)
    torch.manual_seed(0)
    method_config = parse_method_config(args.method, profile.method_configs.get(args.method), family=family.name)
    encoder = build_encoder(args.method, obs_dim, act_dim, method_config)
    brac = BRAC(obs_dim, act_dim, encoder.policy_input_dim, train.n_tasks, config.brac)
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = MetaTrainer(encoder, brac, train, tests, config, seed=0,
                              noise_generator=torch.Generator().manual_seed(0), eval_seed=1, run_dir=run_dir,
                              identity={"bench": args.method})
        if args.before:
            for optimizer in trainer.optimizers().values():
                optimizer.foreach = False
        spent = {"evaluation": 0.0, "checkpoints": 0.0}

        def timed(name: str, function):
            def call(*a, **k):
                start = time.perf_counter()
                try:
                    return function(*a, **k)
                finally:
                    spent[name] += time.perf_counter() - start
            return call

        trainer._evaluate_curve = timed("evaluation", trainer._evaluate_curve)
        trainer.save_checkpoint = timed("checkpoints", trainer.save_checkpoint)
        stamps = [time.perf_counter()]
        started = stamps[0]
        trainer.train(on_iteration=lambda _: stamps.append(time.perf_counter()))
        total = time.perf_counter() - started
    phases, steps = {}, {}
    for span in trainer.schedule:
        seconds = stamps[span.stop] - stamps[span.start]
        phases[span.name] = phases.get(span.name, 0.0) + seconds
        steps[span.name] = steps.get(span.name, 0) + span.stop - span.start
    # The curve evaluations and checkpoints run inside the phases' iterations: report them on their own.
    phases["meta"] -= spent["evaluation"]
    phases = {**{k: v for k, v in phases.items()}, **spent}
    digest = hashlib.sha256(b"".join(t.detach().numpy().tobytes() for t in
                                     (*trainer.encoder.state_dict().values(), *trainer.brac.state_dict().values())))
    print(json.dumps({"method": args.method, "before": args.before, "total_s": total, "phase_s": phases,
                      "updates_per_s": {k: steps[k] / phases[k] for k in steps if phases[k] > 0},
                      "weights_sha256": digest.hexdigest()}, sort_keys=True))


if __name__ == "__main__":
    main()
