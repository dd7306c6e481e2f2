"""The four baselines, one module each, on the same `benchmark.learning.task_encoder.TaskEncoder` interface as CATAL:
Offline PEARL (`baselines.pearl`), FOCAL (`baselines.focal`), CORRO (`baselines.corro`), CSRO (`baselines.csro`)."""
