"""BRAC with policy regularisation: the one offline meta-learner every method is trained with.

Wu, Tucker & Nachum, "Behavior Regularized Offline Reinforcement Learning" (2019, arXiv:1911.11361), in the
form of the CATAL paper's Eq. 13 and docs/protocol.md ("Meta-training: BRAC"):

- twin Q networks Q_i(s, a, z) with Polyak-averaged targets (τ, γ);
- a tanh-Gaussian actor π(a | s, z);
- a behaviour policy π_β(a | s, task), fitted by maximum likelihood on the offline data before BRAC;
- the actor minimises ``E[α · KL(π ‖ π_β) − min_i Q_i(s, ã, z)]``, the KL estimated from actions sampled from π;
- α fixed (default) or learned by dual gradient descent towards a target divergence (option).

Here z is the *policy part* of a task code (`TaskEncoder.policy_input`); the trainer decides whether the
critic's gradient reaches the encoder. Every method of the suite shares this file, so only the task
representation differs between them, as the paper requires "for fair comparison".

Why π_β is conditioned on a task one-hot rather than on z: the datasets were collected by one SAC agent per
task, so the behaviour policy is per task; a one-hot of the training task recovers it exactly, whereas a z
from the method under test would make the regulariser itself depend on the representation being compared.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from benchmark.data.sac import squashed_gaussian_sample
from benchmark.learning import noise
from benchmark.learning.config import BRACConfig
from benchmark.learning.networks import mlp

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_ACTION_LIMIT = 1.0 - 1e-6
"""Dataset actions are clipped into the open interval before atanh, where tanh-Gaussian densities live."""


# --------------------------------------------------------------------------------------------------- losses


def squashed_gaussian_log_prob(mean: Tensor, log_std: Tensor, action: Tensor) -> Tensor:
    """``log π(a) = Σ_j [log N(atanh a_j; μ_j, σ_j) − log(1 − a_j²)]`` for given actions a in (−1, 1)."""
    action = action.clamp(-_ACTION_LIMIT, _ACTION_LIMIT)
    pre_tanh = torch.atanh(action)
    normal = -0.5 * ((pre_tanh - mean) / log_std.exp()).square() - log_std - _HALF_LOG_2PI
    return (normal - torch.log1p(-action.square())).sum(dim=-1)


def behaviour_cloning_loss(log_prob: Tensor) -> Tensor:
    """Maximum likelihood of the dataset's actions under π_β: ``−mean log π_β(a | s, task)``."""
    return -log_prob.mean()


def kl_estimate(policy_log_prob: Tensor, behaviour_log_prob: Tensor) -> Tensor:
    """``KL(π ‖ π_β)(s) ≈ mean_{ã ~ π(·|s)} [log π(ã|s) − log π_β(ã|s)]`` per state, over the sampled actions.

    Inputs ``[S, B]`` (S samples per state); output ``[B]``. Zero in expectation iff π = π_β.
    """
    return (policy_log_prob - behaviour_log_prob).mean(dim=0)


def critic_target(rewards: Tensor, terminated: Tensor, next_q: Tensor, gamma: float) -> Tensor:
    """``y = r + γ (1 − d) min_i Q'_i(s', a', z)``, a' ~ π(·|s', z): BRAC's policy-regularised (not
    value-penalised) target. next_q ``[2, B]``."""
    return rewards + gamma * (1.0 - terminated) * torch.minimum(next_q[0], next_q[1])


def critic_loss(q: Tensor, target: Tensor) -> Tensor:
    """``Σ_{i=1,2} mean_b (Q_i(s, a, z) − y)²`` (y carries no gradient)."""
    return (q - target).square().mean(dim=-1).sum()


def actor_loss(q_pi: Tensor, kl: Tensor, alpha: Tensor) -> Tensor:
    """Eq. 13: ``mean_b [α · KL(π ‖ π_β)(s) − min_i Q_i(s, ã, z)]``, ã ~ π(·|s, z) reparametrised."""
    return (alpha * kl - torch.minimum(q_pi[0], q_pi[1])).mean()


def alpha_loss(log_alpha: Tensor, kl: Tensor, target_divergence: float) -> Tensor:
    """Dual step on α: ``−log α · (mean KL − D_target)`` (detached KL): α grows while KL exceeds the target."""
    return -log_alpha * (kl.detach().mean() - target_divergence)


# ------------------------------------------------------------------------------------------------- networks


class TanhGaussianPolicy(nn.Module):
    """π(a | x) = tanh(N(μ(x), σ(x))), x = the concatenated inputs; log σ clamped to the config's bounds."""

    def __init__(self, in_dim: int, act_dim: int, hidden_sizes: tuple[int, ...], log_std_min: float,
                 log_std_max: float) -> None:
        super().__init__()
        self.net = mlp(in_dim, hidden_sizes, 2 * act_dim)
        self.act_dim, self.log_std_min, self.log_std_max = act_dim, log_std_min, log_std_max

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        mean, log_std = self.net(x).split(self.act_dim, dim=-1)
        return mean, log_std.clamp(self.log_std_min, self.log_std_max)

    def sample(self, x: Tensor, n_samples: int = 1) -> tuple[Tensor, Tensor]:
        """``n_samples`` reparametrised actions per input and their log-probabilities: ``[S, B, act]``, ``[S, B]``."""
        mean, log_std = self(x)
        eps = noise.randn((n_samples, *mean.shape), like=mean)
        return squashed_gaussian_sample(mean.expand_as(eps), log_std.expand_as(eps), eps)

    def log_prob(self, x: Tensor, action: Tensor) -> Tensor:
        return squashed_gaussian_log_prob(*self(x), action)

    def deterministic(self, x: Tensor) -> Tensor:
        return torch.tanh(self(x)[0])


class TwinQ(nn.Module):
    """Two independent Q networks on ``cat(s, a, z)``; returns ``[2, ...]``."""

    def __init__(self, in_dim: int, hidden_sizes: tuple[int, ...]) -> None:
        super().__init__()
        self.q1, self.q2 = mlp(in_dim, hidden_sizes, 1), mlp(in_dim, hidden_sizes, 1)

    def forward(self, x: Tensor, detach_weights: bool = False) -> Tensor:
        """``detach_weights``: the gradient reaches x only, not the weights (the actor's loss)."""
        if not detach_weights:
            return torch.stack((self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)))
        return torch.stack((_with_detached_weights(self.q1, x).squeeze(-1),
                            _with_detached_weights(self.q2, x).squeeze(-1)))


def _with_detached_weights(network: nn.Sequential, x: Tensor) -> Tensor:
    """``network(x)`` computed with its linear layers' weights detached (what nn.Linear computes, F.linear)."""
    for layer in network:
        x = F.linear(x, layer.weight.detach(), layer.bias.detach()) if isinstance(layer, nn.Linear) else layer(x)
    return x


# -------------------------------------------------------------------------------------------------- learner


class BRAC(nn.Module):
    """Actor, twin critics with targets, behaviour policy and (optionally) a dual α: networks and losses only.

    The optimisers belong to the trainer (`benchmark.learning.training`), which minimises these losses either on the
    networks themselves or, for stacked seeds, on stacked copies of their weights (`benchmark.learning.stacked_seeds`).

    Args:
        obs_dim, act_dim: sizes of s and a.
        z_dim: size of the policy part of the task code.
        n_tasks: number of training tasks (the behaviour policy's one-hot width).
        config: `BRACConfig`.
    """

    def __init__(self, obs_dim: int, act_dim: int, z_dim: int, n_tasks: int, config: BRACConfig) -> None:
        super().__init__()
        self.config, self.n_tasks = config, n_tasks
        hidden = tuple(config.hidden_sizes)
        self.actor = TanhGaussianPolicy(obs_dim + z_dim, act_dim, hidden, config.log_std_min, config.log_std_max)
        self.critic = TwinQ(obs_dim + act_dim + z_dim, hidden)
        self.critic_target = TwinQ(obs_dim + act_dim + z_dim, hidden)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.behaviour = TanhGaussianPolicy(obs_dim + n_tasks, act_dim, hidden, config.log_std_min,
                                            config.log_std_max)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(config.alpha) if config.alpha > 0 else 0.0),
                                      requires_grad=config.dual_alpha)

    @property
    def alpha(self) -> Tensor:
        return self.log_alpha.exp() if self.config.alpha > 0 else torch.zeros((), device=self.log_alpha.device)

    def behaviour_input(self, obs: Tensor, task_index: Tensor) -> Tensor:
        """``cat(s, one_hot(task))``, broadcasting the task over the transitions of each row ``[T, N, ...]``."""
        # A comparison, not F.one_hot: one_hot checks its input's range with a data-dependent read, which vmap
        # (stacked seeds) cannot batch.
        tasks = torch.arange(self.n_tasks, device=task_index.device)
        one_hot = (task_index[:, None] == tasks).to(obs.dtype)
        return torch.cat((obs, one_hot[:, None, :].expand(*obs.shape[:-1], self.n_tasks)), dim=-1)

    def behaviour_loss(self, obs: Tensor, actions: Tensor, task_index: Tensor) -> Tensor:
        """Maximum likelihood of π_β on ``[T, N, ...]`` data (the trainer's ``behaviour_nll``)."""
        return behaviour_cloning_loss(self.behaviour.log_prob(self.behaviour_input(obs, task_index), actions))

    def critic_loss_terms(self, obs: Tensor, actions: Tensor, rewards: Tensor, next_obs: Tensor,
                          terminated: Tensor, z: Tensor) -> Tensor:
        """The TD loss on a flat batch ``[B, ...]`` with task codes z ``[B, z_dim]`` (gradient flows into z)."""
        with torch.no_grad():
            next_input = torch.cat((next_obs, z.detach()), dim=-1)
            next_action, _ = self.actor.sample(next_input)
            next_q = self.critic_target(torch.cat((next_obs, next_action[0], z.detach()), dim=-1))
            target = critic_target(self.config.reward_scale * rewards, terminated, next_q, self.config.gamma)
        q = self.critic(torch.cat((obs, actions, z), dim=-1))
        return critic_loss(q, target)

    def actor_loss_terms(self, obs: Tensor, z: Tensor, behaviour_input: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """The actor's loss (plus the dual α's, when learned) on a flat batch, and the named terms to log.

        z is detached here: the actor never trains the encoder. The two losses touch disjoint parameters (the
        actor sees α detached, the dual step the KL detached), so one backward pass of their sum gives each its
        own gradient.
        """
        policy_input = torch.cat((obs, z.detach()), dim=-1)
        actions, log_prob = self.actor.sample(policy_input, self.config.kl_samples)
        with torch.no_grad():
            behaviour_mean, behaviour_log_std = self.behaviour(behaviour_input)
        behaviour_log_prob = squashed_gaussian_log_prob(behaviour_mean, behaviour_log_std, actions)
        kl = kl_estimate(log_prob, behaviour_log_prob)
        critic_input = torch.cat((obs.expand(actions.shape[0], *obs.shape), actions,
                                  z.detach().expand(actions.shape[0], *z.shape)), dim=-1)
        # The actor loss backpropagates through the critics to the action only: detached critic weights skip
        # computing weight gradients that the critic optimiser must not see anyway.
        q_pi = self.critic(critic_input, detach_weights=True).mean(dim=1)
        alpha = self.alpha.detach()
        loss = actor_loss(q_pi, kl, alpha)
        terms = {"actor": loss, "kl": kl.mean(), "alpha": alpha}
        if not self.config.dual_alpha:
            return loss, terms
        terms["alpha_loss"] = alpha_loss(self.log_alpha, kl, self.config.target_divergence)
        return loss + terms["alpha_loss"], terms

    def target_pairs(self) -> list[tuple[str, str]]:
        """(target, source) parameter names, relative to this module, of the Polyak-averaged critics."""
        return [(f"critic_target.{name}", f"critic.{name}") for name, _ in self.critic.named_parameters()]

    @torch.no_grad()
    def update_targets(self) -> None:
        torch._foreach_lerp_(list(self.critic_target.parameters()), list(self.critic.parameters()), self.config.tau)

    @torch.no_grad()
    def act(self, obs: Tensor, z: Tensor) -> Tensor:
        """Deterministic action tanh(μ(s, z)) for evaluation."""
        return self.actor.deterministic(torch.cat((obs, z), dim=-1))
