# daqd workflow: default ("quick") configuration.
#
# The defaults scale the paper's *budgets* down, never the algorithm: every hyperparameter
# left out here takes the paper's value from the typed configs in the daqd package
# (workflow/presets/paper.yaml holds the paper's budgets). Override with
#   snakemake -c2 --configfile my.yaml      # merged key by key over this file
# (not with --config for nested keys: Snakemake parses those as strings).
# Every key is checked by workflow/schemas/config.schema.yaml; a typo stops the run.

# Budgets are the paper's scaled down for a 2-core machine. With both DA-QDs,
# `snakemake -c2 results/table1.csv` took 41 min on 2 free cores (the two DA-QDs' discoveries
# 29 min of it, the upper baseline 6), the whole pipeline about 4 h; the measured job times
# are in results/reference/job_times.csv and docs/results.md ("Where the time goes"; `daqd
# bench` measures this machine's rates).

# Replications. Every experiment runs once per seed; tables report medians over seeds.
seeds: [0, 1, 2]

# Simulator processes of a discovery/transfer job = its `threads:` (capped by -c).
workers: 2

# SimConfig of daqd.hexapod.sim, shared by every stage that runs the simulator.
sim: {}

# Per-task unstructured archive (l, eps, k). Empty: the package's values, which are the
# authors' (l = 0.015 for omni, 0.2 for forward; eps 0.1; k 15); the generated schema
# workflow/schemas/config.schema.yaml lists every key with its default and range.
tasks:
  omni:
    archive: {}
  forward:
    archive: {}

# The discovery loop shared by every algorithm (daqd/algorithms.py) and by QD in imagination.
discovery:
  init_batch: 100             # random genotypes per initial batch ...
  init_threshold: 15          # ... while the archive holds <= this many
  batch_size: 200             # offspring per (imagined) generation
  iso_sigma: 0.01
  line_sigma: 0.2
  min_imagined_additions: 100 # DA-QD: imagined additions before the real evaluations
  max_imagined_generations: 100  # ... or this many imagined generations (the authors: no cap)
  aggregate: member0          # imagined descriptor/fitness: member0 (authors) or mean

# DA-QD dynamics model: probabilistic ensemble and its training schedule.
ensemble:
  members: 4
  hidden: [500, 500]
training:
  lr: 0.001
  batch_size: 512
  max_steps: 2000      # cap on gradient steps per training call (paper 10^5; ~26 steps/s on 2 cores)
  train_every_iterations: 40
  train_every_evals: 500

# DA-QD (invariant model), `daqd-inv`: our departure from the paper, beside the authors'
# DA-QD (which reads only the sections above). Each element is a switch; false (or null)
# leaves the shared section's value (docs/decisions.md §3.8).
invariant:
  heading_state: true          # model state in the heading frame, without x, y, yaw
  holdout_by_episode: true     # early-stopping holdout of whole episodes
  max_steps: 100000            # gradient-step cap per call: early stopping ends each call
  train_every_evals: 100       # a training call once 100 new real evaluations (DA-QD: 500)
  mean_of_members: true        # imagined skills scored on the members' mean (false: member 0)
  position_disagreement: true  # uncertainty = spread of the members' final positions (m)
  max_spread: null             # e.g. 2.0: no imagined addition that spreads more than 2 l
  model_step: 5                # control steps per model prediction: 60 per episode, not 300
  # (B = 1,000, seeds 0-2: model_step 5 and train_every_evals 100 with the members' mean reach
  # a median ratio of 2.02, 1.39 without the mean, 1.28 as session 13's model; notes/learner.md)

# M-QD direct model (genotype -> descriptor, fitness).
direct:
  hidden: 64
  lr: 0.001

# Fig. 3 (paper V-B): omni task, real evaluations per algorithm.
sample_efficiency:
  algorithms: [random, qd, mqd, daqd, daqd-inv]
  budget:
    random: 5000       # 5 x B: Fig. 3's random baseline (10,000 added ~40 min to `snakemake -c2` on 2 cores)
    qd: 20000          # 20 x DA-QD's B, the paper's ratio (10^6 vs 5*10^4); also QD@upper of the navigation experiment
    mqd: 3000          # 3 x B: M-QD's ratio is read at its own budget
    daqd: 1000         # also the DA-QD model reused by Table I, and DA-QD@B in navigation
    daqd-inv: 1000     # the invariant DA-QD at the same B
    map-elites: 10000  # used when map-elites is listed in `algorithms` (grid: see `grid:` in the schema)
  repertoire_figure: {algorithm: daqd, seed: 0}   # results/figures/repertoire_omni.png

# daqd model-check: each model of Fig. 3 (M-QD's direct model, the DA-QDs' dynamics models) on
# offspring it did not choose, at these
# real-evaluation counts (snapshots of the model; a snapshot does not change the run) and
# at the end. results/model_check/{algo}/seed{S}.csv, results/figures/model_check.png.
model_check:
  offspring: 300
  snapshots: [250, 500, 750]

# Table I (paper V-C): each DA-QD omni model of Fig. 3 reused on the forward task.
# Imagined rollouts = 2 x the model's B, the paper's proportion (10^5 for B = 5*10^4); with
# 5,000 the measured rates give about 55 min for `snakemake -c2 results/table1.csv` (notes/measurements.md).
continual:
  imagined: 2000       # imagined rollouts of QD in imagination
  few_shot: 20         # lowest-disagreement skills evaluated for "20-shot"
  qd_equivalent: imagined   # budget of QD (Equivalent): `imagined` = the imagined repertoire size, or an integer
  qd_upper: 2000       # budget of QD (Upp. Baseline) = the imagined rollouts, as in the paper

# Fig. 5 (paper V-D): RTE navigation with three repertoires per seed.
navigation:
  repertoires: [daqd, daqd-inv, qd, qd_upper]   # DA-QD@B (each model), QD@B (snapshot of the long qd run), QD@upper
  qd_snapshot: null    # B for QD@B in real evaluations; null = sample_efficiency.budget.daqd
  damages: [none, 1]   # `none` or the index (0-5) of a removed leg; leg 1 = middle right
  worlds: [sim, reality-gap]
  trial:               # NavigationConfig of daqd.navigation (sim: the shared `sim` above)
    max_actions: 100   # RTE's cap; ~0.2 s per action (4 s of skill in pybullet + planning): cheap
    mcts: {trees: 4, iterations: 5000}   # the paper's planner: 0.06 s per action (daqd bench plan)

# Pictures of skills (`snakemake -c2`, not results/table1.csv): results/figures/skills_omni.gif,
# the repertoire figure's run replayed in pybullet, and one navigation replay per repertoire.
render:
  width: 320
  height: 240
  fps: 20
  camera: follow       # or fixed: a top view of the whole path
  count: 4             # the best skill, then the skills farthest apart in descriptor space
