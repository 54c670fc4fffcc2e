#!/usr/bin/env bash
# The accuracy benchmark: regenerates the synth-lm and synth-lmo test sets, trains every
# row with one seed and one training budget, evaluates it, and writes one JSON object per row to
# benchmarks/accuracy.json (name, dataset, preset, train_minutes, per-object ADD(-S), mean ADD(-S),
# ADD-S AUC, ...). Checkpoints and eval folders go to runs/accuracy/ (ignored by git).
#
# Usage: scripts/bench-accuracy.sh [ROW ...]     (no ROW: every row, in the order below)
# Environment (defaults = the budget of the published table):
#   PRESET=tiny  EPOCHS=8  SAMPLES=4000  VAL=64  LR=0.001  SEED=1  REUSE=4 (dataset.frame_reuse)
#   OUT=runs/accuracy  JSON=benchmarks/accuracy.json  KEEP=1 (reuse finished rows)
#   EVAL_LIMIT=N (score only the first N GT instances: a smoke test, not a benchmark)
#   BIN=PATH (where the run's copy of the binary goes; give two concurrent runs two paths)
#   RAYON_NUM_THREADS=1 runs a row on one core (two rows side by side use 2 cores better than one
#   row on both); the thread count is recorded per row.
# A row paused for another measurement may hold its pause in $OUT/<row>.pause_seconds; it is
# subtracted from train_minutes.
# Needs the LM-O models at $BIPOSE_SHARED_DATA/lmo/models (default ../shared/data), and jq.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
PRESET="${PRESET:-tiny}"
EPOCHS="${EPOCHS:-8}"
SAMPLES="${SAMPLES:-4000}"
REUSE="${REUSE:-4}"
VAL="${VAL:-64}"
LR="${LR:-0.001}"
SEED="${SEED:-1}"
OUT="${OUT:-runs/accuracy}"
JSON="${JSON:-benchmarks/accuracy.json}"
KEEP="${KEEP:-1}"
EVAL_LIMIT="${EVAL_LIMIT:-}"
command -v jq >/dev/null || { echo "bench-accuracy: needs jq" >&2; exit 1; }

# Training rows: NAME|DATASET|--set assignments of the training run (space separated).
# Every row starts from configs/<DATASET>.json with the budget above.
train_rows=(
  "lmo-full|synth-lmo|"
  "lm-full|synth-lm|"
  "lmo-no-attention|synth-lmo|model.attention.source=none"
  "lmo-att-matching-only|synth-lmo|model.attention.for_regression=false"
  "lmo-att-regression-only|synth-lmo|model.attention.for_matching=false"
  "lmo-ppf-d|synth-lmo|model.ppf.use_theta_d=false model.ppf.use_theta=false"
  "lmo-ppf-theta-d|synth-lmo|model.ppf.use_d=false model.ppf.use_theta=false"
  "lmo-ppf-theta|synth-lmo|model.ppf.use_d=false model.ppf.use_theta_d=false"
  "lmo-gccn|synth-lmo|model.attention.source=gccn"
  "lmo-weighted|synth-lmo|model.attention.mode=weighted"
  "lmo-tau-learnable|synth-lmo|model.attention.map.temperature={\"kind\":\"learnable\",\"init\":0.1}"
  # A fresh frame for every sample: 16 000 samples (EPOCHS=8 SAMPLES=2000) fill the same ~10 min.
  "lmo-full-reuse1|synth-lmo|dataset.frame_reuse=1 train.samples_per_epoch=2000"
)
# Evaluation rows: NAME|TRAINED ROW|--set assignments of `bipose eval` (the pose step only)
# [|DATASET: evaluate on this set instead of the trained row's; the `-val` sets are the validation
# splits the ICP settings were chosen on].
eval_rows=(
  "lmo-full|lmo-full|pose.fusion=mean_so3 pose.icp=false"
  "lm-full|lm-full|pose.fusion=mean_so3 pose.icp=false"
  "lmo-fusion-mean|lmo-full|pose.fusion=mean pose.icp=false"
  "lmo-fusion-markley|lmo-full|pose.fusion=markley pose.icp=false"
  "lmo-fusion-cluster|lmo-full|pose.fusion=cluster pose.icp=false"
  "lmo-full-icp|lmo-full|pose.fusion=mean_so3 pose.icp=true"
  "lm-full-icp|lm-full|pose.fusion=mean_so3 pose.icp=true"
  "lmo-no-attention-icp|lmo-no-attention|pose.fusion=mean_so3 pose.icp=true"
  "lmo-full-reuse1-icp|lmo-full-reuse1|pose.fusion=mean_so3 pose.icp=true"
  # ICP from 32 starts (the fused pose and 31 fixed turns of it), the shipped default.
  "lmo-full-icp32|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=32"
  "lm-full-icp32|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=32"
  "lm-full-icp64|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64"
  "lmo-full-icp64|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64"
  "lmo-no-attention-icp32|lmo-no-attention|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=32"
  # The same ICP without the network's pose (identity rotation at the scene centroid): what the
  # network adds over model-based registration alone.
  "lmo-icp32-no-network|lmo-full|pose.icp=true pose.icp_starts=32 pose.icp_init=centroid"
  "lm-icp32-no-network|lm-full|pose.icp=true pose.icp_starts=32 pose.icp_init=centroid"
  # The fine ICP stage: the 8 best of the 64 starts refined again on 1024 scene and model points,
  # without and with the colour term (weight 1).
  "lm-full-fine|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024"
  "lmo-full-fine|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024"
  "lm-full-fine-colour|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=1"
  "lmo-full-fine-colour|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=1"
  # The shipped default: colour weight 0.5, the best mean of the two validation splits below.
  "lm-full-default|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=0.5"
  "lmo-full-default|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=0.5"
  # How the fine stage and the colour weight were chosen: the validation splits (other seeds).
  "lm-val-icp64|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64|synth-lm-val"
  "lmo-val-icp64|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64|synth-lmo-val"
  "lm-val-fine|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024|synth-lm-val"
  "lmo-val-fine|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024|synth-lmo-val"
  "lm-val-fine-512|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=512 pose.icp_colour_weight=1|synth-lm-val"
  "lm-val-fine-2048|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=2048 pose.icp_colour_weight=1|synth-lm-val"
  "lm-val-fine-colour05|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=0.5|synth-lm-val"
  "lmo-val-fine-colour05|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=0.5|synth-lmo-val"
  "lm-val-fine-colour1|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=1|synth-lm-val"
  "lmo-val-fine-colour1|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=1|synth-lmo-val"
  "lm-val-fine-colour2|lm-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=2|synth-lm-val"
  "lmo-val-fine-colour2|lmo-full|pose.fusion=mean_so3 pose.icp=true pose.icp_starts=64 pose.icp_points=1024 pose.icp_colour_weight=2|synth-lmo-val"
  # The start count and the tie tolerance, checked on the validation splits with the rest of the
  # shipped default (they were first picked on test frames, before the splits existed).
)
D="pose.fusion=mean_so3 pose.icp=true pose.icp_points=1024 pose.icp_colour_weight=0.5"
for ds in lm lmo; do
  for st in 16 32 128; do eval_rows+=("$ds-val-starts$st|$ds-full|$D pose.icp_starts=$st|synth-$ds-val"); done
  for t in 0 0.02 0.05; do eval_rows+=("$ds-val-tie$t|$ds-full|$D pose.icp_starts=64 pose.icp_tie=$t|synth-$ds-val"); done
done
for r in "${train_rows[@]}"; do
  n="${r%%|*}"
  case " ${eval_rows[*]} " in *" $n|$n|"*) ;; *) eval_rows+=("$n|$n|pose.fusion=mean_so3 pose.icp=false") ;; esac
done

wanted=("$@")
want() {
  [ ${#wanted[@]} -eq 0 ] && return 0
  local w
  for w in "${wanted[@]}"; do [ "$w" = "$1" ] && return 0; done
  return 1
}

cargo build --release -p bipose
mkdir -p "$OUT/bin"
bin="${BIN:-$OUT/bin/bipose}"
cp target/release/bipose "$bin" # a copy: rebuilding the tree during a run does not touch it
[ -f out/synth-lmo/test_targets_bop19.json ] || [ -d out/synth-lmo/test ] || scripts/synth-lmo.sh out/synth-lmo
[ -d out/synth-lm/test ] || scripts/synth-lm.sh out/synth-lm

[ -d out/synth-lm-val/test ] || scripts/synth-lm.sh --val
[ -d out/synth-lmo-val/test ] || scripts/synth-lmo.sh --val

row_field() { local IFS='|'; read -r a b c d <<<"$1"; case "$2" in 1) echo "$a" ;; 2) echo "$b" ;; 3) echo "$c" ;; 4) echo "$d" ;; esac; }

# Evaluates every wanted row whose checkpoint is the trained row $1.
eval_of() {
for e in "${eval_rows[@]}"; do
  name="$(row_field "$e" 1)"; base="$(row_field "$e" 2)"; sets="$(row_field "$e" 3)"
  [ "$base" = "$1" ] || continue
  want "$name" || continue
  ds="$(row_field "$e" 4)"
  [ -n "$ds" ] || ds="$(jq -r .dataset.name "$OUT/$base/run_config.json")"
  dir="$OUT/eval/$name"
  if [ "$KEEP" = 1 ] && [ -f "$dir/table.json" ]; then
    echo "== $name: evaluated before ($dir)"
    continue
  fi
  local args=()
  for s in $sets; do args+=(--set "$s"); done
  [ -n "$EVAL_LIMIT" ] && args+=(--limit "$EVAL_LIMIT")
  echo "== eval $name ($base, $ds): ${args[*]}"
  mkdir -p "$OUT/eval"
  t0=$(date +%s.%N)
  "$bin" eval --dataset "bop:out/$ds" --checkpoint "$OUT/$base/last" --out "$dir" "${args[@]}" >"$dir.log" 2>&1 ||
    { cat "$dir.log" >&2; exit 1; }
  t1=$(date +%s.%N)
  mv "$dir.log" "$dir/eval.log"
  echo "{\"eval_seconds\": $(echo "$t1 - $t0" | bc)}" >"$dir/eval_time.json"
  tail -n 1 "$dir/eval.log"
done
}

for r in "${train_rows[@]}"; do
  name="$(row_field "$r" 1)"; ds="$(row_field "$r" 2)"; sets="$(row_field "$r" 3)"
  need=0
  for e in "${eval_rows[@]}"; do
    [ "$(row_field "$e" 2)" = "$name" ] && want "$(row_field "$e" 1)" && need=1
  done
  [ $need -eq 1 ] || continue
  dir="$OUT/$name"
  if [ "$KEEP" = 1 ] && [ -f "$dir/done" ]; then
    echo "== $name: trained before ($dir/done)"
    eval_of "$name"
    continue
  fi
  rm -rf "$dir"
  args=(--set "model.preset=$PRESET" --set "train.epochs=$EPOCHS" --set "train.samples_per_epoch=$SAMPLES"
        --set "train.val_samples=$VAL" --set "train.lr=$LR" --set "train.seed=$SEED" --set "dataset.frame_reuse=$REUSE"
        --set "train.lr_milestones=[[0,1.0],[$((EPOCHS * 6 / 10)),0.3],[$((EPOCHS * 8 / 10)),0.1]]")
  for s in $sets; do args+=(--set "$s"); done
  echo "== train $name ($ds): ${args[*]}"
  echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)" >"$dir.load"
  echo "${RAYON_NUM_THREADS:-$(nproc)}" >"$dir.threads"
  "$bin" train --config "configs/$ds.json" --root "out/$ds" --out "$dir" "${args[@]}"
  echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" >>"$dir.load"
  mv "$dir.load" "$dir/load.txt"
  mv "$dir.threads" "$dir/threads.txt"
  touch "$dir/done"
  eval_of "$name"
done

# Collect every evaluated row into one JSON array.
rows=()
for e in "${eval_rows[@]}"; do
  name="$(row_field "$e" 1)"; base="$(row_field "$e" 2)"; sets="$(row_field "$e" 3)"
  dir="$OUT/eval/$name"
  [ -f "$dir/table.json" ] || continue
  rows+=("$(jq -n \
    --arg name "$name" --arg base "$base" --arg train_sets "$(row_field "$(printf '%s\n' "${train_rows[@]}" | grep "^$base|")" 3)" \
    --arg eval_sets "$sets" --arg eval_ds "$(row_field "$e" 4)" --arg machine "$(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)" \
    --slurpfile cfg "$OUT/$base/run_config.json" --slurpfile tab "$dir/table.json" \
    --slurpfile et "$dir/eval_time.json" --rawfile load "$OUT/$base/load.txt" \
    --argjson pause "$(cat "$OUT/$base.pause_seconds" 2>/dev/null || echo 0)" \
    --argjson threads "$(cat "$OUT/$base/threads.txt" 2>/dev/null || nproc)" \
    --slurpfile m <(jq -s . "$OUT/$base/metrics.jsonl") \
    '{name: $name, dataset: (if $eval_ds == "" then $cfg[0].dataset.name else $eval_ds end), preset: $cfg[0].model.preset, trained_row: $base,
      train_sets: $train_sets, eval_sets: $eval_sets, frame_reuse: ($cfg[0].dataset.frame_reuse // 1),
      train_samples: ($m[0] | map(.samples) | add), train_epochs: ($m[0] | length),
      train_minutes: (((($m[0] | map(.seconds) | add) - $pause) / 60) * 100 | round / 100),
      paused_seconds: $pause, train_threads: $threads,
      final_loss: ($m[0][-1].loss), final_val_ad_pct: ($m[0][-1].val_ad_pct),
      per_object_ad_pct: ($tab[0].rows | map({key: .label, value: (.ad_recall_pct * 100 | round / 100)}) | from_entries),
      mean_ad_pct: ($tab[0].mean.ad_recall_pct * 100 | round / 100),
      all_ad_pct: ($tab[0].all.ad_recall_pct * 100 | round / 100),
      mean_adi_auc_pct: ($tab[0].mean.adi_auc_pct * 100 | round / 100),
      mean_add_auc_pct: ($tab[0].mean.add_auc_pct * 100 | round / 100),
      mean_adi_below_2cm_pct: ($tab[0].mean.adi_below_2cm_pct * 100 | round / 100),
      instances: $tab[0].all.count, missing: $tab[0].all.n_missing,
      eval_minutes: ($et[0].eval_seconds / 60 * 100 | round / 100),
      machine: $machine, load: $load}')")
done
printf '%s\n' "${rows[@]}" | jq -s . >"$JSON.tmp" && mv "$JSON.tmp" "$JSON"
echo "wrote $JSON ($(jq length "$JSON") rows)"
jq -r '.[] | "\(.name)\t\(.dataset)\tmean ADD(-S) \(.mean_ad_pct) %\tAUC \(.mean_adi_auc_pct) %\t\(.train_minutes) min"' "$JSON"
