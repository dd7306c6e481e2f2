"""The learning layer's configuration: BRAC and the meta-training schedule.

Plain dataclasses without torch, so that reading params.yaml (`benchmark.pipeline.config`) and the light
stages never import it. The protocol behind the defaults is in docs/protocol.md ("Meta-training").
"""

from __future__ import annotations

from dataclasses import dataclass, field

from benchmark.common.errors import ConfigError


@dataclass(frozen=True)
class BRACConfig:
    """BRAC's hyper-parameters. The CATAL paper gives none; defaults follow docs/protocol.md ("Meta-training: BRAC") and the SAC/BRAC papers."""

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Widths of the actor, each critic and the behaviour policy (ReLU)."""
    actor_learning_rate: float = 3e-4
    """Adam step size of the actor."""
    critic_learning_rate: float = 3e-4
    """Adam step size of the critics (and of the encoder parameters the critic trains)."""
    behaviour_learning_rate: float = 1e-3
    """Adam step size of the behaviour-cloning fit of π_β."""
    gamma: float = 0.99
    """Discount γ (docs/protocol.md)."""
    tau: float = 0.005
    """Polyak rate of the target critics (docs/protocol.md)."""
    alpha: float = 1.0
    """Weight α of KL(π ‖ π_β) in the actor loss (fixed), or its initial value when ``dual_alpha``."""
    dual_alpha: bool = False
    """Learn α by dual gradient descent so that the KL approaches ``target_divergence`` (BRAC's option)."""
    target_divergence: float = 0.05
    """Target KL for the dual α (CSRO's and FOCAL's value)."""
    alpha_learning_rate: float = 1e-3
    """Adam step size of log α when ``dual_alpha``."""
    kl_samples: int = 4
    """Actions sampled from π per state to estimate KL(π ‖ π_β)."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before the Bellman target."""
    log_std_min: float = -5.0
    """Lower clamp of the actor's and π_β's pre-tanh log std (π_β fits near-deterministic data otherwise
    with a density spike whose log-probability dominates the KL)."""
    log_std_max: float = 2.0
    """Upper clamp of the pre-tanh log std."""

    def __post_init__(self) -> None:
        def require(ok: bool, name: str, problem: str) -> None:
            if not ok:
                raise ConfigError(f"brac.{name}", problem, got=getattr(self, name))

        require(len(self.hidden_sizes) >= 1 and all(h >= 1 for h in self.hidden_sizes), "hidden_sizes",
                "must be a non-empty list of positive integers")
        for name in ("actor_learning_rate", "critic_learning_rate", "behaviour_learning_rate",
                     "alpha_learning_rate"):
            require(getattr(self, name) > 0, name, "must be positive")
        require(0 <= self.gamma < 1, "gamma", "must lie in [0, 1)")
        # A negative scale would turn every reward into a cost and train without a word.
        require(self.reward_scale > 0, "reward_scale", "must be positive")
        require(0 < self.tau <= 1, "tau", "must lie in (0, 1]")
        require(self.alpha >= 0 and (self.alpha > 0 or not self.dual_alpha), "alpha",
                "must be >= 0 (and > 0 with dual_alpha)")
        require(self.target_divergence >= 0, "target_divergence", "must be >= 0")
        require(self.kl_samples >= 1, "kl_samples", "must be at least 1")
        require(self.log_std_min < self.log_std_max, "log_std_min", "must be smaller than log_std_max")


@dataclass(frozen=True)
class MetaTrainConfig:
    """Sizes of encoder pretraining and BRAC meta-training (every profile sets them in params.yaml)."""

    pretrain_steps: int = 2000
    """Iterations of the encoder phase (and of a generator objective that names no step count)."""
    behaviour_steps: int = 2000
    """Maximum-likelihood steps of the behaviour policy π_β."""
    meta_steps: int = 10000
    """BRAC iterations."""
    meta_batch_tasks: int = 16
    """Tasks per meta-batch, drawn from the training tasks, with replacement unless the method asks for distinct
    tasks (`TaskEncoder.meta_batch_with_replacement`; CORRO: 16)."""
    context_size: int = 64
    """Transitions in a task's training context (docs/protocol.md, "Context": 64)."""
    batch_per_task: int = 16
    """Transitions per task in each BRAC or behaviour-cloning batch (16 x 16 = 256 in all)."""
    eval_every: int = 1000
    """Meta-training iterations between evaluations of the learning curve (and one after the last)."""
    eval_episodes: int = 3
    """Deterministic episodes per test task, each with its own context trajectory (docs/protocol.md, "Evaluation and scoring": 3)."""
    score_last_k: int = 3
    """The alternative score rule: the mean of the last k evaluations of the curve."""
    checkpoint_every: int = 500
    """Iterations between checkpoints (and one at every phase end)."""
    log_every: int = 10
    """Iterations between rows of the loss log."""
    torch_threads: int = 1
    """Torch threads per run; recorded, because results differ between thread counts."""
    device: str = "cpu"
    """Where training runs: ``cpu``, or ``cuda`` / ``cuda:N`` when a GPU exists. Part of a run's identity,
    because results differ between devices."""
    seed_batch: int = 1
    """Seeds of a method meta-trained together in one process with stacked weights (`benchmark.learning.stacked_seeds`);
    1 = one seed per process. Part of a run's identity: stacked and separate runs agree only to rounding."""
    brac: BRACConfig = field(default_factory=BRACConfig)
    """The meta-learner."""
