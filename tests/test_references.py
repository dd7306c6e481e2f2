"""The reference policies (task-blind, oracle), the plumbing of the true factors, and test contexts."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmark.data.store import TaskDataset
from benchmark.learning.evaluation import context_trajectories
from benchmark.learning.meta_batches import MultiTaskData
from benchmark.learning.references import ORACLE_CODE_DIM, FactorTransitionBatch
from benchmark.learning.registry import METHODS, MethodSpec, build_encoder, reference_names
from benchmark.tasks.families import get_family
from benchmark.tasks.manifest import make_task


def dataset(task, episode_lengths, obs_dim=11, act_dim=3) -> TaskDataset:
    """Synthetic data of ``task``: one trajectory per entry of ``episode_lengths``."""
    n = sum(episode_lengths)
    episode = np.repeat(np.arange(len(episode_lengths), dtype=np.int32), episode_lengths)
    ends = np.cumsum(episode_lengths) - 1
    truncated = np.zeros(n, bool)
    truncated[ends] = True
    arrays = {"obs": np.arange(n * obs_dim, dtype=np.float32).reshape(n, obs_dim),
              "actions": np.zeros((n, act_dim), np.float32), "rewards": np.zeros(n, np.float32),
              "next_obs": np.zeros((n, obs_dim), np.float32), "terminated": np.zeros(n, bool),
              "truncated": truncated, "episode": episode}
    return TaskDataset(task=task, arrays=arrays)


def hopper_task(index: int, **factors: float):
    return make_task("hopper-params", "train", index, {**get_family("hopper-params").defaults(), **factors})


def test_references_are_registered_apart_from_the_methods():
    assert reference_names() == ("task-blind", "oracle")
    assert [n for n, s in METHODS.items() if s.privileged] == ["oracle"]
    with pytest.raises(ValueError, match="only a reference policy"):
        MethodSpec("leaky", "Leaky", "benchmark.learning.references:ReferenceConfig",
                   "benchmark.learning.references:Oracle", privileged=True)


def test_only_factor_data_carries_the_factors_and_they_are_normalised():
    mass = get_family("hopper-params").factor("mass")
    low, high = mass.train.low, mass.train.high
    tasks = [hopper_task(0, mass=low), hopper_task(1, mass=1.0), hopper_task(2, mass=high)]
    datasets = [dataset(t, [5, 5]) for t in tasks]
    rng = np.random.default_rng(0)
    plain = MultiTaskData(datasets).sample(rng, np.array([0, 2]), 4).transitions
    assert not isinstance(plain, FactorTransitionBatch) and not hasattr(plain, "factors")

    batch = MultiTaskData(datasets, task_factors=True).sample(rng, np.array([0, 1, 2, 2]), 4).transitions
    assert isinstance(batch, FactorTransitionBatch)
    # mass is the first hopper factor; the others are at their default, the middle of the log range.
    np.testing.assert_allclose(batch.factors[:, 0].numpy(), [-1.0, 0.0, 1.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(batch.factors[:, 1:].numpy(), 0.0, atol=1e-6)


def test_oracle_code_is_the_padded_factors_and_task_blind_is_constant():
    tasks = [hopper_task(0, mass=1.5 ** -2, friction=1.5), hopper_task(1, damping=1.3 ** 2)]
    data = MultiTaskData([dataset(t, [6]) for t in tasks], task_factors=True)
    context = data.sample(np.random.default_rng(1), np.array([0, 1]), 6).transitions
    oracle = build_encoder("oracle", 11, 3)
    code = oracle.encode(context)
    assert code.z.shape == (2, ORACLE_CODE_DIM) and code.mean.shape == (2, 6, ORACLE_CODE_DIM)
    torch.testing.assert_close(code.z, context.factors)  # hopper has exactly 4 factors: no padding here
    assert list(oracle.parameters()) == [] and oracle.objectives() == ()

    blind = build_encoder("task-blind", 11, 3)
    z = blind.encode(context).z
    assert z.shape == (2, 1) and bool((z == 0).all())
    with pytest.raises(TypeError, match="true task factors"):
        oracle.encode(MultiTaskData([dataset(t, [6]) for t in tasks]).sample(
            np.random.default_rng(1), np.array([0]), 6).transitions)


def test_oracle_pads_a_three_factor_family():
    task = make_task("halfcheetah-vel", "train", 0, get_family("halfcheetah-vel").defaults())
    data = MultiTaskData([dataset(task, [4], obs_dim=17, act_dim=6)], task_factors=True)
    z = build_encoder("oracle", 17, 6).encode(data.trajectory(0, 0)).z
    assert z.shape == (1, ORACLE_CODE_DIM) and float(z[0, 3]) == 0.0


@pytest.mark.parametrize("lengths,min_length", [([10, 20, 200, 15], 64), ([200, 200], 64), ([5, 5, 5], 64)])
def test_test_contexts_join_whole_trajectories_up_to_the_minimum(lengths, min_length):
    lengths = np.array(lengths)
    for seed in range(20):
        chosen = context_trajectories(lengths, min_length, np.random.default_rng(seed))
        assert len(set(chosen)) == len(chosen)
        total = lengths[chosen].sum()
        if lengths.sum() < min_length:
            assert sorted(chosen) == list(range(len(lengths)))  # everything there is
        else:
            assert total >= min_length and lengths[chosen[:-1]].sum() < min_length  # no more than needed


def test_joined_context_holds_the_chosen_trajectories_in_order():
    data = MultiTaskData([dataset(hopper_task(0), [3, 4, 5])])
    context = data.joined_trajectories(0, [2, 0])
    stored = data.obs.numpy()
    assert context.obs.shape == (1, 8, 11)
    np.testing.assert_array_equal(context.obs[0].numpy(), np.concatenate([stored[7:12], stored[0:3]]))
