# The replication pipeline. Every stage runs for the profile selected in params.yaml (`profile:`);
# `make replicate PROFILE=...` selects it. Outputs go to results/<profile>/.
stages:
  tasks:
    foreach: ${families}
    do:
      cmd: python -m benchmark build-tasks --profile ${profile} --family ${item}
      deps:
        - benchmark/config.py
        - benchmark/families.py
        - benchmark/seeding.py
        - benchmark/splits.py
        - benchmark/tasks.py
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
        - benchmark/envs.py
        - benchmark/rollout.py
        - results/${profile}/tasks/${item}.csv
      params:
        - profiles.${profile}.seed
        - profiles.${profile}.rollout
      outs:
        - results/${profile}/random_rollouts/${item}.csv

  collect:
    foreach: ${families}
    do:
      cmd: python -m benchmark collect --profile ${profile} --family ${item}
      deps:
        - benchmark/collect.py
        - benchmark/datasets.py
        - benchmark/envs.py
        - benchmark/sac.py
        - benchmark/sac_training.py
        - results/${profile}/tasks/${item}.csv
      params:
        - profiles.${profile}.seed
        - profiles.${profile}.collect
      outs:
        # persist: DVC keeps the store when the stage reruns, so a killed collection resumes where it stopped
        # (the collector itself skips only tasks made under an identical config).
        - results/${profile}/datasets/${item}:
            persist: true

  # One cell = one method on one family, every seed of the profile (seeds run in parallel inside the stage:
  # dvc repro runs stages one at a time). Pretraining, meta-training and evaluation share the cell's process,
  # because a Python start with torch costs ~2.5 s and three stages per cell would triple it.
  cell:
    matrix:
      family: ${families}
      method: ${methods}
    cmd: python -m benchmark run-cell --profile ${profile} --family ${item.family} --method ${item.method}
    deps:
      - benchmark/brac.py
      - benchmark/evaluation.py
      - benchmark/grid.py
      - benchmark/meta_batches.py
      - benchmark/methods.py
      - benchmark/runs.py
      - benchmark/task_encoder.py
      - benchmark/training.py
      - baselines
      - catal
      - results/${profile}/tasks/${item.family}.csv
      - results/${profile}/datasets/${item.family}
    params:
      - profiles.${profile}.seed
      - profiles.${profile}.seeds
      - profiles.${profile}.curve_sets
      - profiles.${profile}.metatrain
      - profiles.${profile}.method_configs.${item.method}
    outs:
      # persist: a killed cell resumes from its runs' checkpoints instead of starting over.
      - results/${profile}/runs/${item.family}/${item.method}:
          persist: true

  aggregate:
    cmd: python -m benchmark aggregate --profile ${profile}
    deps:
      - benchmark/aggregate.py
      - results/${profile}/runs
    params:
      - profiles.${profile}.seeds
      - families
      - methods
    outs:
      - results/${profile}/scores.csv:
          cache: false
      - results/${profile}/curves.csv:
          cache: false

  tables:
    cmd: python -m benchmark tables --profile ${profile}
    deps:
      - benchmark/tables.py
      - results/${profile}/scores.csv
    outs:
      - results/${profile}/tables:
          cache: false

  statistics:
    cmd: python -m benchmark statistics --profile ${profile}
    deps:
      - benchmark/statistics.py
      - results/${profile}/scores.csv
      - results/${profile}/random_rollouts
    params:
      - profiles.${profile}.seed
    outs:
      - results/${profile}/statistics:
          cache: false

  report:
    cmd: python -m benchmark report --profile ${profile}
    deps:
      - benchmark/report.py
      - benchmark/paper_data/published_tables.csv
      - results/${profile}/tables
      - results/${profile}/statistics
    params:
      # What the report prints about the profile's sizes (method configs reach it through the scores).
      - profiles.${profile}.seeds
      - profiles.${profile}.splits
      - profiles.${profile}.collect
      - profiles.${profile}.metatrain
    outs:
      - results/${profile}/REPORT.md:
          cache: false
