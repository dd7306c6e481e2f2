"""pytest-benchmark cases for SAC: the batched update against the matmul peak, and the collector's env steps/s.

Run with ``.venv/bin/python -m pytest tests/perf/test_bench_sac.py --benchmark-only`` (addopts skip
benchmarks otherwise). Sizes are the protocol's SAC (docs/protocol.md): 2x256 networks, batch 256, HalfCheetah's 17-d observations
and 6-d actions; K agents stacked in one `BatchedSAC`; one torch thread (one core).

extra_info of each update case: ``updates_per_s`` (batched updates, each of K agents), ``flop_per_update``
(matmul FLOP of one batched update, counted analytically by `update_matmul_flop`), ``fraction_of_peak``
(achieved matmul FLOP/s over the session's `matmul_peak`) and ``fraction_of_peak_now`` (over a peak measured
right after the case, which follows the machine's drift). Collector cases report ``env_steps_per_s_per_core``.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence

import pytest
import torch

from benchmark.data.config import SACConfig
from benchmark.data.sac import BatchedSAC
from benchmark.data.sac_training import train_sac
from benchmark.tasks.families import get_family
from benchmark.tasks.manifest import make_task

OBS_DIM, ACT_DIM = 17, 6
CONFIG = SACConfig(hidden_sizes=(256, 256), batch_size=256)
AGENTS = [1, 4, 8, 16]


@pytest.fixture(scope="module", autouse=True)
def one_thread() -> Iterator[None]:
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def update_matmul_flop(obs_dim: int, act_dim: int, hidden: Sequence[int], batch: int) -> int:
    """Matmul FLOP of one SAC update of one agent (2 per multiply-add; bias, activations and Adam not counted).

    A layer ``in -> out`` on ``batch`` rows costs ``F = 2 batch in out`` forward; backward costs ``F`` for the
    weight gradient and ``F`` for the input gradient, the latter only where the input needs one (not the
    first layer of a network fed with data). Per update:
      critic target: actor forward on s' + 2 target-Q forwards;
      critic step:   2 Q forwards + backward (weight grads; input grads from layer 2 on);
      actor step:    actor forward + backward (weight grads; input grads from layer 2 on) + 2 Q forwards and
                     their input gradients through every layer down to the action (the critics' weight
                     gradients are not computed: their weights are detached there).
    """
    def layer_sizes(sizes: Sequence[int]) -> list[tuple[int, int]]:
        return list(zip(sizes[:-1], sizes[1:]))

    def flop(layers: Sequence[tuple[int, int]]) -> int:
        return sum(2 * batch * i * o for i, o in layers)

    actor = layer_sizes((obs_dim, *hidden, 2 * act_dim))
    critic = layer_sizes((obs_dim + act_dim, *hidden, 1))
    target = flop(actor) + 2 * flop(critic)
    critic_step = 2 * (flop(critic) + flop(critic) + flop(critic[1:]))
    actor_step = flop(actor) + flop(actor) + flop(actor[1:]) + 2 * (flop(critic) + flop(critic))
    return target + critic_step + actor_step


def random_batch(k: int, b: int, device: str = "cpu") -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(0)
    batch = (torch.randn(k, b, OBS_DIM, generator=g), torch.rand(k, b, ACT_DIM, generator=g) * 2 - 1,
             torch.randn(k, b, generator=g), torch.randn(k, b, OBS_DIM, generator=g), torch.zeros(k, b))
    return tuple(t.to(device) for t in batch)


@pytest.mark.parametrize("n_agents", AGENTS)
def test_batched_sac_update(benchmark, matmul_peak: float, matmul_peak_meter, bench_device: str,
                            n_agents: int) -> None:
    agent = BatchedSAC(OBS_DIM, ACT_DIM, list(range(n_agents)), CONFIG, device=bench_device)
    batch = random_batch(n_agents, CONFIG.batch_size, bench_device)

    def update() -> None:
        agent.update(*batch)
        if bench_device.startswith("cuda"):  # time the kernels, not their launch
            torch.cuda.synchronize()

    benchmark.group = "sac-update"
    rounds = max(10, 160 // n_agents)
    benchmark.pedantic(update, rounds=rounds, warmup_rounds=3, iterations=1)
    peak_now = matmul_peak_meter()
    seconds = benchmark.stats.stats.median
    flop = n_agents * update_matmul_flop(OBS_DIM, ACT_DIM, CONFIG.hidden_sizes, CONFIG.batch_size)
    benchmark.extra_info.update({
        "n_agents": n_agents,
        "device": bench_device,
        "updates_per_s": 1.0 / seconds,
        "agent_updates_per_s": n_agents / seconds,
        "flop_per_update": flop,
        "matmul_peak": matmul_peak,
        "matmul_peak_now": peak_now,
        "fraction_of_peak": flop / seconds / matmul_peak,
        "fraction_of_peak_now": flop / seconds / peak_now,
    })


@pytest.mark.parametrize("n_agents", AGENTS)
def test_collector_env_steps_per_core(benchmark, bench_device: str, n_agents: int) -> None:
    family = get_family("halfcheetah-vel")
    tasks = [make_task(family.name, "train", i, {**family.defaults(), "velocity": 0.5 + 0.1 * i})
             for i in range(n_agents)]
    warmup, measured = 300, 200  # on_step marks every 100 steps; the first update runs at step 300
    marks: dict[int, float] = {}

    def collect() -> None:
        train_sac(tasks, CONFIG, warmup + measured, warmup, seeds=list(range(n_agents)),
                  on_step=lambda steps: marks.__setitem__(steps, time.perf_counter()), device=bench_device)

    benchmark.group = "sac-collector"
    benchmark.pedantic(collect, rounds=1, iterations=1)
    seconds = marks[warmup + measured] - marks[warmup]
    benchmark.extra_info.update({
        "n_agents": n_agents,
        "device": bench_device,
        "steps_after_warmup": measured,
        # One process with one torch thread: the rate is per core.
        "env_steps_per_s_per_core": n_agents * measured / seconds,
    })
