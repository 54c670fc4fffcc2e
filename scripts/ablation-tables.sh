#!/usr/bin/env bash
# Ablations of the paper's Tables IV–VI on synth-lmo, 2 seeds per row, network alone.
# Every run starts from configs/synth-lmo-paper.json (PSN attention for matching and regression, KL
# loss, target power 4, learnable τ from 0.1, all three PPF terms) and changes only its row's
# keys. Budget: EPOCHS × PER_EPOCH samples (default 10 × 8000 = 80 000), lr ×0.1 from epoch
# LR_DROP (default the last), 1 thread per run, JOBS runs side by side (default 2: one per core). Each run's last/
# checkpoint is scored as soon as it ends, network alone (pose.icp=false), on the 400-instance validation split
# out/synth-lmo-val; no test set is used. Finished runs and scores are reused, so a stopped
# script picks up where it was.
#
# Usage: scripts/ablation-tables.sh [OUT] [ROW ...]   (default runs/ablation-80k, every row)
#   ROWS below: on off att-matching att-regression psn-no-latt gccn gccn-no-latt ppf-d
#   ppf-theta-d ppf-theta ppf-d-theta-d ppf-d-theta ppf-theta-d-theta ppf-g100-1-1 psn-inv
#   psn-inv-d small heads4; named rows
#   run in the order given
#   EPOCHS, PER_EPOCH, SEEDS (default "1 2"), JOBS; LR_DROP: the epoch from which lr is ×0.1
#   (default the last one); SCORE_ONLY=1 tabulates the finished runs
#   without training; PRINT_SETS=1 prints NAME|KEY=VALUE ... (EXTRA_SET and the row's keys) per
#   named row and exits (scripts/capacity.sh reads its rows so); EXTRA_SET: more KEY=VALUE overrides for every
#   run, space-separated (default dataset.render_window=true).
# Prints one markdown row per run, then the mean and spread per row, and writes OUT/table.md.
# Needs jq, a release build and out/synth-lmo-val (scripts/synth-lmo.sh --val).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
out="${1:-runs/ablation-80k}"
[ $# -gt 0 ] && shift
bin="${BIN:-./target/release/bipose}"
per_epoch="${PER_EPOCH:-8000}"
epochs="${EPOCHS:-10}"
lr_drop="${LR_DROP:-$((epochs - 1))}"
seeds="${SEEDS:-1 2}"
jobs="${JOBS:-2}"
extra="${EXTRA_SET-dataset.render_window=true}"
command -v jq >/dev/null || { echo "ablation-tables: needs jq" >&2; exit 1; }
[ -d out/synth-lmo-val ] || { echo "ablation-tables: run scripts/synth-lmo.sh --val first" >&2; exit 1; }

# NAME|TABLE|WHAT|--set assignments (space separated)
rows=(
  "on|IV, V, VI|attention for matching and regression, PSN, all PPF terms (the paper's)|"
  "off|IV|no attention (BiCo-Net)|model.attention.source=none"
  "att-matching|IV|attention for matching only|model.attention.for_regression=false"
  "att-regression|IV|attention for regression only|model.attention.for_matching=false"
  "psn-no-latt|VI|PSN without L_att|model.loss.phi=[1,1,1,0]"
  "gccn|VI|GCCN-style attention (from F_s, F_m) with L_att|model.attention.source=gccn"
  "gccn-no-latt|VI|GCCN-style attention without L_att|model.attention.source=gccn model.loss.phi=[1,1,1,0]"
  "ppf-d|V|PPF target: d only|model.ppf.use_theta_d=false model.ppf.use_theta=false"
  "ppf-theta-d|V|PPF target: θd only|model.ppf.use_d=false model.ppf.use_theta=false"
  "ppf-theta|V|PPF target: θ only|model.ppf.use_d=false model.ppf.use_theta_d=false"
  "ppf-d-theta-d|V|PPF target: d + θd|model.ppf.use_theta=false"
  "ppf-d-theta|V|PPF target: d + θ|model.ppf.use_theta_d=false"
  "ppf-theta-d-theta|V|PPF target: θd + θ|model.ppf.use_d=false"
  # Ours: the paper's γ = (100, 50, 50) give a target whose row argmax lands near the GT
  # correspondence in 2.9 % of rows (chance 1.8 %); γ = (100, 1, 1) give 87 %, and KL target
  # power 8 sharpens it to an entropy of 1.65 nats (the `val_att_target_hit_pct` diagnostic).
  "ppf-g100-1-1|ours|PPF target γ = (100, 1, 1), KL target power 8|model.ppf.gamma=[100,1,1] model.attention.kl_target_power=8"
  # Ours: the PSN fed rotation-invariant point descriptors (bipose_attention::invariant)
  # instead of [xyz, normal], so that its map can match scene and model points without knowing
  # the pose; with the paper's target and with the distance-only one.
  "psn-inv|ours|PSN on rotation-invariant descriptors, all PPF terms|model.attention.psn_input=invariant model.attention.psn.in_dim=14"
  "psn-inv-d|ours|PSN on rotation-invariant descriptors, PPF target d only|model.attention.psn_input=invariant model.attention.psn.in_dim=14 model.ppf.use_theta_d=false model.ppf.use_theta=false"
  # Ours: capacity against speed; scripts/capacity.sh gives each its own sample budget so
  # that it trains as long as `on` (tiny) does at EPOCHS × PER_EPOCH. The same accumulation (4) as tiny.
  "small|ours|preset small (N = 256, widths / 4, crop 64), equal wall time|model.preset=small model.accumulate=4"
  "heads4|ours|tiny with the head widths ×4 (512, 256, 64), equal wall time|model.heads.hidden=[512,256,64]"
)
# Rows named on the command line run (and print) in the order given; none: every row.
want=("$@")
selected=()
if [ ${#want[@]} -eq 0 ]; then
  selected=("${rows[@]}")
else
  for w in "${want[@]}"; do
    found=""
    for r in "${rows[@]}"; do [ "${r%%|*}" = "$w" ] && found="$r"; done
    [ -n "$found" ] || { echo "ablation-tables: no such row: $w" >&2; exit 1; }
    selected+=("$found")
  done
fi
if [ "${PRINT_SETS:-0}" = 1 ]; then
  for r in "${selected[@]}"; do
    IFS='|' read -r name _ _ sets <<< "$r"
    echo "$name|$extra${sets:+ $sets}"
  done
  exit 0
fi
mkdir -p "$out"

score() { # run-name → prints the mean
  local run="$1"
  [ -f "$out/$run/done" ] || return 1
  [ -f "$out/$run.eval/table.json" ] || "$bin" eval --dataset bop:out/synth-lmo-val \
    --checkpoint "$out/$run/last" --no-bop-ar --set pose.icp=false --out "$out/$run.eval" \
    > "$out/$run.eval.log" 2>&1
  jq -r '.mean.ad_recall_pct' "$out/$run.eval/table.json"
}

train_one() { # run-name seed sets...
  local run="$1" seed="$2"; shift 2
  local sets=(--set "train.epochs=$epochs" --set "train.samples_per_epoch=$per_epoch"
    --set "train.lr_milestones=[[0,1.0],[$lr_drop,0.1]]" --set "train.seed=$seed"
    --set "train.val_samples=32")
  for s in $extra "$@"; do sets+=(--set "$s"); done
  [ -f "$out/$run/done" ] && return 0
  if [ -f "$out/$run/last/state.json" ]; then
    RAYON_NUM_THREADS=1 "$bin" train --resume "$out/$run" >> "$out/$run.log" 2>&1
  else
    RAYON_NUM_THREADS=1 "$bin" train --config configs/synth-lmo-paper.json "${sets[@]}" \
      --out "$out/$run" > "$out/$run.log" 2>&1
  fi && touch "$out/$run/done" # `train` exits 0 only once its last epoch is written
}
# A job scores its run as soon as the training ends, in the same slot, so a long queue shows
# each row's score when it is ready instead of after its last run.
train_and_score() { # run-name seed sets...
  local run="$1" v
  train_one "$@" || { echo "ablation-tables: run $run failed, see $out/$run.log" >&2; return 1; }
  v="$(score "$run")" || { echo "ablation-tables: scoring $run failed, see $out/$run.eval.log" >&2; return 1; }
  echo "ablation-tables: $run: network alone $v % ADD(-S) < 0.1d on out/synth-lmo-val" >&2
}
export -f score train_one train_and_score
export out bin per_epoch epochs lr_drop extra

# The job list: one line per (row, seed), rows in table order, seeds interleaved so that a
# stopped script leaves whole rows.
jobfile="$(mktemp)"
for r in "${selected[@]}"; do
  IFS='|' read -r name _ _ sets <<< "$r"
  # No trailing blank for a row without keys: xargs -L would join the next line onto it.
  for seed in $seeds; do echo "$name-s$seed $seed${sets:+ $sets}" >> "$jobfile"; done
done
# SCORE_ONLY=1: no training, score (and tabulate) the finished runs only.
[ "${SCORE_ONLY:-0}" = 1 ] && : > "$jobfile"
# shellcheck disable=SC2016
xargs -r -P "$jobs" -L 1 bash -c 'train_and_score "$@" || true' _ < "$jobfile"
rm -f "$jobfile"

{
  echo "| table | row | seeds ($seeds) | mean | spread | per object (1 5 6 8 9 10 11 12), seed by seed |"
  echo "|---|---|---:|---:|---:|---|"
  for r in "${selected[@]}"; do
    IFS='|' read -r name table what _ <<< "$r"
    vals=(); objs=()
    for seed in $seeds; do
      if v="$(score "$name-s$seed")"; then
        vals+=("$v")
        objs+=("$(jq -r '.rows | map(.ad_recall_pct | round) | join(" / ")' "$out/$name-s$seed.eval/table.json")")
      fi
    done
    [ ${#vals[@]} -gt 0 ] || { echo "| $table | $what | not run | | | |"; continue; }
    stats="$(printf '%s\n' "${vals[@]}" | jq -s -r '"\(add / length * 100 | round / 100) | \((max - min) * 100 | round / 100)"')"
    echo "| $table | $what | $(printf '%s / ' "${vals[@]}" | sed 's| / $||') | $stats | $(printf '%s; ' "${objs[@]}" | sed 's/; $//') |"
  done
} | tee "$out/table.md"
