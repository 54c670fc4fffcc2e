#!/usr/bin/env bash
# How well does the PPF attention target W point at the GT correspondence? For each setting
# of the PPF terms, the weights γ and the KL target power, a 1-epoch run of 8 samples (untrained
# network; only the targets matter) prints the epoch diagnostics on VAL in-training validation
# renders of configs/synth-lmo.json (tiny preset, N = 128): the target's mean row entropy and how
# often a target row's argmax lies within 0.1 d of the model point nearest to the GT model-frame
# scene point (`val_att_target_hit_pct`; chance ≈ 1.8 %). No test set is used.
#
# Usage: scripts/ppf-target-hit.sh [VAL]   (default 64); needs a release build.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
bin="${BIN:-./target/release/bipose}"
val="${1:-64}"
rows=(
  "d + θd + θ, γ (100, 50, 50), power 4 (shipped)|"
  "d only|model.ppf.use_theta_d=false model.ppf.use_theta=false"
  "θd only|model.ppf.use_d=false model.ppf.use_theta=false"
  "θ only|model.ppf.use_d=false model.ppf.use_theta_d=false"
  "d + θd|model.ppf.use_theta=false"
  "d + θ|model.ppf.use_theta_d=false"
  "θd + θ|model.ppf.use_d=false"
  "d + θd + θ, power 1|model.attention.kl_target_power=1"
  "d + θd + θ, power 16|model.attention.kl_target_power=16"
  "γ (100, 5, 5)|model.ppf.gamma=[100,5,5]"
  "γ (1000, 50, 50)|model.ppf.gamma=[1000,50,50]"
  "γ (100, 5, 0)|model.ppf.gamma=[100,5,0]"
  "γ (100, 0, 5)|model.ppf.gamma=[100,0,5]"
  "γ (100, 1, 1)|model.ppf.gamma=[100,1,1]"
  "γ (100, 1, 1), power 8|model.ppf.gamma=[100,1,1] model.attention.kl_target_power=8"
  "γ (300, 1, 5)|model.ppf.gamma=[300,1,5]"
)
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "| target | row entropy (nats; log N = 4.85) | argmax hit (%) |"
echo "|---|---:|---:|"
for r in "${rows[@]}"; do
  name="${r%%|*}"
  sets=()
  for x in ${r#*|}; do sets+=(--set "$x"); done
  rm -rf "$tmp/run"
  line="$("$bin" train --config configs/synth-lmo.json ${sets[@]+"${sets[@]}"} --set train.epochs=1 \
    --set train.samples_per_epoch=8 --set "train.val_samples=$val" \
    --set 'train.lr_milestones=[[0,1.0]]' --set dataset.render_window=true --out "$tmp/run" 2>&1 |
    grep -o '(target [0-9.]*), argmax hit [0-9.]* % (target [0-9.]* %)' | head -1)"
  h="$(sed -E 's/^\(target ([0-9.]+)\).*/\1/' <<< "$line")"
  hit="$(sed -E 's/.*\(target ([0-9.]+) %\)$/\1/' <<< "$line")"
  echo "| $name | $h | $hit |"
done
