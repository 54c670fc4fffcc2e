#!/usr/bin/env bash
# Scores one YCB-Video checkpoint on the real validation video 49 (GT label masks, the YCB-V
# protocol: ADD-S AUC, ADD(-S) AUC with PoseCNN's symmetric list, ADD-S < 2 cm) and on the
# rendered validation split out/synth-ycbv-val, four ways from the same checkpoint:
#   network  – the network alone (the paper's method: network + pose step, no registration);
#   register – registration without the network (multi-start ICP from the scene centroid);
#   wide     – network + the wide 64-start search from the network's pose;
#   seeded   – network + seeded registration (the network's pose and alternatives, the wide
#              search only as a fallback; pose.icp_accept = ACCEPT).
# Registration is bipose's addition, not the paper's method. Prints one markdown table per split
# (per-object ADD(-S) AUC, then the totals and the mean registration time per instance).
#
# Usage: scripts/eval-ycbv.sh CHECKPOINT OUT [ACCEPT]
#   ACCEPT: pose.icp_accept of the seeded row (default: the checkpoint's).
# Needs jq, a release build and ../shared/data/ycbv ($BIPOSE_SHARED_DATA); renders
# out/synth-ycbv-val (scripts/synth-ycbv.sh --val) when it is missing.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
ck="${1:?usage: scripts/eval-ycbv.sh CHECKPOINT OUT [ACCEPT]}"
out="${2:?usage: scripts/eval-ycbv.sh CHECKPOINT OUT [ACCEPT]}"
accept="${3:-}"
data="${BIPOSE_SHARED_DATA:-$root/../shared/data}"
bin="${BIN:-./target/release/bipose}"
command -v jq >/dev/null || { echo "eval-ycbv: needs jq" >&2; exit 1; }
[ -d out/synth-ycbv-val ] || scripts/synth-ycbv.sh --val
seeded="pose.icp=true pose.icp_init=seeded"
[ -n "$accept" ] && seeded="$seeded pose.icp_accept=$accept"
rows=(
  "network|pose.icp=false"
  "register|pose.icp=true pose.icp_init=centroid"
  "wide|pose.icp=true pose.icp_init=network"
  "seeded|$seeded"
)
for split in real synth; do
  if [ "$split" = real ]; then ds=(--dataset ycbv --root "$data/ycbv"); else ds=(--dataset bop:out/synth-ycbv-val --no-bop-ar); fi
  mkdir -p "$out/$split"
  for r in "${rows[@]}"; do
    name="${r%%|*}"; sets="${r#*|}"
    args=()
    for s in $sets; do args+=(--set "$s"); done
    if [ ! -f "$out/$split/$name/table.json" ]; then
      start=$(date +%s)
      "$bin" eval "${ds[@]}" --checkpoint "$ck" "${args[@]}" --out "$out/$split/$name" \
        > "$out/$split/$name.log" 2>&1
      echo "$(( $(date +%s) - start ))" > "$out/$split/$name.seconds"
    fi
  done
  echo "### $split ($( [ "$split" = real ] && echo 'video 49, 80 instances' || echo 'out/synth-ycbv-val' ))"
  objs=$(jq -r '[.rows[].label] | join(" ")' "$out/$split/network/table.json")
  printf '| row |'; for o in $objs; do printf ' %s |' "$o"; done
  printf ' ADD(-S) AUC | ADD-S AUC | ADD-S < 2 cm | ADD(-S) < 0.1d | registration ms |\n|---|'
  for _ in $objs; do printf -- '---:|'; done
  printf -- '---:|---:|---:|---:|---:|\n'
  for r in "${rows[@]}"; do
    name="${r%%|*}"
    ms=$(grep -o '^[0-9.]* ms of it registration' "$out/$split/$name.log" | cut -d' ' -f1 || true)
    jq -r --arg name "$name" --arg ms "${ms:--}" '
      "| \($name) | " + ([.rows[] | (.ad_auc_pct * 100 | round / 100 | tostring)] | join(" | "))
      + " | **\(.all.ad_auc_pct * 100 | round / 100)** | \(.all.adi_auc_pct * 100 | round / 100) | \(.all.adi_below_2cm_pct * 100 | round / 100) | \(.all.ad_recall_pct * 100 | round / 100) | \($ms) |"' \
      "$out/$split/$name/table.json"
  done
  grep -h '^seeded registration' "$out/$split/seeded.log" || true
  echo
done
