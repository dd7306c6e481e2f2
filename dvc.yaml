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
