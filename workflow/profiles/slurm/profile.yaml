# SLURM workflow profile (snakemake-executor-plugin-slurm), for the paper preset:
#   snakemake --configfile workflow/presets/paper.yaml --workflow-profile workflow/profiles/slurm
# Replace the account/partition placeholders (or override: --default-resources
# slurm_account=myacct). Threads and resources per rule live here, not in config.yaml;
# runtime is in minutes and grows with the retry attempt.
executor: slurm
jobs: 200                  # concurrent SLURM jobs
latency-wait: 60           # shared file systems can show finished outputs late
retries: 1                 # with the attempt-scaled runtime/mem_mb below
keep-going: true
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
max-checksum-file-size: 64MB   # byte-identical re-runs of run/model files stop the cascade
local-cores: 1             # the localrules (tables, figures) on the submit host

default-resources:
  slurm_account: "<account>"
  slurm_partition: "<partition>"
  mem_mb: 4000
  runtime: 60

set-threads:
  discover: 32
  discover_daqd: 32
  discover_forward: 32
  transfer: 32
  navigate: 1

set-resources:
  discover:                # 10^6 real evaluations (random / QD / M-QD)
    mem_mb: 16000
    runtime: "1440 * attempt"
  discover_daqd:           # 5e4 real evaluations + ensemble training on 10^6 transitions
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
