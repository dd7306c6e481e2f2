"""Does CATAL's pretrained code carry its training tasks? Measured on the training tasks alone (issue 16).

Pretrains a CATAL-family encoder exactly as a run of the profile does (`benchmark.pipeline.runs.build_trainer`,
`MetaTrainer.pretrain_only`), with config overrides given as JSON, then measures on the family's
**training** tasks (never a test or probe set, so nothing here can tune the method to them):

- per latent dimension, the spread of mu(x, y) between tasks and within a task, and the mean posterior std;
- the context-predictive gain: L_recon (nats per transition) of 256 transitions of a task decoded from the
  code of a 64-transition context of *another* training task, minus that from a context of the *same*
  task. It is what the code knows about the task that the decoder can use; 0 means it knows nothing.

One JSON line per (variant, seed). The data must have been collected (``results/<profile>/datasets``).

    python tools/catal_code_probe.py halfcheetah-vel --variant '{}' --variant '{"lambda_indep": 5}'
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time

import numpy as np
import torch

from benchmark.common import seeding
from benchmark.learning.registry import parse_method_config
from benchmark.pipeline import identifiability
from benchmark.pipeline.config import load_params
from benchmark.pipeline.runs import build_trainer
from benchmark.tasks.manifest import read_manifest
from catal.decoder import reconstruction_loss


def _rounded(values: torch.Tensor, digits: int = 4) -> list[float]:
    return [round(float(v), digits) for v in values]


def probe(family: str, method: str, overrides: dict[str, object], seed: int, profile_name: str,
          pretrain_steps: int | None) -> dict[str, object]:
    params = load_params("params.yaml")
    profile = params.profiles[profile_name]
    if pretrain_steps is not None:
        profile = dataclasses.replace(profile, metatrain=dataclasses.replace(profile.metatrain,
                                                                             pretrain_steps=pretrain_steps))
    tasks = read_manifest(f"results/{profile_name}/tasks/{family}.csv")
    config = parse_method_config(method, overrides, where="--variant", family=family)
    started = time.time()
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = build_trainer(method, config, tasks, f"results/{profile_name}/datasets/{family}",
                                profile.metatrain, profile.seed, seed, run_dir, ["id"])
        encoder = trainer.pretrain_only()
    data = trainer.train_data
    rng = seeding.rng(seed, "catal-code-probe")
    rows = np.arange(data.n_tasks)
    with torch.no_grad():
        spread = encoder.encode(data.sample(rng, rows, 256).transitions)
        between, within = identifiability.latent_spreads(spread.mean.cpu())
        codes = encoder.encode(data.sample(rng, rows, 64).transitions).z
        target = data.sample(rng, rows, 256).transitions

        def nll(task_codes: torch.Tensor) -> float:
            z = task_codes[:, None, :].expand(-1, target.obs.shape[1], -1)
            return float(reconstruction_loss(encoder.decoder, target.obs, target.actions, target.rewards,
                                             target.next_obs, z))

        own = nll(codes)
        other = float(np.mean([nll(codes.roll(k, dims=0)) for k in range(1, data.n_tasks)]))
    return {"family": family, "method": method, "variant": overrides, "seed": seed,
            "pretrain_steps": profile.metatrain.pretrain_steps, "gain": round(other - own, 4),
            "nll_own": round(own, 4), "between": _rounded(between), "within": _rounded(within),
            "ratio": _rounded(between / within.clamp_min(1e-12), 2),
            "posterior_std": _rounded(spread.std.mean(dim=(0, 1)), 3),
            "seconds": round(time.time() - started)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("family")
    parser.add_argument("--method", default="catal", help="a CATAL-family method (it needs CATAL's decoder)")
    parser.add_argument("--variant", action="append", type=json.loads, default=None, metavar="JSON",
                        help="config overrides of one variant, e.g. '{\"lambda_kl\": 0}'; repeatable "
                             "(default: {})")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--profile", default="mini")
    parser.add_argument("--pretrain-steps", type=int, default=None, help="default: the profile's")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for overrides in args.variant or [{}]:
        for seed in range(args.seeds):
            row = probe(args.family, args.method, overrides, seed, args.profile, args.pretrain_steps)
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
