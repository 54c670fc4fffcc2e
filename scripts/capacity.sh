#!/usr/bin/env bash
# Capacity against speed, at equal wall time: the paper's recipe (row `on` of
# scripts/ablation-tables.sh: configs/synth-lmo-paper.json, preset tiny) against the same recipe
# with tiny's head widths ×4 (row `heads4`) and with preset `small` (row `small`). Each of the two
# trains as long as tiny takes for TINY_SAMPLES samples (default 240 000, the budget of the
# Tables IV–VI runs), scored network alone on out/synth-lmo-val like every ablation row.
#
#   1. probe: every row trains PROBE samples (default 800) on 1 thread, ROUNDS times (default 2),
#      the rows alternated so that a change of the host's speed hits them alike; a row's rate is
#      the median of its rounds (samples/s of the training loop, from metrics.jsonl). OUT/probe.tsv.
#   2. budgets: a row's samples = TINY_SAMPLES × its rate / tiny's rate, in whole epochs of
#      PER_EPOCH (default 8000), lr ×0.1 from 26/30 of its epochs, as tiny. OUT/budgets.tsv.
#   3. the rows train side by side, one thread each (scripts/ablation-tables.sh OUT ROW with that
#      budget, seeds SEEDS, default "1 2", one after the other), then one table of both.
# Tiny's own row is `on` at 240 000 samples (BENCHMARKS.md: 68.5 / 67.75 %); ON=1 retrains it here too.
# Run it with nothing else on the cores: the probe is a speed measurement. A stopped script picks up
# where it was (probe.tsv, budgets.tsv and finished runs are reused).
#
# Usage: scripts/capacity.sh [OUT]   (default runs/capacity); PROBE_ONLY=1 stops after step 2.
set -euo pipefail
set -f # the --set values hold brackets: no globbing
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
out="${1:-runs/capacity}"
bin="${BIN:-./target/release/bipose}"
probe="${PROBE:-800}"
rounds="${ROUNDS:-2}"
tiny_samples="${TINY_SAMPLES:-240000}"
per_epoch="${PER_EPOCH:-8000}"
export BIN="$bin" SEEDS="${SEEDS:-1 2}"
command -v jq >/dev/null || { echo "capacity: needs jq" >&2; exit 1; }
mkdir -p "$out"

# NAME|--set assignments of each row, as scripts/ablation-tables.sh trains it (with its EXTRA_SET)
mapfile -t rows < <(PRINT_SETS=1 scripts/ablation-tables.sh "$out" on heads4 small)

if [ ! -s "$out/probe.tsv" ]; then
  : > "$out/probe.tmp"
  for round in $(seq 1 "$rounds"); do
    for r in "${rows[@]}"; do
      name="${r%%|*}"; sets=()
      for s in ${r#*|}; do sets+=(--set "$s"); done
      dir="$out/probe-$name-$round"
      rm -rf "$dir"
      RAYON_NUM_THREADS=1 "$bin" train --config configs/synth-lmo-paper.json \
        --set train.epochs=1 --set "train.samples_per_epoch=$probe" \
        --set train.val_samples=8 "${sets[@]}" --out "$dir" > "$dir.log" 2>&1 \
        || { echo "capacity: probe $name failed, see $dir.log" >&2; exit 1; }
      rate="$(tail -n 1 "$dir/metrics.jsonl" | jq -r '.samples_per_s')"
      printf '%s\t%s\t%s\t%s\n' "$name" "$round" "$rate" "$(cut -d' ' -f1 /proc/loadavg)" | tee -a "$out/probe.tmp"
    done
  done
  mv "$out/probe.tmp" "$out/probe.tsv"
fi

median() { # name → the median samples/s of its probe rounds
  awk -F'\t' -v n="$1" '$1 == n { print $3 }' "$out/probe.tsv" | sort -g |
    awk '{ v[NR] = $1 } END { if (NR % 2) print v[(NR + 1) / 2]; else print (v[NR / 2] + v[NR / 2 + 1]) / 2 }'
}
tiny_rate="$(median on)"
if [ ! -s "$out/budgets.tsv" ]; then
  : > "$out/budgets.tmp"
  for r in "${rows[@]}"; do
    name="${r%%|*}"; rate="$(median "$name")"
    awk -v n="$name" -v r="$rate" -v t="$tiny_rate" -v s="$tiny_samples" -v p="$per_epoch" 'BEGIN {
      e = int(s * r / t / p + 0.5); if (e < 2) e = 2
      d = int(e * 26 / 30 + 0.5); if (d >= e) d = e - 1
      printf "%s\t%.2f\t%.3f\t%d\t%d\t%d\n", n, r, r / t, e, d, e * p }' >> "$out/budgets.tmp"
  done
  mv "$out/budgets.tmp" "$out/budgets.tsv"
fi
echo "capacity: row, samples/s (1 thread), × tiny, epochs, lr drop, samples" >&2
cat "$out/budgets.tsv" >&2
[ "${PROBE_ONLY:-0}" = 1 ] && exit 0

want=(heads4 small)
[ "${ON:-0}" = 1 ] && want=(on "${want[@]}")
pids=()
for name in "${want[@]}"; do
  IFS=$'\t' read -r _ _ _ epochs drop _ < <(awk -F'\t' -v n="$name" '$1 == n' "$out/budgets.tsv")
  EPOCHS="$epochs" LR_DROP="$drop" PER_EPOCH="$per_epoch" JOBS=1 \
    scripts/ablation-tables.sh "$out" "$name" > "$out/$name.queue.log" 2>&1 &
  pids+=($!)
done
status=0
for p in "${pids[@]}"; do wait "$p" || status=1; done
SCORE_ONLY=1 scripts/ablation-tables.sh "$out" "${want[@]}"
exit "$status"
