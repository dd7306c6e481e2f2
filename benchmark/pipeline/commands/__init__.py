"""The suite's commands, one module per group; `benchmark.pipeline.cli` puts them behind one parser.

- `tasks`: the families, task sets and manifests, and fixed-policy rollouts;
- `data`: collecting the offline datasets, and their Minari export and import;
- `training`: training and evaluating runs, one by one or a whole grid cell;
- `analysis`: the profile-level outputs (scores, signal, tables, statistics, figures, report);
- `testbed`: the identifiability stage and sweeps on the synthetic testbed;
- `pilots`: method-independent pilots behind protocol choices;
- `profiles`: choosing the profile that ``dvc repro`` runs;
- `cost`: the cost model's predictions, and measuring its units.

Each module has ``register(commands)``, which adds its subcommands to the parser's subparsers, and one
``cmd_*`` function per command. The modules import their heavy dependencies inside the functions, so
``--help`` and the light stages never load torch.
"""

from benchmark.pipeline.commands import analysis, cost, data, pilots, profiles, tasks, testbed, training

GROUPS = (tasks, data, training, analysis, testbed, pilots, profiles, cost)
"""The command groups, in the order ``--help`` lists their commands."""
