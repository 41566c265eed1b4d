# Both DA-QDs at B = 3,000 real evaluations against the default QD runs (20,000): the ratio
# at three times the default budget (the learner issue; notes/learner.md). Merged over
# config.yaml. Run it in a working copy of its own, since its results/ are not the default's:
#   git worktree add ../daqd-b3000 && cd ../daqd-b3000
#   snakemake -c2 results/sample_efficiency_ratio.csv --configfile workflow/presets/budget3000.yaml
# The QD runs are the default pipeline's, byte for byte (the same budget and QD@B snapshot):
# copy results/discovery/omni/qd/ from a finished default run and mark them done with
#   snakemake --touch results/discovery/omni/qd/seed{0,1,2}/run.h5 --configfile workflow/presets/budget3000.yaml
# (targets before --configfile: Snakemake reads what follows it as more config files)
sample_efficiency:
  algorithms: [qd, daqd, daqd-inv]
  budget:
    qd: 20000
    daqd: 3000
    daqd-inv: 3000
  repertoire_figure: {algorithm: daqd-inv, seed: 0}

# the models at 1/6, 1/3, 1/2 and 2/3 of the run, then at its end
model_check:
  snapshots: [500, 1000, 1500, 2000]

navigation:
  qd_snapshot: 1000   # QD@B at the default B: the QD runs stay the default pipeline's
