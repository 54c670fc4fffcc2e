#!/usr/bin/env bash
# Benchmark set `synth-lm`: the 8 LM-O meshes rendered by the synthetic
# generator, no occluders (every target fully visible).
# Test split: 200 frames per object (scene id = object id), seed 1001 (fixed, so
# every run writes the same bytes). Training data is not stored: it is rendered
# on the fly during training with `bipose_synth::render_training_sample`,
# from the same configuration (OUT/synth_config.json) and seed, in the `Online`
# seed domain, which never coincides with the stored test frames.
#
# Usage: scripts/synth-lm.sh [OUT]          (from anywhere; default OUT: out/synth-lm)
#        scripts/synth-lm.sh --val [OUT]    the validation split that ICP settings are chosen on:
#                                            50 frames per object, seed 2001 (default OUT:
#                                            out/synth-lm-val); never used for the published table
# Needs the LM-O models at $BIPOSE_SHARED_DATA/lmo/models (default ../shared/data).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${BIPOSE_SHARED_DATA:-$root/../shared/data}"
seed=1001 count=200 out="$root/out/synth-lm"
if [ "${1:-}" = --val ]; then
  seed=2001 count=50 out="$root/out/synth-lm-val"
  shift
fi
out="${1:-$out}"
models="$data/lmo/models"
if [ ! -d "$models" ]; then
  echo "synth-lm: $models not found" >&2
  exit 1
fi
cd "$root"
cargo run --release -p bipose-synth --example synth_dataset -- \
  --models "$models" --out "$out" --train 0 --test "$count" --seed "$seed"
