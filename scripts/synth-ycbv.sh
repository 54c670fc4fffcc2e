#!/usr/bin/env bash
# Benchmark set `synth-ycbv`: the 21 textured YCB-Video meshes rendered by the synthetic
# generator with the YCB-Video camera, objects resting on a table plane (upright or on one of
# their other faces), 0.5–1.3 m away, other YCB objects and primitives as occluders until each
# target's visib_fract lies in 0.4–1.0 (configs/synth-ycbv.json).
# Test split: 40 frames per object, seed 1049 (what `bipose train` renders into out/synth-ycbv).
#
# Usage: scripts/synth-ycbv.sh [OUT]          (default OUT: out/synth-ycbv)
#        scripts/synth-ycbv.sh --val [OUT]    the synthetic validation split: 20 frames per
#                                             object, seed 2049 (default OUT: out/synth-ycbv-val);
#                                             settings are chosen on it and on the real video 49
# Needs the YCB-V meshes at $BIPOSE_SHARED_DATA/ycbv/models (default ../shared/data).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${BIPOSE_SHARED_DATA:-$root/../shared/data}"
seed=1049 count=40 out="$root/out/synth-ycbv"
if [ "${1:-}" = --val ]; then
  seed=2049 count=20 out="$root/out/synth-ycbv-val"
  shift
fi
out="${1:-$out}"
models="$data/ycbv/models"
if [ ! -d "$models" ]; then
  echo "synth-ycbv: $models not found" >&2
  exit 1
fi
cd "$root"
bin="${BIN:-./target/release/bipose}"
[ -x "$bin" ] || cargo build --release -p bipose
"$bin" synth --config configs/synth-ycbv.json --models "$models" \
  --test "$count" --seed "$seed" --out "$out"
