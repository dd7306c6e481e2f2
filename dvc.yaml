# The replication pipeline. Every stage runs for the profile selected in params.yaml (`profile:`);
# `make replicate PROFILE=...` selects it. Outputs go to results/<profile>/.
stages:
  tasks:
    foreach: ${families}
    do:
      cmd: python -m benchmark build-tasks --profile ${profile} --family ${item}
      deps:
        - benchmark/common/seeding.py
        - benchmark/tasks/config.py
        - benchmark/tasks/families.py
        - benchmark/tasks/manifest.py
        - benchmark/tasks/splits.py
      params:
        - profiles.${profile}.seed
        - profiles.${profile}.splits
      outs:
        - results/${profile}/tasks/${item}.csv

  random-rollouts:
    foreach: ${families}
    do:
      cmd: python -m benchmark rollout --profile ${profile} --family ${item}
        --out results/${profile}/random_rollouts/${item}.csv
      deps:
        - benchmark/tasks/dm_control_env.py
        - benchmark/tasks/envs.py
        - benchmark/tasks/families.py
        - benchmark/tasks/rollout.py
        - results/${profile}/tasks/${item}.csv
      params:
        - profiles.${profile}.seed
        - profiles.${profile}.rollout
      outs:
        - results/${profile}/random_rollouts/${item}.csv:
            cache: false

  # Standing still: the second trivial reference of the signal check (benchmark/analysis/signal.py).
  zero-rollouts:
    foreach: ${families}
    do:
      cmd: python -m benchmark rollout --profile ${profile} --family ${item} --policy zero
        --out results/${profile}/zero_rollouts/${item}.csv
      deps:
        - benchmark/tasks/dm_control_env.py
        - benchmark/tasks/envs.py
        - benchmark/tasks/families.py
        - benchmark/tasks/rollout.py
        - results/${profile}/tasks/${item}.csv
      params:
        - profiles.${profile}.seed
        - profiles.${profile}.rollout
      outs:
        - results/${profile}/zero_rollouts/${item}.csv:
            cache: false

  collect:
    foreach: ${families}
    do:
      cmd: python -m benchmark collect --profile ${profile} --family ${item}
      deps:
        - benchmark/data/collect.py
        - benchmark/data/config.py
        - benchmark/data/sac.py
        - benchmark/data/sac_training.py
        - benchmark/data/store.py
        - benchmark/tasks/dm_control_env.py
        - benchmark/tasks/envs.py
        - benchmark/tasks/families.py
        - results/${profile}/tasks/${item}.csv
      params:
        - profiles.${profile}.seed
        - profiles.${profile}.collect
      outs:
        # persist: DVC keeps the store when the stage reruns, so a killed collection resumes where it stopped
        # (the collector itself skips only tasks made under an identical config).
        - results/${profile}/datasets/${item}:
            persist: true

  # Each method's own source files and their digest: always run (it reads source files only, about a second),
  # so that a changed plug-in method outside the repository's code deps reaches the cells below.
  method-sources:
    cmd: python -m benchmark method-sources --profile ${profile}
    always_changed: true
    params:
      - methods
      - plugins
    outs:
      - results/${profile}/method_sources.json:
          cache: false

  # One cell = one family: every method of the grid, every seed, its runs spread over the executor's workers
  # (dvc repro runs stages one at a time, so per-method stages would leave a core idle and pay a Python start
  # with torch, ~2.5 s, per method). DVC reruns a family's stage when any method's parameters change, but
  # the stage skips every run already evaluated under the same identity (method, config, sizes, tasks, code:
  # benchmark/pipeline/runs.py), so only the changed method retrains. Pretraining, meta-training and evaluation share
  # the run's process for the same reason. The code deps are benchmark/pipeline/runs.py's
  # SHARED_TRAINING_SOURCES and METHOD_SOURCES, plus method_sources.json for plug-ins.
  cell:
    foreach: ${families}
    do:
      cmd: python -m benchmark run-cell --profile ${profile} --family ${item}
      deps:
        - baselines
        - benchmark/learning/brac.py
        - benchmark/learning/config.py
        - benchmark/learning/evaluation.py
        - benchmark/learning/meta_batches.py
        - benchmark/learning/networks.py
        - benchmark/learning/noise.py
        - benchmark/learning/optim.py
        - benchmark/learning/references.py
        - benchmark/learning/registry.py
        - benchmark/learning/stacked_seeds.py
        - benchmark/learning/task_encoder.py
        - benchmark/learning/training.py
        - benchmark/pipeline/grid.py
        - benchmark/pipeline/runs.py
        - benchmark/tasks/dm_control_env.py
        - benchmark/tasks/envs.py
        - benchmark/tasks/families.py
        - catal
        - results/${profile}/method_sources.json
        - results/${profile}/tasks/${item}.csv
        - results/${profile}/datasets/${item}
      params:
        - methods
        - profiles.${profile}.seed
        - profiles.${profile}.seeds
        - profiles.${profile}.curve_sets
        - profiles.${profile}.metatrain
        - profiles.${profile}.method_configs
      outs:
        # persist: a killed cell resumes from its runs' checkpoints, and unchanged runs are kept as they are.
        - results/${profile}/runs/${item}:
            persist: true

  aggregate:
    cmd: python -m benchmark aggregate --profile ${profile}
    deps:
      - benchmark/analysis/aggregate.py
      - results/${profile}/runs
    params:
      - profiles.${profile}.seeds
      - families
      - methods
    outs:
      - results/${profile}/scores.csv:
          cache: false
      - results/${profile}/scores.csv.sha256:
          cache: false
      - results/${profile}/curves.csv:
          cache: false
      # the DVC plot's input: per family and set, a step column and one column per method
      - results/${profile}/learning_curves:
          cache: false
    metrics:
      - results/${profile}/metrics.json:
          cache: false

  tables:
    cmd: python -m benchmark tables --profile ${profile}
    deps:
      - benchmark/analysis/tables.py
      - results/${profile}/scores.csv
    outs:
      - results/${profile}/tables:
          cache: false

  statistics:
    cmd: python -m benchmark statistics --profile ${profile}
    deps:
      - benchmark/analysis/claims.py
      - benchmark/analysis/paper_tables.py
      - benchmark/analysis/paper_data/published_tables.csv
      - benchmark/analysis/statistics.py
      - benchmark/analysis/statistics_config.py
      - benchmark/analysis/statistics_report.py
      - benchmark/analysis/across_families.py
      - benchmark/analysis/comparisons.py
      - benchmark/analysis/csv_format.py
      - benchmark/analysis/intervals.py
      - benchmark/analysis/null_report.py
      - benchmark/analysis/null_simulation.py
      - benchmark/analysis/testability.py
      - benchmark/analysis/tables.py
      - benchmark/analysis/signal.py
      - benchmark/analysis/verdicts.py
      - results/${profile}/scores.csv
      - results/${profile}/signal.csv
      - results/${profile}/random_rollouts
      - results/${profile}/zero_rollouts
    params:
      - profiles.${profile}.seed
      - profiles.${profile}.familywise
    outs:
      - results/${profile}/statistics:
          cache: false
    metrics:
      - results/${profile}/aggregate_metrics.json:
          cache: false

  disentanglement:
    cmd: python -m benchmark disentanglement --profile ${profile}
    deps:
      - benchmark/analysis/claims.py
      - benchmark/analysis/paper_tables.py
      - benchmark/analysis/decodability.py
      - benchmark/analysis/disentanglement.py
      - benchmark/analysis/figure_claims.py
      - benchmark/analysis/run_codes.py
      - benchmark/analysis/verdicts.py
      - results/${profile}/runs
      - results/${profile}/scores.csv
    params:
      - profiles.${profile}.seed
    outs:
      - results/${profile}/disentanglement.csv:
          cache: false
      - results/${profile}/disentanglement.csv.sha256:
          cache: false
      - results/${profile}/figure_claims.csv:
          cache: false
      - results/${profile}/figure_claims.csv.sha256:
          cache: false

  # Does each method's task code recover known causal factors? The synthetic testbed (each method at the
  # setting chosen on the tuning instances, trained on the 3 held-out instances x 2 seeds, identifiability_steps
  # encoder steps: 2000, its own size, except in smoke; the tuning rows copied from the selection) and every family's probe tasks
  # after encoder pretraining on the family's offline data at the profile's size (docs/protocol.md, "CATAL's
  # readings").
  identifiability:
    cmd: python -m benchmark identifiability --profile ${profile}
    deps:
      - baselines
      - benchmark/analysis/decodability.py
      - benchmark/analysis/disentanglement.py
      - benchmark/learning/brac.py
      - benchmark/learning/config.py
      - benchmark/learning/meta_batches.py
      - benchmark/learning/networks.py
      - benchmark/learning/noise.py
      - benchmark/learning/optim.py
      - benchmark/learning/registry.py
      - benchmark/learning/task_encoder.py
      - benchmark/learning/training.py
      - benchmark/pipeline/identifiability.py
      - benchmark/pipeline/selection_files.py
      - benchmark/testbed
      - benchmark/pipeline/runs.py
      # every method's testbed setting, chosen on the tuning instances (`python -m benchmark testbed-select`)
      - results/testbed-selection
      - catal
      # a plug-in method's own files, which no fixed path above can name
      - results/${profile}/method_sources.json
      - results/${profile}/tasks
      - results/${profile}/datasets
    params:
      - families
      - methods
      - profiles.${profile}.seed
      - profiles.${profile}.seeds
      - profiles.${profile}.identifiability_steps
      - profiles.${profile}.metatrain
      - profiles.${profile}.method_configs
    outs:
      - results/${profile}/identifiability.csv:
          cache: false
      - results/${profile}/identifiability.csv.sha256:
          cache: false

  fig2:
    cmd: python -m benchmark figure fig2 --profile ${profile}
    deps:
      - benchmark/analysis/figures/embedding.py
      - benchmark/analysis/figures/fig2.py
      - benchmark/analysis/figures/style.py
      - benchmark/analysis/run_codes.py
      - results/${profile}/runs
    outs:
      - paper_figures/${profile}/fig2.png:
          cache: false
      - paper_figures/${profile}/fig2.pdf:
          cache: false
  fig3:
    cmd: python -m benchmark figure fig3 --profile ${profile}
    deps:
      - benchmark/analysis/figures/across_seeds.py
      - benchmark/analysis/figures/fig3.py
      - benchmark/analysis/figures/style.py
      - benchmark/analysis/tables.py
      - results/${profile}/scores.csv
    outs:
      - paper_figures/${profile}/fig3.png:
          cache: false
      - paper_figures/${profile}/fig3.pdf:
          cache: false
  fig4:
    cmd: python -m benchmark figure fig4 --profile ${profile}
    deps:
      - benchmark/analysis/figures/fig4.py
      - benchmark/analysis/figures/style.py
      - benchmark/learning/framework.py
      - benchmark/learning/training.py
      - catal
    outs:
      - paper_figures/${profile}/fig4.png:
          cache: false
      - paper_figures/${profile}/fig4.pdf:
          cache: false
  fig5:
    cmd: python -m benchmark figure fig5 --profile ${profile}
    deps:
      - benchmark/analysis/figures/across_seeds.py
      - benchmark/analysis/figures/fig5.py
      - benchmark/analysis/figures/style.py
      - results/${profile}/curves.csv
    outs:
      - paper_figures/${profile}/fig5.png:
          cache: false
      - paper_figures/${profile}/fig5.pdf:
          cache: false
  aggregate-figure:
    cmd: python -m benchmark figure aggregate --profile ${profile}
    deps:
      - benchmark/analysis/figures/aggregate.py
      - benchmark/analysis/figures/style.py
      - results/${profile}/statistics
    outs:
      - paper_figures/${profile}/aggregate.png:
          cache: false
      - paper_figures/${profile}/aggregate.pdf:
          cache: false
  fig6:
    cmd: python -m benchmark figure fig6 --profile ${profile}
    deps:
      - benchmark/analysis/figures/embedding.py
      - benchmark/analysis/figures/fig6.py
      - benchmark/analysis/figures/style.py
      - benchmark/analysis/run_codes.py
      - results/${profile}/runs
    outs:
      - paper_figures/${profile}/fig6.png:
          cache: false
      - paper_figures/${profile}/fig6.pdf:
          cache: false

  # Per run: does its code carry the task (each true factor read out by a ridge and a kernel ridge probe fitted on
  # the training tasks' contexts, scored on the test tasks) and does its policy use it (the score with a deranged
  # and with the mean code)?
  inference:
    cmd: python -m benchmark inference --profile ${profile}
    deps:
      - baselines
      - catal
      - benchmark/analysis/factor_readout.py
      - benchmark/analysis/readout.py
      - benchmark/learning
      - benchmark/pipeline/inference.py
      - benchmark/pipeline/runs.py
      - results/${profile}/runs
      - results/${profile}/tasks
      - results/${profile}/datasets
    params:
      - families
      - methods
      - profiles.${profile}.seeds
    outs:
      - results/${profile}/inference.csv:
          cache: false
      - results/${profile}/inference.csv.sha256:
          cache: false
      - results/${profile}/inference_predictions.csv:
          cache: false
      - results/${profile}/inference_predictions.csv.sha256:
          cache: false
  # Every run's codes, published (cache: false) so that the read-out and the disentanglement scores can be
  # recomputed without the runs, which stay in the DVC cache.
  codes:
    cmd: python -m benchmark codes --profile ${profile}
    deps:
      - baselines
      - catal
      - benchmark/analysis/factor_readout.py
      - benchmark/learning
      - benchmark/pipeline/inference.py
      - benchmark/pipeline/published_codes.py
      - benchmark/pipeline/runs.py
      - results/${profile}/runs
      - results/${profile}/tasks
      - results/${profile}/datasets
    params:
      - families
      - methods
      - profiles.${profile}.seeds
    outs:
      - results/${profile}/codes:
          cache: false
  inference-figure:
    cmd: python -m benchmark figure inference --profile ${profile}
    deps:
      - benchmark/analysis/figures/inference.py
      - benchmark/analysis/figures/style.py
      - benchmark/analysis/inference.py
      - results/${profile}/inference.csv
    outs:
      - paper_figures/${profile}/inference.png:
          cache: false
      - paper_figures/${profile}/inference.pdf:
          cache: false

  # Per family: random, zero-action, offline data, task-blind, oracle, the methods' mean and the seed noise.
  signal:
    cmd: python -m benchmark signal --profile ${profile}
    deps:
      - benchmark/analysis/signal.py
      - results/${profile}/scores.csv
      - results/${profile}/random_rollouts
      - results/${profile}/zero_rollouts
      - results/${profile}/datasets
    params:
      - families
      - methods
    outs:
      - results/${profile}/signal.csv:
          cache: false
      - results/${profile}/signal.csv.sha256:
          cache: false

  report:
    cmd: python -m benchmark report --profile ${profile}
    deps:
      - benchmark/analysis/claims.py
      - benchmark/analysis/paper_tables.py
      - benchmark/analysis/inference.py
      - benchmark/analysis/report.py
      - benchmark/analysis/signal.py
      - benchmark/analysis/statistics.py
      - benchmark/analysis/statistics_config.py
      - benchmark/analysis/statistics_report.py
      - benchmark/analysis/across_families.py
      - benchmark/analysis/comparisons.py
      - benchmark/analysis/csv_format.py
      - benchmark/analysis/decodability.py
      - benchmark/analysis/disentanglement.py
      - benchmark/analysis/figure_claims.py
      - benchmark/analysis/intervals.py
      - benchmark/analysis/null_report.py
      - benchmark/analysis/null_simulation.py
      - benchmark/analysis/tables.py
      - benchmark/analysis/testability.py
      - benchmark/analysis/verdicts.py
      - benchmark/analysis/paper_data/published_tables.csv
      - results/${profile}/inference.csv
      - results/${profile}/scores.csv
      - results/${profile}/tables
      - results/${profile}/statistics
      - results/${profile}/disentanglement.csv
      - results/${profile}/figure_claims.csv
      - results/${profile}/signal.csv
      - results/${profile}/identifiability.csv
      - paper_figures/${profile}
    params:
      # What the report prints about the profile's sizes (method configs reach it through the scores).
      - profiles.${profile}.seeds
      - profiles.${profile}.splits
      - profiles.${profile}.collect
      - profiles.${profile}.metatrain
    outs:
      - results/${profile}/REPORT.md:
          cache: false

# `dvc plots show` / `dvc plots diff`: the learning curves, one plot per family and test set (the aggregate
# stage's results/<profile>/learning_curves/<family>.<set>.csv) with one line per method of the grid (its
# mean over seeds of the runs' mean return at each evaluation step), and the figures as images. The template
# (.dvc/plots/methods.json) colours the lines by method and dashes them by revision (DVC's own linear template
# colours by revision, so one revision's methods differed only by dash). The page DVC writes
# (`dvc plots show`) has Vega inlined (.dvc/plots_page.html, `make plots-page`), so it draws offline.
plots:
  - results/${profile}/learning_curves:
      x: step
      y: ${methods}
      template: methods
      x_label: meta-training step
      y_label: mean return
  - paper_figures/${profile}/fig5.png
  - paper_figures/${profile}/aggregate.png
