"""The data layer's configuration: the SAC agent and offline collection.

Plain dataclasses without torch (see `benchmark.learning.config`). The protocol behind the defaults is in
docs/protocol.md ("Offline data").
"""

from __future__ import annotations

from dataclasses import dataclass, field

from benchmark.common.errors import ConfigError


@dataclass(frozen=True)
class SACConfig:
    """Hyperparameters of one SAC agent (the same for every agent of a batch).

    Defaults are the SAC paper's (Haarnoja et al. 2018, Table 1), which CleanRL and Stable-Baselines3 share.
    """

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Widths of the hidden layers of the actor and of each Q network (ReLU between layers)."""
    batch_size: int = 256
    """Transitions per gradient step, sampled uniformly from each agent's own replay buffer."""
    learning_rate: float = 3e-4
    """Adam step size of the actor, the critics and the temperature."""
    gamma: float = 0.99
    """Discount factor γ of the soft Bellman target."""
    tau: float = 0.005
    """Polyak rate: after every step, target ← (1 − τ)·target + τ·critic."""
    initial_temperature: float = 1.0
    """Entropy temperature α before the first update (log α is the learned parameter)."""
    target_entropy_scale: float = 1.0
    """The target entropy is ``−target_entropy_scale · act_dim`` (1.0: the paper's heuristic −dim(A))."""
    log_std_min: float = -20.0
    """Lower clamp of the actor's pre-tanh log standard deviation."""
    log_std_max: float = 2.0
    """Upper clamp of the actor's pre-tanh log standard deviation."""

    def __post_init__(self) -> None:
        def require(ok: bool, name: str, problem: str) -> None:
            if not ok:
                raise ConfigError(f"sac.{name}", problem, got=getattr(self, name))

        require(len(self.hidden_sizes) >= 1 and all(isinstance(h, int) and h >= 1 for h in self.hidden_sizes),
                "hidden_sizes", "must be a non-empty list of positive integers")
        require(isinstance(self.batch_size, int) and self.batch_size >= 1, "batch_size", "must be a positive integer")
        require(self.learning_rate > 0, "learning_rate", "must be positive")
        require(0 <= self.gamma < 1, "gamma", "must lie in [0, 1)")
        require(0 < self.tau <= 1, "tau", "must lie in (0, 1]")
        require(self.initial_temperature > 0, "initial_temperature", "must be positive")
        require(self.log_std_min < self.log_std_max, "log_std_min", "must be smaller than log_std_max")


COLLECTORS = ("per-task", "shared")
"""``per-task``: one SAC agent per task (the paper's protocol, the paper profile's default); ``shared``: one
task-conditioned SAC agent per family over all its tasks (`benchmark.data.sac_training.train_shared_sac`)."""


@dataclass(frozen=True)
class CollectConfig:
    """Offline data collection (docs/protocol.md, "Offline data"): per task, SAC for ``sac_steps`` environment steps,
    then ``n_trajectories`` whole trajectories drawn uniformly from everything it experienced."""

    collector: str = "per-task"
    """Who collects: ``per-task`` SAC agents (the paper), or one ``shared`` task-conditioned agent per family,
    which learns from all its tasks at once and so gets behaviour out of a small per-task budget."""
    shared_updates_per_step: int = 1
    """``shared`` only: gradient steps of the shared agent after each lock-step iteration (one environment
    step of every task of the family)."""
    sac_steps: int = 100_000
    """Environment steps of SAC training per task (UTD 1: one update per step after warm-up)."""
    warmup_steps: int = 5_000
    """Initial steps with uniformly random actions before SAC's policy acts (and updates start)."""
    n_trajectories: int = 200
    """Trajectories kept per task (the paper: 200)."""
    batch_tasks: int = 8
    """Tasks trained together in one process with stacked weights (1 = one task per process)."""
    workers: int = 0
    """Parallel processes; 0 = one per CPU core. Never changes the data, only the wall-clock."""
    torch_threads: int = 1
    """Torch threads per process; recorded, because results differ between thread counts."""
    device: str = "cpu"
    """Where the SAC updates run: ``cpu``, or ``cuda`` / ``cuda:N`` when a GPU exists. Recorded with the data,
    because results differ between devices."""
    sac: SACConfig = field(default_factory=SACConfig)
    """The SAC agent's hyper-parameters."""

    def __post_init__(self) -> None:
        if self.collector not in COLLECTORS:
            raise ConfigError("collect.collector", "unknown collector", got=self.collector, allowed=COLLECTORS)
        if not isinstance(self.shared_updates_per_step, int) or self.shared_updates_per_step < 1:
            raise ConfigError("collect.shared_updates_per_step", "must be a positive integer",
                              got=self.shared_updates_per_step)
