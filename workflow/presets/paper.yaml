# The paper's settings (Lim et al., ICRA 2022; workflow reference: paper-preset.md).
#   snakemake --configfile workflow/presets/paper.yaml --workflow-profile workflow/profiles/slurm
# Merged key by key over config.yaml; everything the paper fixes is spelled out here so
# that this file alone documents the published experiment.
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
workers: 32          # the authors' 32-core jobs; on SLURM the profile's set-threads wins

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
  aggregate: member0

ensemble:
  members: 4
  hidden: [500, 500]
training:
  lr: 0.001
  batch_size: 512
  max_steps: 100000
  train_every_iterations: 40
  train_every_evals: 500
direct:
  hidden: 64
  lr: 0.001

sample_efficiency:   # Fig. 3
  algorithms: [random, qd, mqd, daqd]
  budget:
    random: 1000000
    qd: 1000000      # its final archive is QD@10^6 of Fig. 5
    mqd: 1000000
    daqd: 50000
  repertoire_figure: {algorithm: daqd, seed: 0}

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
  trial:
    max_actions: 100
    mcts: {trees: 4, iterations: 5000}
