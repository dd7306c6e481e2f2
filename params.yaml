# catal-bench parameters. `profile` selects what `dvc repro` and `make replicate` run;
# `make replicate PROFILE=mini` switches it. Every size of every stage lives here.
profile: smoke

# The task families the pipeline runs (in every profile).
families: [halfcheetah-vel, ant-dir, hopper-params, walker-params]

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

  mini:
    seed: 0
    splits:
      n_train: 8
      n_recombination: 4
      n_id: 4
      n_ood: 4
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

  paper:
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
