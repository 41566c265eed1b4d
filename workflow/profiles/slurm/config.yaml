# SLURM workflow profile (snakemake-executor-plugin-slurm), for the paper preset:
#   snakemake --configfile workflow/presets/paper.yaml --workflow-profile workflow/profiles/slurm
# docs/cluster.md has the tested commands, what to change for your cluster and the core-hours.
# (The file is config.yaml, the name every Snakemake 9.x reads; profile.yaml needs >= 9.19.)
#
# Account and partition: none here, so nothing breaks where they are not needed (the plugin
# submits to the default partition and guesses the account). To set them:
#   --default-resources slurm_account=ACCOUNT slurm_partition=PARTITION
# That option replaces the whole default-resources block, which is why this profile has
# none: memory and runtime of every submitted rule are under set-resources below.
#
# Threads: 32 per discovery/transfer job (the authors' 32-core jobs). Slurm accepts a job
# that asks more CPUs than any node has and leaves it PENDING (Reason=PartitionConfig)
# forever, so on smaller nodes cap them: --max-threads N (N = cores per node; the rules
# pass {threads} to --workers, and torch uses as many threads). Simulator episodes are
# bit-identical for any number of workers; whether model training with N torch threads
# gives byte-identical files to a 2-core run is not tested. Check before submitting:
#   workflow/profiles/check-fit --workflow-profile workflow/profiles/slurm --configfile workflow/presets/paper.yaml
executor: slurm
jobs: 200                  # concurrent SLURM jobs
latency-wait: 60           # shared file systems can show finished outputs late
retries: 1                 # a failed job is submitted once more, with the attempt-2 runtime
keep-going: true
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
max-checksum-file-size: 64MB   # byte-identical re-runs of run/model files stop the cascade
local-cores: 1             # the localrules (tables, figures) on the submit host

# Job status from squeue, not sacct: works with and without slurmdbd (without it, sacct
# fails and Snakemake would wait for finished jobs forever). squeue lists a finished job
# for MinJobAge seconds (`scontrol show config | grep MinJobAge`; Slurm's default 300 s):
# keep it >= 300 (the plugin polls up to every 180 s). Where MinJobAge < 3 x 40 s and
# sacct exists, the plugin falls back to sacct by itself.
slurm-status-command: squeue

set-threads:
  discover: 32
  discover_model: 32
  discover_forward: 32
  transfer: 32
  navigate: 1

# runtime in minutes, doubled for the retry ("... * attempt"); mem_mb in MB, the same for
# every attempt (a retry is for a timeout or a lost node, not for memory).
set-resources:
  discover:                # 10^6 real evaluations (random / QD)
    mem_mb: 16000
    runtime: "1440 * attempt"
  discover_model:          # DA-QD: 5e4 real evaluations + ensemble training on 10^6 transitions; M-QD: 10^6 evaluations
    mem_mb: 32000
    runtime: "1440 * attempt"
  discover_forward:        # 10^5 (upper) or 3,000 (equivalent) evaluations
    mem_mb: 8000
    runtime: "360 * attempt"
  transfer:                # 10^5 imagined rollouts + evaluation of the imagined repertoire
    mem_mb: 16000
    runtime: "360 * attempt"
  navigate:                # <= 100 actions, MCTS 4 x 5,000 iterations per action
    mem_mb: 4000
    runtime: "720 * attempt"
