#!/usr/bin/env bash
# Runs one cargo-fuzz target for a fixed time at low priority and prints the
# libFuzzer final statistics. Works on the stable toolchain (no nightly needed):
# RUSTC_BOOTSTRAP=1 unlocks the -Z flags cargo-fuzz passes, `-s none` skips the
# sanitizer (ASan needs nightly -Zsanitizer and the readers are safe Rust), and
# `-a` keeps debug assertions on so integer overflow panics are caught.
#
# Usage: scripts/fuzz-run.sh TARGET [SECONDS]      (from anywhere)
#   TARGET  ply | obj | bop_json | meta_mat | results_csv | depth_png | gt_yml |
#           detections_json | keyframes | checkpoint
#   SECONDS run time, default 600
# FUZZ_FORK=1: libFuzzer fork mode that keeps going after a crash (each crash
# is still written to fuzz/artifacts/TARGET/), used once a first bug is known.
# Seeds: scripts/fuzz-seeds.sh (run once; this script runs it when the corpus is missing).
# Log: fuzz/target/logs/TARGET.log; crashes: fuzz/artifacts/TARGET/.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
target="${1:?usage: fuzz-run.sh TARGET [SECONDS]}"
secs="${2:-600}"
case "$target" in
  ply) max_len=65536 ;;
  obj) max_len=65536 ;;
  bop_json) max_len=16384 ;;
  meta_mat) max_len=8192 ;;
  results_csv) max_len=16384 ;;
  depth_png) max_len=131072 ;;
  gt_yml) max_len=16384 ;;
  detections_json) max_len=65536 ;;
  keyframes) max_len=16384 ;;
  # the shipped weights.safetensors seed is 1.2 MB
  checkpoint) max_len=1300000 ;;
  *) echo "unknown target $target" >&2; exit 2 ;;
esac
[ -d "$root/fuzz/corpus/$target" ] || "$root/scripts/fuzz-seeds.sh"
mkdir -p "$root/fuzz/target/logs"
# Path-based readers write each input here (tmpfs when available).
if [ -d /dev/shm ]; then export BIPOSE_FUZZ_TMP=/dev/shm; fi
cd "$root/fuzz"
RUSTC_BOOTSTRAP=1 nice -n 19 cargo fuzz run "$target" -s none -a -- \
  -max_total_time="$secs" -max_len="$max_len" -rss_limit_mb=2048 -malloc_limit_mb=2048 \
  -timeout=10 -print_final_stats=1 ${FUZZ_FORK:+-fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1} 2>&1 | tee "$root/fuzz/target/logs/$target.log" | grep -E "DONE|stat::|ERROR|panicked|crash-|SUMMARY|exec/s: .*time: " | tail -n 40 || true
