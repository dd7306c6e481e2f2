"""The pipeline's commands, one module per group; `benchmark.cli` puts them behind one parser with the cost
model's (`benchmark.cost.commands`) and the studies' (`benchmark.studies.commands`).

- `tasks`: the families, task sets and manifests, and fixed-policy rollouts;
- `data`: collecting the offline datasets, and their Minari export and import;
- `training`: training and evaluating runs, one by one or a whole grid cell;
- `analysis`: the profile-level outputs (scores, signal, tables, statistics, figures, report);
- `testbed`: the identifiability stage;
- `profiles`: choosing the profile that ``dvc repro`` runs.

Each module has ``register(commands)``, which adds its subcommands to the parser's subparsers, and one
``cmd_*`` function per command. The modules import their heavy dependencies inside the functions, so
``--help`` and the light stages never load torch. `common` holds the arguments they share.
"""

from benchmark.pipeline.commands import analysis, data, profiles, tasks, testbed, training

GROUPS = (tasks, data, training, analysis, testbed, profiles)
"""The pipeline's command groups, in the order ``--help`` lists their commands."""
