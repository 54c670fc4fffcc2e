#!/usr/bin/env bash
# W9 ablation "attention on vs off" at a reduced budget, 2 seeds each, on synth-lmo:
#   on  – configs/synth-lmo.json as shipped (PSN attention, KL loss, learnable τ);
#   off – the same with model.attention.source=none (BiCo-Net: no attention features, no L_att).
# Each run: SAMPLES samples (default 12 000 = 3 epochs × 4 000, lr ×0.1 for the last epoch),
# 1 thread, two runs side by side; then the network alone (no ICP) on out/synth-lmo-val
# (400 instances), scoring each run's last/ checkpoint (the same budget for every run; best/ is
# picked on 32 renders and would add noise). Prints one markdown row per run.
#
# Usage: scripts/ablation-attention.sh [OUT]   (default runs/ablation-attention)
#   EPOCHS, PER_EPOCH: the budget (default 3 × 4000); EXTRA_SET: more KEY=VALUE overrides for
#   every run, space-separated (e.g. EXTRA_SET=dataset.render_window=true).
# Needs jq, a release build and out/synth-lmo-val (scripts/synth-lmo.sh --val).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
out="${1:-runs/ablation-attention}"
bin="${BIN:-./target/release/bipose}"
per_epoch="${PER_EPOCH:-4000}"
epochs="${EPOCHS:-3}"
mkdir -p "$out"
train() { # name seed extra-set...
  local name="$1" seed="$2"; shift 2
  local sets=(--set "train.epochs=$epochs" --set "train.samples_per_epoch=$per_epoch"
    --set "train.lr_milestones=[[0,1.0],[$((epochs - 1)),0.1]]" --set "train.seed=$seed"
    --set "train.val_samples=32")
  for s in ${EXTRA_SET:-} "$@"; do sets+=(--set "$s"); done
  if [ ! -f "$out/$name/last/model.safetensors" ] && [ ! -f "$out/$name/done" ]; then
    RAYON_NUM_THREADS=1 "$bin" train --config configs/synth-lmo.json "${sets[@]}" \
      --out "$out/$name" > "$out/$name.log" 2>&1 && touch "$out/$name/done"
  fi
}
score() { # name
  local name="$1"
  [ -f "$out/$name.eval/table.json" ] || "$bin" eval --dataset bop:out/synth-lmo-val \
    --checkpoint "$out/$name/last" --no-bop-ar --set pose.icp=false --out "$out/$name.eval" \
    > "$out/$name.eval.log" 2>&1
  jq -r --arg n "$name" '"| \($n) | \(.mean.ad_recall_pct | . * 100 | round / 100) | \(.rows | map(.ad_recall_pct | round) | join(" / ")) |"' "$out/$name.eval/table.json"
}
for seed in 1 2; do
  train "on-s$seed" "$seed" &
  train "off-s$seed" "$seed" model.attention.source=none &
  wait
done
echo "| run | network alone, mean ADD(-S) < 0.1d (%) | per object (1 5 6 8 9 10 11 12) |"
echo "|---|---:|---|"
for seed in 1 2; do score "on-s$seed"; score "off-s$seed"; done
