#!/usr/bin/env bash
# Training samples/s of two builds, alternated: ROUNDS rounds of (BEFORE, AFTER), one epoch of
# SAMPLES samples of CONFIG each, on THREADS threads, in fresh run folders. Prints one line per
# run (the epoch's samples/s and loss from metrics.jsonl, the load average), then the medians and
# AFTER / BEFORE. The same seed trains the same samples, so equal losses show that the builds
# train the same thing. Run it with nothing else busy.
#
# Usage: scripts/bench-train-speed.sh BEFORE_BIN AFTER_BIN [CONFIG] [SAMPLES] [ROUNDS] [THREADS]
#        defaults: configs/synth-ycbv-smooth.json 1600 3 2
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
before="${1:?usage: scripts/bench-train-speed.sh BEFORE_BIN AFTER_BIN [CONFIG] [SAMPLES] [ROUNDS] [THREADS]}"
after="${2:?usage: scripts/bench-train-speed.sh BEFORE_BIN AFTER_BIN [CONFIG] [SAMPLES] [ROUNDS] [THREADS]}"
config="${3:-configs/synth-ycbv-smooth.json}"; samples="${4:-1600}"; rounds="${5:-3}"; threads="${6:-2}"
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
echo "CPU: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $config, $samples samples, $threads threads"
declare -A runs
for r in $(seq 1 "$rounds"); do
  for which in before after; do
    bin="$before"; [ "$which" = after ] && bin="$after"
    out="$tmp/$which-$r"
    RAYON_NUM_THREADS="$threads" "$bin" train --config "$config" --out "$out" \
      --set train.epochs=1 --set train.samples_per_epoch="$samples" --set train.val_samples=8 \
      > "$out.log" 2>&1
    line=$(python3 -c "import json,sys; m=json.loads(open(sys.argv[1]).readline()); print('%.1f %.6f' % (m['samples_per_s'], m['loss']))" "$out/metrics.jsonl")
    runs[$which]="${runs[$which]:-} ${line%% *}"
    echo "$which round $r: ${line%% *} samples/s, loss ${line##* } (load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%H:%M:%S))"
  done
done
python3 - "${runs[before]}" "${runs[after]}" <<'PY'
import statistics, sys
b = statistics.median(map(float, sys.argv[1].split())); a = statistics.median(map(float, sys.argv[2].split()))
print(f"median: before {b:.1f}, after {a:.1f} samples/s; after / before {a / b:.2f}x")
PY
