# catal-bench parameters. `profile` selects what `dvc repro` and `make replicate` run;
# `make replicate PROFILE=mini` switches it. Every size of every stage lives here.
profile: smoke

# The task families the pipeline runs (in every profile). dmc-cheetah-vel (dm_control) is an extra beyond
# the paper's four; it appears as an extra column of the tables.
families: [halfcheetah-vel, ant-dir, hopper-params, walker-params, dmc-cheetah-vel]
# The methods of the grid (registry names, benchmark/learning/registry.py): Table 1's five and Table 2's ablations,
# then the two reference policies (bounds, not claims: docs/protocol.md "Reference policies"): task-blind (a constant
# task code) and oracle (the true factors, normalised to the training ranges).
methods: [pearl, focal, corro, csro, catal, catal-i, catal-c, catal-r, catal-icr, task-blind, oracle]
# Modules of your own package that register methods when imported (README, "Adding a method"); installed
# packages can use the entry-point group catal_bench.methods instead.
plugins: []

# Probe sets for the figures (the same in every profile; only their sizes change).
# mass-scale: Fig. 6 (mass 0.5x / 1.0x / 1.5x, other factors at their defaults, every family).
# velocity-only, mass-only, mass-friction: Fig. 2; velocity-only, velocity-mass, velocity-mass-friction: Fig. 3.
profiles:
  smoke:
    seed: 0
    splits:
      n_train: 4
      n_recombination: 2
      n_id: 2
      n_ood: 2
      n_levels: 3
      decimals: 4
      probes:
        mass-scale: {families: [all], values: {mass: [0.5, 1.0, 1.5]}}
        velocity-only: {families: [halfcheetah-vel], vary: [velocity], n_tasks: 2}
        mass-only: {families: [halfcheetah-vel], vary: [mass], n_tasks: 2}
        mass-friction: {families: [halfcheetah-vel], vary: [mass, friction], n_tasks: 2}
        velocity-mass: {families: [halfcheetah-vel], vary: [velocity, mass], n_tasks: 2}
        velocity-mass-friction: {families: [halfcheetah-vel], vary: [velocity, mass, friction], n_tasks: 2}
    rollout:
      episodes_per_task: 1
    collect:
      collector: per-task      # per-task | shared (one task-conditioned SAC per family)
      sac_steps: 400
      warmup_steps: 200
      n_trajectories: 2
      batch_tasks: 4
      workers: 0
      torch_threads: 1
      device: cpu              # cpu | cuda | cuda:N (the SAC updates)
      sac: {hidden_sizes: [64, 64], batch_size: 64}
    seeds: 1
    curve_sets: [recombination, id, ood]
    identifiability_steps: 20  # encoder steps on the synthetic testbed (2000, its own size, elsewhere)
    familywise: holm           # holm | bh: the multiplicity rule over all paper claims, beside the per-group one
    metatrain:
      pretrain_steps: 20
      behaviour_steps: 20
      meta_steps: 40
      meta_batch_tasks: 4
      context_size: 32
      batch_per_task: 16
      eval_every: 20
      eval_episodes: 1
      score_last_k: 2
      checkpoint_every: 20
      log_every: 10
      torch_threads: 1
      device: cpu              # cpu | cuda | cuda:N
      seed_batch: 1            # seeds of a method trained together with stacked weights (for a GPU)
      brac: {hidden_sizes: [64, 64]}
    # Small networks so that every method and ablation runs in seconds; the other profiles keep the defaults.
    method_configs:
      catal: &catal_smoke {hidden_sizes: [64, 64], decoder_hidden_sizes: [64, 64]}
      catal-i: *catal_smoke
      catal-c: *catal_smoke
      catal-r: *catal_smoke
      catal-icr: *catal_smoke
      pearl: {hidden_sizes: [64, 64]}
      focal: {hidden_sizes: [64, 64]}
      csro: {hidden_sizes: [64, 64], club_hidden_sizes: [64, 64]}
      corro: {generator_steps: 20}
      task-blind: {}
      oracle: {}

  mini:
    # Root seed 1 and 16 training tasks: docs/decisions/0023-mini-sizes.md (sized by the budget study on draw 0's
    # halfcheetah-vel, so the published mini reports on a draw that the sizing never saw).
    seed: 1
    splits:
      n_train: 16
      n_recombination: 6
      n_id: 6
      n_ood: 6
      n_levels: 3
      decimals: 4
      probes:
        mass-scale: {families: [all], values: {mass: [0.5, 1.0, 1.5]}}
        velocity-only: {families: [halfcheetah-vel], vary: [velocity], n_tasks: 4}
        mass-only: {families: [halfcheetah-vel], vary: [mass], n_tasks: 4}
        mass-friction: {families: [halfcheetah-vel], vary: [mass, friction], n_tasks: 4}
        velocity-mass: {families: [halfcheetah-vel], vary: [velocity, mass], n_tasks: 4}
        velocity-mass-friction: {families: [halfcheetah-vel], vary: [velocity, mass, friction], n_tasks: 4}
    rollout:
      episodes_per_task: 2
    collect:
      # One task-conditioned SAC per family (docs/protocol.md, "Offline data"): per-task SAC at 6k steps did
      # not beat the random policy on ant, halfcheetah and dm_control cheetah. 12k steps: at 6k the shared
      # agent's data still did not beat standing still on halfcheetah (-344 vs -350) and ant (-1.0 vs 1.5).
      collector: shared
      shared_updates_per_step: 8
      sac_steps: 12000
      warmup_steps: 1000
      n_trajectories: 20
      batch_tasks: 8
      workers: 0
      torch_threads: 1
      device: cpu              # cpu | cuda | cuda:N (the SAC updates)
      sac: {hidden_sizes: [128, 128], batch_size: 128}
    seeds: 3
    curve_sets: [recombination, id, ood]
    identifiability_steps: 2000
    familywise: holm
    metatrain:
      pretrain_steps: 500
      behaviour_steps: 500
      meta_steps: 2500
      meta_batch_tasks: 8
      context_size: 64
      batch_per_task: 32
      eval_every: 500
      eval_episodes: 2
      score_last_k: 3
      checkpoint_every: 500
      log_every: 10
      torch_threads: 1
      device: cpu              # cpu | cuda | cuda:N
      seed_batch: 1            # seeds of a method trained together with stacked weights (for a GPU)
      brac: {hidden_sizes: [128, 128]}
    method_configs:
      pearl: {}
      focal: {}
      corro: {generator_steps: 500}
      csro: {}
      catal: {}
      catal-i: {}
      catal-c: {}
      catal-r: {}
      catal-icr: {}
      task-blind: {}
      oracle: {}

  paper: &paper
    seed: 0
    splits:
      n_train: 20
      n_recombination: 20
      n_id: 20
      n_ood: 20
      n_levels: 3
      decimals: 4
      probes:
        mass-scale: {families: [all], values: {mass: [0.5, 1.0, 1.5]}}
        velocity-only: {families: [halfcheetah-vel], vary: [velocity], n_tasks: 8}
        mass-only: {families: [halfcheetah-vel], vary: [mass], n_tasks: 8}
        mass-friction: {families: [halfcheetah-vel], vary: [mass, friction], n_tasks: 8}
        velocity-mass: {families: [halfcheetah-vel], vary: [velocity, mass], n_tasks: 8}
        velocity-mass-friction: {families: [halfcheetah-vel], vary: [velocity, mass, friction], n_tasks: 8}
    rollout:
      episodes_per_task: 3
    collect: &paper_collect
      collector: per-task      # per-task | shared (one task-conditioned SAC per family)
      sac_steps: 100000
      warmup_steps: 5000
      n_trajectories: 200
      batch_tasks: 8
      workers: 0
      torch_threads: 1
      device: cpu              # cpu | cuda | cuda:N (the SAC updates)
      sac: {hidden_sizes: [256, 256], batch_size: 256}
    seeds: 5
    curve_sets: [recombination, id, ood]
    identifiability_steps: 2000
    familywise: holm
    metatrain: &paper_metatrain
      pretrain_steps: 10000
      behaviour_steps: 10000
      meta_steps: 100000
      meta_batch_tasks: 16
      context_size: 64
      batch_per_task: 64
      eval_every: 5000
      eval_episodes: 3
      score_last_k: 3
      checkpoint_every: 1000
      log_every: 10
      torch_threads: 1
      device: cpu              # cpu | cuda | cuda:N
      seed_batch: 1            # seeds of a method trained together with stacked weights (for a GPU)
      brac: {hidden_sizes: [256, 256]}
    method_configs: &paper_method_configs
      pearl: {}
      focal: {}
      corro: {}
      csro: {}
      catal: {}
      catal-i: {}
      catal-c: {}
      catal-r: {}
      catal-icr: {}
      task-blind: {}
      oracle: {}

  # The paper's shapes at a fraction of its steps (`make paper-shapes`): made from `paper` by YAML merge keys,
  # so every size not named here (task counts, trajectories, seeds, batches, networks, probe sets) is paper's and
  # cannot drift from it. 200 trajectories of a 200-step horizon need 40k environment steps per task, so SAC keeps
  # them and cuts its updates: 40k warm-up steps, then 100 updates (1000 were about 80 of a batch's 100 CPU s on
  # halfcheetah-vel; the 40k environment steps about 20). docs/performance.md, "The paper profile".
  paper-shapes:
    <<: *paper
    collect:
      <<: *paper_collect
      sac_steps: 40100
      warmup_steps: 40000
    identifiability_steps: 100
    metatrain:
      <<: *paper_metatrain
      pretrain_steps: 40
      behaviour_steps: 40
      meta_steps: 60
      eval_every: 30
      checkpoint_every: 30
    method_configs:
      <<: *paper_method_configs
      corro: {generator_steps: 40}
