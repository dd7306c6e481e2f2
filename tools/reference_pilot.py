"""Pilot of the two reference policies on one family: does the family need task inference at a small size?

Method-independent evidence for protocol choices (docs/protocol.md, "Reference policies"): collects a small
shared-collector dataset for a reduced split, then trains `task-blind` and `oracle` on the suite's BRAC for
three seeds and prints their test scores beside the random, zero-action and offline-data returns. No method
under test runs, so nothing here can tune the benchmark to a method.

    python tools/reference_pilot.py hopper-params --env-kwargs healthy_reward=0 terminate_when_unhealthy=false
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from benchmark.data.collect import collect
from benchmark.data.config import CollectConfig, SACConfig
from benchmark.learning.config import BRACConfig, MetaTrainConfig
from benchmark.learning.registry import parse_method_config
from benchmark.pipeline.runs import build_trainer, evaluate_run
from benchmark.tasks import families
from benchmark.tasks.config import SplitConfig
from benchmark.tasks.rollout import fixed_policy_rollouts
from benchmark.tasks.splits import build_family_tasks


def _value(text: str) -> object:
    return json.loads(text) if text not in ("true", "false") else text == "true"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("family")
    parser.add_argument("--sac-steps", type=int, default=3000, help="environment steps per task")
    parser.add_argument("--updates-per-step", type=int, default=4, help="shared SAC updates per step")
    parser.add_argument("--meta-steps", type=int, default=1500, help="BRAC iterations")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE",
                        help="override the family's environment keyword arguments (a candidate protocol)")
    parser.add_argument("--out", default="/tmp/reference-pilot", help="scratch directory")
    args = parser.parse_args()

    spec = families.FAMILIES[args.family]
    overrides = {k: _value(v) for k, v in (item.split("=", 1) for item in args.env_kwargs)}
    if overrides:  # a candidate protocol, for this process only
        spec = dataclasses.replace(spec, env_kwargs={**spec.env_kwargs, **overrides})
        families.FAMILIES[args.family] = spec
    tag = "-".join(f"{k}={v}" for k, v in sorted(overrides.items())) or "default"
    root = Path(args.out) / args.family / tag
    tasks = build_family_tasks(spec, SplitConfig(n_train=8, n_recombination=4, n_id=4, n_ood=4, probes={}), seed=0)
    train = [t for t in tasks if t.set == "train"]
    started = time.time()
    manifest = collect(tasks, CollectConfig(sac_steps=args.sac_steps, warmup_steps=500, n_trajectories=10, workers=1,
                                            collector="shared", shared_updates_per_step=args.updates_per_step,
                                            sac=SACConfig(hidden_sizes=(128, 128), batch_size=128)),
                       seed=0, store=root / "store", log=lambda _: None)
    data = np.mean([manifest["tasks"][t.task_id]["mean_return"] for t in train])
    references = {policy: np.mean([r.episode_return for r in fixed_policy_rollouts(train, 0, 2, policy=policy)])
                  for policy in ("random", "zero")}
    print(f"{args.family} [{tag}]: data {data:.1f}, random {references['random']:.1f}, "
          f"zero action {references['zero']:.1f} (training tasks; collected in {time.time() - started:.0f} s)")
    config = MetaTrainConfig(pretrain_steps=0, behaviour_steps=500, meta_steps=args.meta_steps, meta_batch_tasks=8,
                             context_size=64, batch_per_task=32, eval_every=args.meta_steps, eval_episodes=2,
                             checkpoint_every=args.meta_steps, brac=BRACConfig(hidden_sizes=(128, 128)))
    for policy in ("task-blind", "oracle"):
        scores = []
        for seed in range(args.seeds):
            trainer = build_trainer(policy, parse_method_config(policy), tasks, root / "store", config, 0, seed,
                                    root / "runs" / policy / f"seed{seed}", ["id"])
            trainer.train()
            scores.append(np.mean([v["last"] for v in evaluate_run(trainer, tasks, root / "store").values()]))
        print(f"{args.family} [{tag}]: {policy} {np.mean(scores):.1f} ± {np.std(scores, ddof=1):.1f} over "
              f"{args.seeds} seeds (test tasks: {', '.join(f'{s:.1f}' for s in scores)})", flush=True)


if __name__ == "__main__":
    main()
