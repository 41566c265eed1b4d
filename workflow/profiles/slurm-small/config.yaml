# SLURM workflow profile for one node or a small cluster, for the smoke and default presets:
#   snakemake --configfile workflow/presets/smoke.yaml --workflow-profile workflow/profiles/slurm-small
# Tested by tests/test_slurm.py on a one-node Slurm 22.05 without accounting
# (tests/slurm/start-cluster); docs/cluster.md has the commands and what to change.
#
# Threads: none set here, so each discovery/transfer job asks for the config's `workers`
# (2 in config.yaml and in the smoke preset) and a navigation trial for 1: nothing asks
# for more cores than a 2-core node has. On bigger nodes: --config workers=N.
# Memory: the rules' own mem_mb (2000 or 4000 MB, times the attempt).
# Account and partition: as in workflow/profiles/slurm (none here; set them with
#   --default-resources slurm_account=ACCOUNT slurm_partition=PARTITION
# which replaces nothing of this profile: it has no default-resources block).
executor: slurm
jobs: 20
latency-wait: 10
retries: 1                 # a failed job is submitted once more
keep-going: true
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
max-checksum-file-size: 64MB
local-cores: 1             # tables and figures on the submit host

# squeue, not sacct: works with and without slurmdbd (see workflow/profiles/slurm); the
# first status check after 10 s, which needs MinJobAge >= 30 s (Slurm's default: 300 s).
slurm-status-command: squeue
slurm-init-seconds-before-status-checks: 10

# runtime in minutes, doubled for the retry; sized for the default config on 2 cores
# (README "Speed": the longest job, QD's 20,000 omni evaluations, 25-45 min on 2 cores)
set-resources:
  discover:
    runtime: "60 * attempt"
  discover_model:
    runtime: "60 * attempt"
  discover_forward:
    runtime: "60 * attempt"
  transfer:
    runtime: "30 * attempt"
  navigate:
    runtime: "30 * attempt"
