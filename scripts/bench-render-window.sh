#!/usr/bin/env bash
# Training samples/s with full-frame and window renders (dataset.render_window), alternated:
# for each preset, ROUNDS rounds of (full, window), one epoch of SAMPLES samples each, on the
# synth-lmo config (frame_reuse 4, occluders), 1 thread. Prints one line per run with the
# epoch's samples/s (from metrics.jsonl) and the load average. Run it with nothing else busy.
#
# Usage: scripts/bench-render-window.sh [SAMPLES] [ROUNDS] [PRESETS...]
#        defaults: 1600 2 tiny small.  Needs out/synth-lmo-val (scripts/synth-lmo.sh --val).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
samples="${1:-1600}"; rounds="${2:-2}"; shift 2 || true
presets=("$@"); [ ${#presets[@]} -gt 0 ] || presets=(tiny small)
bin="${BIN:-./target/release/bipose}"
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
for p in "${presets[@]}"; do
  for r in $(seq 1 "$rounds"); do
    for win in false true; do
      out="$tmp/$p-$r-$win"
      RAYON_NUM_THREADS=1 "$bin" train --config configs/synth-lmo-paper.json --root out/synth-lmo-val \
        --out "$out" --set model.preset="$p" --set train.epochs=1 \
        --set train.samples_per_epoch="$samples" --set train.val_samples=8 \
        --set dataset.render_window="$win" > "$out.log" 2>&1
      sps=$(python3 -c "import json,sys; print('%.1f' % json.loads(open(sys.argv[1]).readline())['samples_per_s'])" "$out/metrics.jsonl")
      echo "preset $p round $r render_window=$win: $sps samples/s (load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%H:%M:%S))"
    done
  done
done
