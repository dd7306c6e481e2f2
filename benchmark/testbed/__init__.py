"""The synthetic identifiability testbed: does a method's task code recover known causal factors?

- `benchmark.testbed.mdp`: the factored MDP, built to satisfy the paper's causal model (Eq. 11-12);
- `benchmark.testbed.training`: a method's encoder trained on it from transitions alone;
- `benchmark.testbed.scoring`: Î's AUROC, MIG / DCI / SAP and the per-dimension spreads against the true
  factors (the testbed's, or a real family's probe tasks);
- `benchmark.testbed.table`: the rows of ``identifiability.csv``;
- `benchmark.testbed.sweep`: config variants trained on chosen testbed instances and seeds, for choosing a
  setting on instances the pipeline does not publish.

The layer sits above `benchmark.learning` and `benchmark.analysis` and below `benchmark.pipeline`; it never
reads the suite's files.
"""
