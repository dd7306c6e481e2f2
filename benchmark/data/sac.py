"""Soft Actor-Critic for K tasks at once, with the K agents' weights stacked into batched matrix products.

SAC as in Haarnoja et al., "Soft Actor-Critic Algorithms and Applications" (2018, arXiv:1812.05905), the form
docs/protocol.md ("Offline data") fixes for collecting the offline datasets: twin Q networks with Polyak-averaged
target copies, a tanh-squashed Gaussian actor, a learned temperature α driven towards a target entropy, and one
gradient step per environment step (UTD 1, the caller's loop; see `benchmark.data.sac_training`).

Why stacked: on this machine's CPU an update of one 2x256 agent at batch 256 is too small to keep the matrix
unit busy (about 45 % of the single-thread matmul peak, docs/performance.md), and the collector trains one
agent per task. `BatchedSAC` holds K independent agents whose parameters are stacked along a leading
dimension, ``weight[k]`` being agent k's ``[in, out]`` matrix, so every layer of all K agents is one
``torch.baddbmm``; the two Q heads of each agent are stacked too (2K groups, index ``head * K + k``). One Adam
over the stacked tensors is exactly K Adams, since Adam is elementwise, and the loss is the sum over agents of
each agent's own loss, so agent k's gradient is exactly its own. The agents share nothing: each has its own
initial weights and its own noise stream, both drawn from its own seed, so agent k of a batch is the same agent
as ``BatchedSAC(..., seeds=[seed_k])`` (the K = 1 case is the ordinary single-task SAC), up to the last bits
that a batched matrix product may round differently.

Actions live in [-1, 1]^act_dim, the action space of all four MuJoCo families.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from benchmark.common import seeding
from benchmark.data.config import SACConfig

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


# --------------------------------------------------------------------------------------------------- losses
# Each takes the stacked tensors of all K agents and returns the SUM over agents of each agent's loss (a
# scalar), so that backpropagating it gives every agent exactly the gradient of its own loss.


def critic_target(rewards: Tensor, terminated: Tensor, next_q: Tensor, next_log_prob: Tensor, alpha: Tensor,
                  gamma: float) -> Tensor:
    """Soft Bellman target ``y = r + γ (1 − terminated) (min_i Q'_i(s', a') − α log π(a'|s'))``, a' ~ π(·|s').

    Only termination stops the bootstrap: a time-limit truncation is not an end of the task's MDP, so the
    caller passes ``terminated`` and never ``truncated`` here.

    Shapes: rewards, terminated, next_log_prob ``[K, B]``; next_q ``[2, K, B]`` (target heads); alpha ``[K]``.
    """
    soft_value = torch.minimum(next_q[0], next_q[1]) - alpha[:, None] * next_log_prob
    return rewards + gamma * (1.0 - terminated) * soft_value


def critic_loss(q: Tensor, target: Tensor) -> Tensor:
    """Twin-Q regression: ``Σ_k ½ Σ_{i=1,2} mean_b (Q_i(s, a) − y)²`` (J_Q of the SAC paper, per head).

    q ``[2, K, B]``, target ``[K, B]`` (no gradient flows into the target).
    """
    return 0.5 * (q - target).square().mean(dim=-1).sum()


def actor_loss(q_pi: Tensor, log_prob: Tensor, alpha: Tensor) -> Tensor:
    """Policy loss ``Σ_k mean_b (α log π(ã|s) − min_i Q_i(s, ã))``, ã = tanh(μ + σ ε) reparametrised.

    q_pi ``[2, K, B]`` from critics whose weights are detached (only the actor moves), log_prob ``[K, B]``,
    alpha ``[K]`` (detached).
    """
    return (alpha[:, None] * log_prob - torch.minimum(q_pi[0], q_pi[1])).mean(dim=-1).sum()


def temperature_loss(log_alpha: Tensor, log_prob: Tensor, target_entropy: float) -> Tensor:
    """Temperature loss ``Σ_k −log α_k · mean_b (log π(ã|s) + H̄)``: α grows while the entropy is below H̄.

    log_alpha ``[K]``; log_prob ``[K, B]`` detached; H̄ = target_entropy. Written in log α, as in the authors'
    code and Stable-Baselines3, so the gradient does not scale with α.
    """
    return -(log_alpha * (log_prob.detach() + target_entropy).mean(dim=-1)).sum()


def squashed_gaussian_sample(mean: Tensor, log_std: Tensor, noise: Tensor) -> tuple[Tensor, Tensor]:
    """``a = tanh(u)``, ``u = μ + σ ε``; returns a and ``log π(a|s) = Σ_j [log N(u_j; μ_j, σ_j) − log(1 − a_j²)]``.

    ``log N(u; μ, σ) = −ε²/2 − log σ − ½ log 2π`` uses ε directly, and ``log(1 − tanh(u)²)`` is computed as
    ``2 (log 2 − u − softplus(−2u))``, which stays finite where tanh saturates.
    """
    pre_tanh = mean + log_std.exp() * noise
    log_prob = (-0.5 * noise.square() - log_std - _HALF_LOG_2PI
                - 2.0 * (_LOG_2 - pre_tanh - torch.nn.functional.softplus(-2.0 * pre_tanh))).sum(dim=-1)
    return torch.tanh(pre_tanh), log_prob


# ------------------------------------------------------------------------------------------------- networks


class StackedMLP(torch.nn.Module):
    """G independent MLPs with stacked parameters: layer l of all G is one ``baddbmm`` on ``[G, B, in]``.

    ``weights[l]`` has shape ``[G, in, out]`` and ``biases[l]`` ``[G, 1, out]``; ReLU between layers, none after
    the last. Group g's slices are initialised by the caller (`init_group`), so each group can come from its
    own seed.
    """

    def __init__(self, n_groups: int, sizes: Sequence[int]) -> None:
        super().__init__()
        self.sizes = tuple(sizes)
        self.weights = torch.nn.ParameterList(
            torch.nn.Parameter(torch.empty(n_groups, i, o)) for i, o in zip(sizes[:-1], sizes[1:]))
        self.biases = torch.nn.ParameterList(
            torch.nn.Parameter(torch.empty(n_groups, 1, o)) for o in sizes[1:])

    def layer_params(self) -> list[tuple[Tensor, Tensor]]:
        return list(zip(self.weights, self.biases))

    @torch.no_grad()
    def init_group(self, group: int, generator: torch.Generator) -> None:
        """nn.Linear's default initialisation, ``U(−1/√in, 1/√in)`` for weights and biases, drawn from ``generator``
        in a fixed order (layer by layer, weight then bias), so a group's values depend only on its generator."""
        for weight, bias in self.layer_params():
            bound = 1.0 / math.sqrt(weight.shape[1])
            weight[group].copy_(torch.empty(weight.shape[1:]).uniform_(-bound, bound, generator=generator))
            bias[group].copy_(torch.empty(bias.shape[1:]).uniform_(-bound, bound, generator=generator))


def stacked_mlp_forward(x: Tensor, layers: Sequence[tuple[Tensor, Tensor]]) -> Tensor:
    """``x [G, B, in] -> [G, B, out]`` through ``layers`` (pairs of ``[G, in, out]`` weight, ``[G, 1, out]`` bias)."""
    last = len(layers) - 1
    for i, (weight, bias) in enumerate(layers):
        x = torch.baddbmm(bias, x, weight)
        if i < last:
            # In place: baddbmm's backward needs its inputs, not its output, so relu_ may overwrite it.
            x = x.relu_()
    return x


# -------------------------------------------------------------------------------------------------- the agent


class BatchedSAC:
    """K independent SAC agents with stacked weights, stepped together; ``seeds=[s]`` is a single-task agent.

    Args:
        obs_dim: observation size (the same for all K tasks).
        act_dim: action size; actions lie in [-1, 1].
        seeds: one seed per agent. Agent k's initial weights and its sampling noise come only from ``seeds[k]``.
        config: hyperparameters shared by all agents.
        device: where the weights live and updates run (``cpu``, ``cuda``). Initial weights are drawn on the
            CPU, so they do not depend on it; the noise comes from generators of that device.

    Tensors of a batch have a leading agent dimension: obs ``[K, B, obs_dim]``, rewards ``[K, B]``, ...
    """

    def __init__(self, obs_dim: int, act_dim: int, seeds: Sequence[int], config: SACConfig,
                 device: torch.device | str = "cpu") -> None:
        if len(seeds) < 1:
            raise ValueError("BatchedSAC needs at least one seed (one agent)")
        self.obs_dim, self.act_dim, self.config = int(obs_dim), int(act_dim), config
        self.seeds = tuple(int(s) for s in seeds)
        k = len(self.seeds)
        hidden = tuple(config.hidden_sizes)
        self.actor = StackedMLP(k, (obs_dim, *hidden, 2 * act_dim))
        self.critic = StackedMLP(2 * k, (obs_dim + act_dim, *hidden, 1))
        self.critic_target = StackedMLP(2 * k, (obs_dim + act_dim, *hidden, 1))
        self.device = torch.device(device)
        self.log_alpha = torch.nn.Parameter(torch.full((k,), math.log(config.initial_temperature), device=self.device))
        self.target_entropy = -config.target_entropy_scale * act_dim
        self.generators = []
        for agent, seed in enumerate(self.seeds):
            init = torch.Generator().manual_seed(seeding.int_seed(seed, "sac", "init"))
            self.actor.init_group(agent, init)
            for head in range(2):
                self.critic.init_group(head * k + agent, init)
            self.generators.append(
                torch.Generator(self.device).manual_seed(seeding.int_seed(seed, "sac", "noise")))
        for network in (self.actor, self.critic, self.critic_target):
            network.to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)

        self._actor_layers = self.actor.layer_params()
        self._critic_layers = self.critic.layer_params()
        # Views that share storage with the critic but carry no gradient: the actor loss backpropagates through
        # the critics to the action without computing (and then discarding) the critics' weight gradients.
        self._critic_layers_frozen = [(w.detach(), b.detach()) for w, b in self._critic_layers]
        self._target_layers = self.critic_target.layer_params()
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())
        # fused=True: one kernel per step for all stacked tensors; the update is elementwise, so one optimizer
        # over the stacked agents is K optimizers. The temperature shares the actor's optimizer: both step once
        # after the same backward pass, and their losses touch disjoint parameters.
        self.critic_optimizer = torch.optim.Adam(self._critic_params, lr=config.learning_rate, fused=True)
        self.actor_optimizer = torch.optim.Adam([*self.actor.parameters(), self.log_alpha],
                                                lr=config.learning_rate, fused=True)
        self._noise: Tensor | None = None

    @property
    def n_agents(self) -> int:
        return len(self.seeds)

    # ----------------------------------------------------------------------------------------- sampling
    def _draw_noise(self, shape: tuple[int, ...]) -> Tensor:
        """Standard normal noise ``[K, *shape]``, agent k's slice drawn from agent k's own generator."""
        noise = torch.empty(self.n_agents, *shape, device=self.device)
        for agent, generator in enumerate(self.generators):
            noise[agent].normal_(generator=generator)
        return noise

    def _policy(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """Mean and clamped log std of the pre-tanh Gaussian, ``[K, B, act_dim]`` each."""
        out = stacked_mlp_forward(obs, self._actor_layers)
        mean, log_std = out.split(self.act_dim, dim=-1)
        return mean, log_std.clamp(self.config.log_std_min, self.config.log_std_max)

    def _q(self, obs: Tensor, actions: Tensor, layers: Sequence[tuple[Tensor, Tensor]]) -> Tensor:
        """Both Q heads of every agent, ``[2, K, B]``, as one stacked forward over 2K groups."""
        k, b, _ = obs.shape
        x = torch.cat((obs, actions), dim=-1)
        x = x.unsqueeze(0).expand(2, k, b, x.shape[-1]).reshape(2 * k, b, x.shape[-1])
        return stacked_mlp_forward(x, layers).view(2, k, b)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions ``[K * R, act_dim]`` in [-1, 1] for observations ``[K * R, obs_dim]``: R consecutive rows per
        agent (R = 1: one observation per agent; a shared agent, K = 1, acts for all R tasks at once).

        Stochastic actions sample the agent's own noise stream; deterministic ones are ``tanh(μ)``.
        """
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device).view(self.n_agents, -1,
                                                                                          self.obs_dim)
            mean, log_std = self._policy(x)
            if deterministic:
                action = torch.tanh(mean)
            else:
                action = torch.tanh(mean + log_std.exp() * self._draw_noise((x.shape[1], self.act_dim)))
            return action.reshape(-1, self.act_dim).cpu().numpy()

    # ----------------------------------------------------------------------------------------- learning
    def critic_target_values(self, rewards: Tensor, next_obs: Tensor, terminated: Tensor, noise: Tensor) -> Tensor:
        """The soft Bellman target `critic_target` for a batch, with a' = tanh(μ(s') + σ(s') ``noise``)."""
        with torch.no_grad():
            next_action, next_log_prob = squashed_gaussian_sample(*self._policy(next_obs), noise)
            next_q = self._q(next_obs, next_action, self._target_layers)
            return critic_target(rewards, terminated, next_q, next_log_prob, self.log_alpha.exp(),
                                 self.config.gamma)

    def update(self, obs: Tensor, actions: Tensor, rewards: Tensor, next_obs: Tensor,
               terminated: Tensor) -> dict[str, float]:
        """One gradient step of every agent on its own batch (critic, then actor and temperature, then targets).

        Args: float32 tensors obs ``[K, B, obs_dim]``, actions ``[K, B, act_dim]``, rewards ``[K, B]``,
        next_obs ``[K, B, obs_dim]``, terminated ``[K, B]`` (1.0 where the episode terminated; truncation is
        not termination and must be 0 here).

        Returns the losses and diagnostics averaged over the K agents: ``critic_loss``, ``actor_loss``,
        ``temperature_loss``, ``alpha``, ``entropy`` (−mean log π), ``q`` (mean Q of the batch).
        """
        k, b = rewards.shape
        # One draw per agent per update: ε for a' (critic target) and for ã (actor), in that order.
        noise = self._draw_noise((2, b, self.act_dim))
        target = self.critic_target_values(rewards, next_obs, terminated, noise[:, 0])

        q = self._q(obs, actions, self._critic_layers)
        loss_critic = critic_loss(q, target)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss_critic.backward()
        self.critic_optimizer.step()

        alpha = self.log_alpha.detach().exp()
        pi_action, log_prob = squashed_gaussian_sample(*self._policy(obs), noise[:, 1])
        q_pi = self._q(obs, pi_action, self._critic_layers_frozen)
        loss_actor = actor_loss(q_pi, log_prob, alpha)
        loss_temperature = temperature_loss(self.log_alpha, log_prob, self.target_entropy)
        self.actor_optimizer.zero_grad(set_to_none=True)
        (loss_actor + loss_temperature).backward()
        self.actor_optimizer.step()

        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, self.config.tau)
            # One conversion for all diagnostics instead of an .item() per value.
            values = torch.stack((loss_critic / k, loss_actor.detach() / k, loss_temperature.detach() / k,
                                  alpha.mean(), -log_prob.detach().mean(), q.detach().mean())).tolist()
        return dict(zip(("critic_loss", "actor_loss", "temperature_loss", "alpha", "entropy", "q"), values))

    # ------------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue training bit-identically: weights, targets, temperature, optimizer
        moments and the agents' noise generators.

        A deep copy: torch's own state dicts alias the live tensors (and ``Optimizer.load_state_dict`` keeps
        the aliases), so without it a snapshot would move on with the agent it was taken from.
        """
        return copy.deepcopy({
            "seeds": list(self.seeds),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "generators": [g.get_state() for g in self.generators],
        })

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a `state_dict` taken from an agent with the same dimensions, number of agents and config."""
        if list(state["seeds"]) != list(self.seeds):
            raise ValueError(f"state is for seeds {list(state['seeds'])}, this agent has {list(self.seeds)}")
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        for generator, generator_state in zip(self.generators, state["generators"], strict=True):
            generator.set_state(generator_state)
