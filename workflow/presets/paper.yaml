# The paper's settings (Lim et al., ICRA 2022; each setting and its source: docs/paper-settings.md).
#   snakemake --configfile workflow/presets/paper.yaml --workflow-profile workflow/profiles/slurm
# Merged key by key over config.yaml; everything the paper fixes is spelled out here so
# that this file alone documents the published experiment.
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
workers: 32          # the authors' 32-core jobs; on SLURM the profile's set-threads wins

sim:                 # 1 s settle, then 3 s at 100 Hz (300 control steps)
  control_dt: 0.01
  settle_s: 1.0
  episode_steps: 300

tasks:
  omni:
    archive: {l: 0.015, eps: 0.1, k: 15}
  forward:
    archive: {l: 0.2, eps: 0.1, k: 15}

discovery:
  init_batch: 100
  init_threshold: 15
  batch_size: 200
  iso_sigma: 0.01
  line_sigma: 0.2
  min_imagined_additions: 100
  max_imagined_generations: null     # the authors' loop imagines until 100 additions, with no cap
  stop_on_empty_imagination: false   # (with no cap an imagination phase never ends empty-handed)
  aggregate: member0

ensemble:            # probabilistic ensemble, mean + log-std of the state change
  members: 4
  hidden: [500, 500]
  logstd_min: -1.0
  logstd_max: 1.0
  weight_decay: [2.5e-5, 5.0e-5, 7.5e-5]
training:            # Gaussian NLL, Adam, holdout early stopping, warm start
  lr: 0.001
  batch_size: 512
  holdout_fraction: 0.1
  holdout_max: 8092
  patience: 5
  min_improvement: 0.01
  max_steps: 100000
  train_every_iterations: 40
  train_every_evals: 500
direct:              # M-QD: 36 -> 64 -> (descriptor, fitness), trained on the archive
  hidden: 64
  lr: 0.001
  batch_size: 32
  holdout_fraction: 0.2
  patience: 2
  min_improvement: 0.01
  max_steps: 10000
  train_every_iterations: 40
  train_every_evals: 500

sample_efficiency:   # Fig. 3
  algorithms: [random, qd, mqd, daqd]
  budget:
    random: 1000000
    qd: 1000000      # its final archive is QD@10^6 of Fig. 5
    mqd: 1000000
    daqd: 50000
    daqd-inv: 50000       # when listed in `algorithms` (the paper's are the four above)
    map-elites: 1000000   # when listed in `algorithms`: the QD baselines' budget
  repertoire_figure: {algorithm: daqd, seed: 0}

# the authors' DA-QD model, checked on unselected skills as it learns
model_check:
  offspring: 300
  snapshots: [5000, 20000, 35000]

continual:           # Table I
  imagined: 100000
  few_shot: 20
  qd_equivalent: 3000
  qd_upper: 100000

navigation:          # Fig. 5
  repertoires: [daqd, qd, qd_upper]   # DA-QD@5e4, QD@5e4, QD@1e6
  qd_snapshot: 50000
  damages: [none, 1]
  worlds: [sim, reality-gap]
  trial:              # RTE with the official hexapod settings
    max_actions: 100
    zero_posture_s: 1.0    # 3 s skill + 1 s zero posture
    robot_radius: 0.125
    gp: {signal_var: 0.5, length_scale: 0.04, noise_var: 0.01}   # 0.12 m of a 3 m descriptor range
    mcts:
      trees: 4
      iterations: 5000
      c: 150.0
      action_widening: 0.5
      outcome_widening: 0.6
      gamma: 0.9
      rollout_depth: 20
      goal_reward: 100.0
      collision_reward: -1000.0
