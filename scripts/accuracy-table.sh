#!/usr/bin/env bash
# Prints benchmarks/accuracy.json (written by scripts/bench-accuracy.sh) as markdown tables: one row
# per evaluated row with per-object ADD(-S) < 0.1d, the mean, the ADD-S AUC and the training time.
#
# Usage: scripts/accuracy-table.sh [JSON]     (default benchmarks/accuracy.json; needs jq)
set -euo pipefail
json="${1:-$(cd "$(dirname "$0")/.." && pwd)/benchmarks/accuracy.json}"
command -v jq >/dev/null || { echo "accuracy-table: needs jq" >&2; exit 1; }
for ds in $(jq -r 'map(.dataset) | unique | .[]' "$json"); do
  objs=$(jq -r --arg ds "$ds" '[.[] | select(.dataset == $ds) | .per_object_ad_pct | keys[]] | unique | sort_by(tonumber) | join(" ")' "$json")
  echo "### $ds"
  echo
  printf '| row | training | eval |'
  for o in $objs; do printf ' %s |' "$o"; done
  printf ' mean ADD(-S) | ADD-S AUC | ADD AUC | train min | samples |\n|---|---|---|'
  for _ in $objs; do printf -- '---:|'; done
  printf -- '---:|---:|---:|---:|---:|\n'
  jq -r --arg ds "$ds" --arg objs "$objs" '
    .[] | select(.dataset == $ds) |
    . as $r |
    "| \(.name) | \(if .train_sets == "" then "default" else .train_sets end) | \(.eval_sets) | " +
    ([$objs | split(" ")[] | ($r.per_object_ad_pct[.] // "–" | tostring)] | join(" | ")) +
    " | **\(.mean_ad_pct)** | \(.mean_adi_auc_pct) | \(.mean_add_auc_pct // "–") | \(.train_minutes) | \(.train_samples) |"' "$json"
  echo
done
