#!/usr/bin/env bash
# Registration time of two builds of bipose, alternated row by row: the wide search
# (`pose.icp_init=network`) and the seeded default (`pose.icp_init=seeded`) on synth-lmo-val
# (weights/synth-lmo) and on the real YCB-V video 49 (weights/ycbv), ROUNDS rounds. Prints one line
# per run: round, set, row, build, the registration ms per instance that eval reports, ADD(-S) <
# 0.1d and ADD(-S) AUC, and the load average; the results folders stay in OUT for comparing poses
# (`cut -d, -f1-6 OUT/*/results.csv`).
#
# Usage: scripts/bench-registration.sh BEFORE_BIN AFTER_BIN [OUT] [ROUNDS]
# Needs out/synth-lmo-val (scripts/synth-lmo.sh --val) and ../shared/data/ycbv.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
before="${1:?usage: scripts/bench-registration.sh BEFORE_BIN AFTER_BIN [OUT] [ROUNDS]}"
after="${2:?usage: scripts/bench-registration.sh BEFORE_BIN AFTER_BIN [OUT] [ROUNDS]}"
out="${3:-runs/bench-registration}"
rounds="${4:-2}"
data="${BIPOSE_SHARED_DATA:-$root/../shared/data}"
mkdir -p "$out"
echo "start $(date -u +%H:%M:%S) load $(cut -d' ' -f1-3 /proc/loadavg)"
for round in $(seq 1 "$rounds"); do
  for set in lmo ycbv; do
    if [ "$set" = lmo ]; then
      ds=(--dataset bop:out/synth-lmo-val --no-bop-ar); ck=weights/synth-lmo
    else
      ds=(--dataset ycbv --root "$data/ycbv"); ck=weights/ycbv
    fi
    for row in wide seeded; do
      init=network; [ "$row" = seeded ] && init=seeded
      for build in before after; do
        bin="$before"; [ "$build" = after ] && bin="$after"
        dir="$out/$set-$row-$build-$round"
        "$bin" eval "${ds[@]}" --checkpoint "$ck" --set pose.icp=true --set "pose.icp_init=$init" \
          --out "$dir" > "$dir.log" 2>&1
        ms=$(grep -o '[0-9.]* ms of it registration' "$dir.log" | cut -d' ' -f1)
        acc=$(grep '^| ALL' "$dir/table.md" | cut -d'|' -f7,10)
        echo "$round $set $row $build ${ms} ms |$acc | load $(cut -d' ' -f1 /proc/loadavg)"
      done
    done
  done
done
echo "end $(date -u +%H:%M:%S)"
