#!/usr/bin/env bash
# The learner study of notes/learner.md: omni DA-QD at B real evaluations under several
# training settings, and the QD runs of the same seeds that the ratio is read from.
#   OUT=learner B=1000 SEEDS="0 1 2" bash notes/learner_runs.sh authors every_2k qd
# Each run appends "setting seed seconds" to $OUT/times.tsv; summarise with
#   python notes/learner_table.py $OUT
set -euo pipefail
OUT=${OUT:-learner}
B=${B:-1000}
QD_BUDGET=${QD_BUDGET:-5000}
SEEDS=${SEEDS:-"0 1 2"}
WORKERS=${WORKERS:-2}
DAQD=${DAQD:-daqd}
# everything else as config.yaml: [500, 500] x 4 ensemble, max_imagined_generations 100
cap='"discovery":{"max_imagined_generations":100}'
declare -A SETTINGS=(
  [authors]="{\"training\":{\"max_steps\":2000,\"train_every_iterations\":40,\"train_every_evals\":500},$cap}"
  [every_2k]="{\"training\":{\"max_steps\":2000,\"train_every_iterations\":1},$cap}"
  [every_500]="{\"training\":{\"max_steps\":500,\"train_every_iterations\":1},$cap}"
  [every_10k]="{\"training\":{\"max_steps\":10000,\"train_every_iterations\":1},$cap}"
  [early_stop]="{\"training\":{\"max_steps\":100000,\"train_every_iterations\":1},$cap}"
)
mkdir -p "$OUT"
for setting in "$@"; do
  for seed in $SEEDS; do
    dir="$OUT/$setting/seed$seed"
    mkdir -p "$dir"
    [ -e "$dir/run.h5" ] && continue
    start=$(date +%s)
    if [ "$setting" = qd ]; then
      $DAQD discover --task omni --algo qd --budget "$QD_BUDGET" --seed "$seed" --workers "$WORKERS" \
        --out "$dir/run.h5" --no-progress > "$dir/log" 2>&1
    else
      $DAQD discover --task omni --algo daqd --budget "$B" --seed "$seed" --workers "$WORKERS" \
        --out "$dir/run.h5" --model-out "$dir/model.h5" --config-json "${SETTINGS[$setting]}" \
        --no-progress > "$dir/log" 2>&1
    fi
    echo -e "$setting\t$seed\t$(( $(date +%s) - start ))" >> "$OUT/times.tsv"
  done
done
