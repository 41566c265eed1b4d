# Smoke preset: every target in a few minutes on 2 cores (tests, CI).
#   snakemake -c2 --configfile workflow/presets/smoke.yaml
# Merged key by key over config.yaml. The numbers are far too small for science; they
# exercise every rule, every CLI stage and every artefact format.
seeds: [0]
workers: 2

discovery:
  max_imagined_generations: 2   # a barely trained model rarely finds 100 additions
ensemble:
  members: 4
  hidden: [32, 32]
training:
  max_steps: 200
direct:
  hidden: 16
invariant:
  max_steps: 200

sample_efficiency:
  budget:
    random: 200
    qd: 300          # > daqd, so that QD@B is a real snapshot of this run
    mqd: 200
    daqd: 200
    daqd-inv: 200
  repertoire_figure: {algorithm: daqd, seed: 0}

model_check:
  offspring: 10
  snapshots: [150]

continual:
  imagined: 1000
  few_shot: 5
  qd_equivalent: imagined
  qd_upper: 200

navigation:
  qd_snapshot: null
  trial:
    max_actions: 3
    mcts: {trees: 1, iterations: 50}

render:
  width: 160
  height: 120
  fps: 10
  count: 2
