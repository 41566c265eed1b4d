#!/usr/bin/env bash
# The learner issue's measurements with the model check (notes/learner.md, sessions 10-11):
# omni DA-QD at B = 1,000 with model snapshots at 250, 500 and 750, `daqd model-check` of
# every snapshot on 300 unselected offspring, and optionally Table I's transfer of a model.
#   OUT=runs SEEDS="0 1" bash notes/model_check_runs.sh daqd daqd-inv inv-model-only
#   python notes/model_check_table.py QD_RUNS runs
# QD_RUNS: omni QD runs of the same seeds (seedS/run.h5, at least 3,000 evaluations, e.g.
# the pipeline's results/discovery/omni/qd). Each discover appends "SETTING seedS discover
# rc=R seconds=N" to $OUT/times.txt (wall time). Settings are the registry's algorithms with
# sections over config.yaml. Each spells out the invariant keys whose defaults changed since it
# was measured, so that it stays what was measured: $s13 is the 1-step model of sessions 11-13
# (a training call every 500 evaluations, member 0), $s14 session 14's daqd-inv (today's
# defaults: 5-step model, a call every 100 evaluations, the members' mean).
set -euo pipefail
OUT=${OUT:-runs}
SEEDS=${SEEDS:-"0 1 2"}
WORKERS=${WORKERS:-1}
s13='"model_step":1,"train_every_evals":500'
s14='"train_every_evals":100,"mean_of_members":true'   # with "model_step":5, "max_spread":null, heading state
old_inv="$s13,\"mean_of_members\":true,\"max_spread\":2.0"
declare -A ALGO=(
  [daqd]=daqd [daqd-refit-preserve]=daqd [daqd-refit-fresh]=daqd
  [daqd-inv]=daqd-inv [inv-model-only]=daqd-inv [inv-cap2000]=daqd-inv [inv-authors-state]=daqd-inv
  [inv-no-spread-limit]=daqd-inv [inv-member0]=daqd-inv
  [daqd-train200]=daqd [inv-train200]=daqd-inv
  [inv-step1]=daqd-inv [inv-step5]=daqd-inv [inv-step10]=daqd-inv [inv-step5-mean]=daqd-inv
  [inv-step5-train100]=daqd-inv [inv-step5-train100-mean]=daqd-inv
  [inv14-spread2]=daqd-inv [inv14-authors-state]=daqd-inv [inv14-step10]=daqd-inv
)
declare -A SETTINGS=(
  [daqd]='{}'
  [daqd-refit-preserve]='{"training":{"refit":"preserve"}}'
  [daqd-refit-fresh]='{"training":{"refit":"fresh"}}'
  # session 10's daqd-inv: every element on
  [daqd-inv]="{\"invariant\":{$old_inv}}"
  # the model's elements only (today's daqd-inv defaults)
  [inv-model-only]="{\"invariant\":{$s13,\"mean_of_members\":false,\"max_spread\":null}}"
  [inv-cap2000]="{\"invariant\":{$old_inv,\"max_steps\":2000}}"
  [inv-authors-state]="{\"invariant\":{$old_inv,\"heading_state\":false}}"
  [inv-no-spread-limit]="{\"invariant\":{$s13,\"mean_of_members\":true,\"max_spread\":null}}"
  [inv-member0]="{\"invariant\":{$s13,\"mean_of_members\":false,\"max_spread\":2.0}}"
  # session 12: a training call every 200 real evaluations instead of 500 (five calls in
  # a 1,000-evaluation run instead of two), today's defaults otherwise
  [daqd-train200]='{"training":{"train_every_evals":200}}'
  [inv-train200]='{"invariant":{"model_step":1,"train_every_evals":200,"mean_of_members":false}}'
  # session 14: the model's time step (invariant.model_step; 1 is session 13's daqd-inv)
  [inv-step1]='{"invariant":{"model_step":1,"train_every_evals":500,"mean_of_members":false}}'
  [inv-step5]='{"invariant":{"model_step":5,"train_every_evals":500,"mean_of_members":false}}'
  [inv-step10]='{"invariant":{"model_step":10,"train_every_evals":500,"mean_of_members":false}}'
  [inv-step5-mean]='{"invariant":{"model_step":5,"train_every_evals":500,"mean_of_members":true}}'
  # and a training call every 100 real evaluations (about every iteration) instead of 500
  [inv-step5-train100]='{"invariant":{"model_step":5,"train_every_evals":100,"mean_of_members":false}}'
  [inv-step5-train100-mean]="{\"invariant\":{$s14,\"model_step\":5,\"max_spread\":null,\"heading_state\":true}}"
  # session 15: session 14's daqd-inv (the reference's) with one element changed
  [inv14-spread2]="{\"invariant\":{$s14,\"model_step\":5,\"max_spread\":2.0,\"heading_state\":true}}"
  [inv14-authors-state]="{\"invariant\":{$s14,\"model_step\":5,\"max_spread\":null,\"heading_state\":false}}"
  [inv14-step10]="{\"invariant\":{$s14,\"model_step\":10,\"max_spread\":null,\"heading_state\":true}}"
)
# the sections a discovery job receives, as the workflow builds them from config.yaml
base=$(python - <<'EOF'
import json, yaml
c = yaml.safe_load(open("config.yaml"))
print(json.dumps({k: c[k] for k in ("discovery", "ensemble", "training", "invariant")}
                 | {"archive": c["tasks"]["omni"]["archive"], "sim": c["sim"]}))
EOF
)
# Table I's transfer settings (TRANSFER=1), as the workflow passes them: "IMAGINED JSON"
transfer=$(python - <<'EOF'
import json, yaml
c = yaml.safe_load(open("config.yaml"))
print(c["continual"]["imagined"], json.dumps({"few_shot": c["continual"]["few_shot"], "sim": c["sim"],
                                              "archive": c["tasks"]["forward"]["archive"]}))
EOF
)
imagined=${transfer%% *} transfer_json=${transfer#* }
merge() { python -c 'import json,sys; a=json.loads(sys.argv[1]); [a.setdefault(k, {}).update(v) for k, v in json.loads(sys.argv[2]).items()]; print(json.dumps(a))' "$1" "$2"; }
mkdir -p "$OUT"
for setting in "$@"; do
  for seed in $SEEDS; do
    d="$OUT/$setting/seed$seed"
    mkdir -p "$d"
    if [ ! -e "$d/run.h5" ]; then
      start=$(date +%s)
      rc=0
      daqd discover --task omni --algo "${ALGO[$setting]}" --budget 1000 --seed "$seed" --workers "$WORKERS" \
        --threads "$WORKERS" --snapshots 250,500,750 --out "$d/run.h5" --model-out "$d/model.h5" --no-progress \
        --config-json "$(merge "$base" "${SETTINGS[$setting]}")" > "$d/discover.log" 2>&1 || rc=$?
      echo "$setting seed$seed discover rc=$rc seconds=$(( $(date +%s) - start ))" >> "$OUT/times.txt"
    fi
    [ -e "$d/check.csv" ] || daqd model-check --model "$d/model.h5" --run "$d/run.h5" --offspring 300 \
      --workers "$WORKERS" --threads "$WORKERS" --out "$d/check.csv" > "$d/check.log" 2>&1
    # Table I's transfer of the final model, with the pipeline's continual settings
    if [ -n "${TRANSFER:-}" ] && [ ! -e "$d/transfer.h5" ]; then
      daqd transfer --model "$d/model.h5" --imagined "$imagined" --seed "$seed" --workers "$WORKERS" \
        --threads "$WORKERS" --out "$d/transfer.h5" --no-progress --config-json "$transfer_json" \
        > "$d/transfer.log" 2>&1
    fi
  done
done
