"""Speed of one BRAC update with context (smoke and paper batch sizes), of S stacked seeds' update (mini and
paper sizes, S = 1 / 3 / 5) and of one environment step per family.

Run with ``make bench``. The BRAC cases report updates per second (for stacked seeds: seed-updates, i.e. S per
step, on one core) and the fraction of the single-thread matmul peak measured in the same session
(`matmul_peak`), from an analytic count of the update's matmul FLOPs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from repo_paths import REPO

from benchmark.learning.brac import BRAC
from benchmark.learning.config import BRACConfig
from benchmark.learning.meta_batches import MultiTaskData
from benchmark.learning.registry import build_encoder, parse_method_config
from benchmark.learning.stacked_seeds import StackedSeedsTrainer
from benchmark.learning.training import MetaTrainer
from benchmark.pipeline.config import load_params
from benchmark.tasks.envs import make_env
from benchmark.tasks.families import FAMILIES, get_family
from benchmark.tasks.manifest import make_task

OBS_DIM, ACT_DIM, EPISODE = 17, 6, 200


def synthetic_data(n_tasks: int, n_transitions: int, device: str = "cpu") -> MultiTaskData:
    """Offline data of the right shapes: BRAC's speed does not depend on the values."""
    from benchmark.data.store import TaskDataset

    rng = np.random.default_rng(0)
    family = get_family("halfcheetah-vel")
    datasets = []
    for i in range(n_tasks):
        truncated = np.zeros(n_transitions, dtype=bool)
        truncated[EPISODE - 1::EPISODE] = True
        datasets.append(TaskDataset(make_task(family.name, "train", i, family.defaults()), {
            "obs": rng.normal(size=(n_transitions, OBS_DIM)).astype(np.float32),
            "actions": rng.uniform(-1, 1, (n_transitions, ACT_DIM)).astype(np.float32),
            "rewards": rng.normal(size=n_transitions).astype(np.float32),
            "next_obs": rng.normal(size=(n_transitions, OBS_DIM)).astype(np.float32),
            "terminated": np.zeros(n_transitions, dtype=bool), "truncated": truncated,
            "episode": np.repeat(np.arange(n_transitions // EPISODE, dtype=np.int32), EPISODE)}))
    return MultiTaskData(datasets, device)


def linear_flop(sizes, rows: int) -> int:
    """Forward matmul FLOPs of an MLP with layer widths ``sizes`` on ``rows`` inputs: 2 * rows * in * out."""
    return sum(2 * rows * a * b for a, b in zip(sizes[:-1], sizes[1:]))


def brac_update_flop(config: BRACConfig, z_dim: int, rows: int) -> int:
    """Matmul FLOPs of one BRAC meta-step (encoder forward excluded): backward = 2x forward where weights train.

    Critic: target actor + 2 target Qs forward, 2 Qs forward and backward. Actor: kl_samples x (actor forward
    and backward, behaviour forward, 2 Qs forward and input-backward).
    """
    h = list(config.hidden_sizes)
    q = linear_flop([OBS_DIM + ACT_DIM + z_dim, *h, 1], rows)
    actor = linear_flop([OBS_DIM + z_dim, *h, 2 * ACT_DIM], rows)
    behaviour = linear_flop([OBS_DIM + 16, *h, 2 * ACT_DIM], rows)
    critic_step = actor + 2 * q + 2 * 3 * q
    s = config.kl_samples
    actor_step = 3 * actor + s * (behaviour + 2 * 2 * q)
    return critic_step + actor_step




def catal_trainer(profile_name: str, data: MultiTaskData, seed: int, device: str = "cpu") -> MetaTrainer:
    """CATAL's trainer at a profile's sizes on synthetic data (on ``device``), its networks initialised from
    ``seed``."""
    profile = load_params(REPO / "params.yaml").selected(profile_name)
    torch.manual_seed(seed)
    encoder = build_encoder("catal", OBS_DIM, ACT_DIM, parse_method_config("catal", profile.method_configs.get("catal")))
    brac = BRAC(OBS_DIM, ACT_DIM, encoder.policy_input_dim, data.n_tasks, profile.metatrain.brac)
    config = dataclasses.replace(profile.metatrain, device=device)
    return MetaTrainer(encoder.to(device), brac.to(device), data, data, config, seed=seed,
                       noise_generator=torch.Generator(device).manual_seed(seed), eval_seed=1,
                       run_dir=f"unused{seed}", identity={"bench": profile_name, "seed_index": seed})


@pytest.mark.parametrize("profile_name", ["smoke", "paper"])
def test_brac_update_with_context(benchmark, matmul_peak: float, profile_name: str) -> None:
    torch.set_num_threads(1)
    trainer = catal_trainer(profile_name, synthetic_data(16, 2 * EPISODE), seed=0)
    config, encoder = trainer.config, trainer.encoder
    trainer._set_trainable(trainer.schedule[-1])
    benchmark.group = "brac-update"
    benchmark.pedantic(trainer._meta_step, rounds=30 if profile_name == "paper" else 200, warmup_rounds=3)
    seconds = benchmark.stats.stats.median
    rows = config.meta_batch_tasks * config.batch_per_task
    flop = brac_update_flop(config.brac, encoder.policy_input_dim, rows)
    benchmark.extra_info.update({
        "profile": profile_name, "batch": rows, "context": config.meta_batch_tasks * config.context_size,
        "hidden_sizes": list(config.brac.hidden_sizes), "updates_per_s": 1.0 / seconds,
        "flop_per_update": flop, "matmul_peak": matmul_peak, "fraction_of_peak": flop / seconds / matmul_peak,
    })


@pytest.mark.parametrize("profile_name", ["mini", "paper"])
@pytest.mark.parametrize("seeds", [0, 1, 3, 5], ids=["separate", "stacked-1", "stacked-3", "stacked-5"])
def test_stacked_seeds_update(benchmark, matmul_peak: float, bench_device: str, profile_name: str,
                              seeds: int) -> None:
    """One BRAC meta-step of CATAL for S stacked seeds (``seeds`` = 0: one ordinary, unstacked run), on
    ``--bench-device``."""
    torch.set_num_threads(1)
    data = synthetic_data(16, 2 * EPISODE, bench_device)
    members = [catal_trainer(profile_name, data, seed, bench_device) for seed in range(max(seeds, 1))]
    trainer = members[0] if seeds == 0 else StackedSeedsTrainer(members)
    trainer._set_trainable(trainer.schedule[-1])
    config = trainer.config
    benchmark.group = f"stacked-seeds-{profile_name}"
    def step() -> None:
        trainer._meta_step()
        if bench_device.startswith("cuda"):  # the kernels run asynchronously: time them, not their launch
            torch.cuda.synchronize()

    benchmark.pedantic(step, rounds=15 if profile_name == "paper" else 60, warmup_rounds=2)
    seconds = benchmark.stats.stats.median
    s = max(seeds, 1)
    flop = s * brac_update_flop(config.brac, trainer.encoder.policy_input_dim,
                                config.meta_batch_tasks * config.batch_per_task)
    benchmark.extra_info.update({
        "profile": profile_name, "device": bench_device, "stacked_seeds": seeds, "seed_updates_per_s_per_core": s / seconds,
        "flop_per_step": flop, "matmul_peak": matmul_peak, "fraction_of_peak": flop / seconds / matmul_peak,
    })


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_env_step(benchmark, family: str) -> None:
    env = make_env(make_task(family, "train", 0, get_family(family).defaults()))
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]
    state = {"i": 0}

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(actions[state["i"] % 1000])
        state["i"] += 1
        if terminated or truncated:
            env.reset(seed=state["i"])

    benchmark.group = "env-step"
    benchmark.pedantic(step, rounds=2000, warmup_rounds=50)
    benchmark.extra_info["steps_per_s"] = 1.0 / benchmark.stats.stats.median
