"""catal-bench: the shared harness (tasks, environments, data, training, evaluation, reporting)."""

__version__ = "0.1.0"
