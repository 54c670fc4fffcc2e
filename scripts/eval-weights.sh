#!/usr/bin/env bash
# Scores one checkpoint three ways on one synthetic split, from the same checkpoint:
#   network   – the network alone (the paper's method: network + pose step, no ICP);
#   register  – registration without the network (multi-start ICP from the scene centroid with the
#               checkpoint's ICP settings, `pose.icp_init=centroid`);
#   both      – network + registration (ICP started from the network's pose);
#   paper-fusion – the network alone with the paper's pose step (Drost pairs, mean_so3 fusion).
# and prints one markdown row per way (per-object ADD(-S) < 0.1d, mean, ADD-S AUC, ADD AUC).
#
# Usage: scripts/eval-weights.sh SET [CHECKPOINT] [OUT]
#   SET: synth-lm-val | synth-lmo-val (folders under out/, made by scripts/synth-lm.sh --val /
#        scripts/synth-lmo.sh --val) or any bop:<dir> folder name under out/;
#   CHECKPOINT: default weights/<SET without -val>; OUT: default runs/eval-weights/<SET>.
# Needs jq and a release build (cargo build --release -p bipose).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
set_name="${1:?usage: scripts/eval-weights.sh SET [CHECKPOINT] [OUT]}"
ck="${2:-weights/${set_name%-val}}"
out="${3:-runs/eval-weights/$set_name}"
bin="${BIN:-./target/release/bipose}"
command -v jq >/dev/null || { echo "eval-weights: needs jq" >&2; exit 1; }
[ -d "out/$set_name" ] || { echo "eval-weights: out/$set_name missing (scripts/${set_name%-val}.sh --val)" >&2; exit 1; }
rows=(
  "network|pose.icp=false"
  "register|pose.icp=true pose.icp_init=centroid"
  "both|pose.icp=true"
  "paper-fusion|pose.icp=false pose.fusion=mean_so3 pose.kabsch_all=false pose.ransac_triplets=0"
)
mkdir -p "$out"
for r in "${rows[@]}"; do
  name="${r%%|*}"; sets="${r#*|}"
  args=()
  for s in $sets; do args+=(--set "$s"); done
  if [ ! -f "$out/$name/table.json" ]; then
    start=$(date +%s)
    "$bin" eval --dataset "bop:out/$set_name" --checkpoint "$ck" --no-bop-ar "${args[@]}" \
      --out "$out/$name" > "$out/$name.log" 2>&1
    echo "$(( $(date +%s) - start ))" > "$out/$name.seconds"
  fi
done
objs=$(jq -r '[.rows[].label] | join(" ")' "$out/network/table.json")
printf '| row | eval --set |'; for o in $objs; do printf ' %s |' "$o"; done
printf ' mean ADD(-S) < 0.1d | ADD-S AUC | ADD AUC | eval s |\n|---|---|'
for _ in $objs; do printf -- '---:|'; done; printf -- '---:|---:|---:|---:|\n'
for r in "${rows[@]}"; do
  name="${r%%|*}"; sets="${r#*|}"
  jq -r --arg n "$name" --arg s "$sets" --arg t "$(cat "$out/$name.seconds")" \
    '"| \($n) | `\($s)` | " + ([.rows[].ad_recall_pct | . * 100 | round / 100 | tostring] | join(" | ")) +
     " | **\(.mean.ad_recall_pct * 100 | round / 100)** | \(.mean.adi_auc_pct * 100 | round / 100) | \(.mean.add_auc_pct * 100 | round / 100) | \($t) |"' \
    "$out/$name/table.json"
done
