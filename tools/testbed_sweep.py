"""Train a method on the synthetic identifiability testbed under config variants, and say where each factor went.

For every (variant, seed): the pipeline's scores (Î AUROC, MIG, DCI-D, smallest z_l between / within ratio;
`benchmark.pipeline.identifiability.evaluate_encoder`) and, with ``--factor-map``, each latent dimension's
squared correlation with each true factor over held-out task codes, its between- and within-task spreads,
and Î's AUROC per factor on the gated dimension the scorer assigns it. The factors are used only to score,
after training, as in the pipeline. Select on seeds the pipeline does not publish (it publishes 0-2), so
that a choice made here is checked on seeds it was not made on (docs/protocol.md, "CATAL's readings").

    python tools/testbed_sweep.py --seeds 10,11,12 --variant '{}' --variant '{"lambda_cons": 20}' --factor-map
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch
from sklearn.metrics import roc_auc_score

from benchmark.analysis.disentanglement import squared_correlations
from benchmark.common.errors import ConfigError
from benchmark.learning import registry
from benchmark.learning.task_encoder import TaskEncoder
from benchmark.pipeline import identifiability as testbed_scores


def factor_map(encoder: TaskEncoder, testbed: testbed_scores.SyntheticTestbed,
               scores: testbed_scores.IdentifiabilityScores) -> str:
    """The per-dimension, per-factor table of one trained encoder (module docstring)."""
    codes, tasks = testbed_scores.held_out_codes(encoder, testbed)
    r2 = squared_correlations(codes, testbed.factors.numpy()[tasks])  # [latent dims, factors]
    lines = ["  dim  " + " ".join(f"r2(f{k})" for k in range(r2.shape[1])) + "  between  within"]
    lines += [f"  {d:>3}  " + " ".join(f"{v:>6.2f}" for v in r2[d]) + f"  {scores.between[d]:>7.3f}  {w:>6.3f}"
              for d, w in enumerate(scores.within)]
    if scores.indicated_dims:
        values, changed, assignment = testbed_scores.testbed_pair_indicators(encoder, testbed, codes)
        gated = np.asarray(scores.indicated_dims)[assignment]
        per_factor = [roc_auc_score(changed[:, k], values[:, k]) for k in range(values.shape[1])]
        lines.append("  gated dim assigned to each factor: " + " ".join(map(str, gated)))
        lines.append("  Î AUROC per factor: " + " ".join(f"{a:.3f}" for a in per_factor))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--method", default="catal")
    parser.add_argument("--seeds", default="10,11,12", help="comma-separated (default: seeds the pipeline does "
                                                               "not publish)")
    parser.add_argument("--variant", action="append", type=json.loads, default=None, metavar="JSON",
                        help="config overrides of one variant; repeatable (default: {})")
    parser.add_argument("--steps", type=int, default=testbed_scores.TestbedTraining.steps)
    parser.add_argument("--factor-map", action="store_true", help="print where each factor went")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    training = testbed_scores.TestbedTraining(steps=args.steps, log_every=0)
    testbed = testbed_scores.SyntheticTestbed()
    base = testbed_scores.config_for_testbed(args.method, training)
    configs = []
    for overrides in args.variant or [{}]:  # every variant checked before any training starts
        try:  # the suite's own config check: types, ranges, and the allowed fields named
            parsed = registry.parse_method_config(args.method, overrides, where="--variant")
        except ConfigError as exc:
            parser.error(str(exc))
        checked = {k: getattr(parsed, k) for k in overrides}
        configs.append((json.dumps(overrides), dataclasses.replace(base, **checked)))
    for variant, config in configs:
        rows = []
        for seed in seeds:
            started = time.time()
            encoder = testbed_scores.train_encoder(args.method, testbed, seed, training, config=config)
            scores = testbed_scores.evaluate_encoder(encoder, testbed)
            rows.append((scores.indicator_auroc, scores.mig, scores.min_spread_ratio()))
            print(f"{variant} seed {seed}: auroc {scores.indicator_auroc:.3f} mig {scores.mig:.3f} "
                  f"dci_d {scores.dci_d:.3f} zl_ratio {scores.min_spread_ratio():.2f} "
                  f"({time.time() - started:.0f} s)", flush=True)
            if args.factor_map:
                print(factor_map(encoder, testbed, scores), flush=True)
        auroc, mig, ratio = np.array(rows).T
        print(f"mean {variant}: auroc {np.mean(auroc):.3f} mig {np.mean(mig):.3f} "
              f"zl_ratio min {np.min(ratio):.2f}", flush=True)


if __name__ == "__main__":
    main()
