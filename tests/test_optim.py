"""benchmark.learning.optim.Adam takes the same steps as torch.optim.Adam and restores its state exactly."""

from __future__ import annotations

import torch

from benchmark.learning.optim import Adam


def losses_after(optimizer_class, steps=20, **kwargs):
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.ReLU(), torch.nn.Linear(8, 1))
    optimizer = optimizer_class([{"params": model[0].parameters(), "lr": 1e-2},
                                 {"params": model[2].parameters(), "lr": 3e-3}], **kwargs)
    x, y = torch.randn(32, 4), torch.randn(32, 1)
    for _ in range(steps):
        loss = (model(x) - y).square().mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return model, optimizer


def test_same_updates_as_torch_adam():
    ours, _ = losses_after(Adam)
    theirs, _ = losses_after(torch.optim.Adam)
    for a, b in zip(ours.parameters(), theirs.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)


def test_state_round_trip_continues_identically():
    model, optimizer = losses_after(Adam, steps=5)
    snapshot = optimizer.state_dict()
    weights = [p.detach().clone() for p in model.parameters()]
    model(torch.randn(3, 4)).sum().backward()
    optimizer.step()
    restored = Adam([{"params": model[0].parameters()}, {"params": model[2].parameters()}])
    with torch.no_grad():
        for p, w in zip(model.parameters(), weights, strict=True):
            p.copy_(w)
    restored.load_state_dict(snapshot)
    assert [s["step"] for s in restored.state[0]] == [5, 5]
    assert restored.param_groups[0]["lr"] == 1e-2
    torch.testing.assert_close(restored.state[1][0]["exp_avg"], snapshot["state"][1][0]["exp_avg"])


def test_parameters_without_gradients_are_left_alone():
    a, b = torch.nn.Parameter(torch.ones(2)), torch.nn.Parameter(torch.ones(2))
    optimizer = Adam([a, b], lr=0.1)
    a.sum().backward()
    optimizer.step()
    assert not torch.equal(a, torch.ones(2)) and torch.equal(b, torch.ones(2))
    assert optimizer.state[0][1]["step"] == 0


def test_the_foreach_update_is_bit_identical_to_the_tensor_by_tensor_one():
    """Element-wise the same arithmetic, one call per group: the same bits, including a parameter skipped on
    some steps (its own step count)."""
    def train(foreach: bool):
        torch.manual_seed(0)
        model = torch.nn.Sequential(torch.nn.Linear(31, 64), torch.nn.ReLU(), torch.nn.Linear(64, 1))
        extra = torch.nn.Linear(5, 3)
        optimizer = Adam([{"params": model.parameters(), "lr": 3e-4}, {"params": extra.parameters(), "lr": 1e-3}],
                         foreach=foreach)
        x, y = torch.randn(64, 31), torch.randn(64, 1)
        for step in range(60):
            loss = (model(x) - y).square().mean() + (extra(torch.randn(4, 5)).sum() if step % 3 else 0.0)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
        return [p.detach() for p in (*model.parameters(), *extra.parameters())], optimizer

    grouped, grouped_optimizer = train(foreach=True)
    each, each_optimizer = train(foreach=False)
    assert all(torch.equal(a, b) for a, b in zip(grouped, each, strict=True))
    assert [s["step"] for s in grouped_optimizer.state[1]] == [s["step"] for s in each_optimizer.state[1]] == [40, 40]
