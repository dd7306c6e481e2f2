"""The studies' commands: measurements behind protocol and method settings, run by hand, never by ``dvc repro``.
One module per study group; `benchmark.cli` puts them behind one parser with the pipeline's and the cost model's.

- `pilots`: ``reference-pilot`` (does a family need task inference at a given size? reference policies only),
  ``method-pilot`` (the methods' encoders under the protocol: the collector's channel, PEARL's TD-to-KL balance,
  encoder convergence) and ``paper-pilot`` (the data at the paper's SAC budget);
- `budget`: ``budget-study``, which resource buys task inference per core-minute;
- `variance`: ``variance-study``, where a claim's noise comes from (training seed, evaluation draw, test tasks,
  data draw), and ``variance-report``, which splits it and sizes the profile by it;
- `testbed`: ``testbed-select``, every method's testbed setting chosen on the tuning instances with the same
  budget (the ``identifiability`` stage reads its files), and ``testbed-sweep``, config variants on chosen
  testbed instances and seeds.

Each study's computation is its own module in `benchmark.studies`; its command owns the files. Each module has
``register(commands)`` and imports its heavy dependencies inside its functions, so ``--help`` never loads torch.
`common` holds what they share. docs/studies/ has a page per study."""

from benchmark.studies.commands import budget, pilots, testbed, variance

GROUPS = (pilots, budget, variance, testbed)
"""The studies' command groups, in the order ``--help`` lists their commands."""
