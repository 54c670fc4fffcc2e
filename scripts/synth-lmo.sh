#!/usr/bin/env bash
# Benchmark set `synth-lmo`: the 8 LM-O meshes rendered by the synthetic
# generator, occluders placed until each target's visib_fract lies in 0.3–0.9 (LM-O-like).
# Test split: 200 frames per object (scene id = object id), seed 1002 (fixed, so
# every run writes the same bytes). Training data is not stored: it is rendered
# on the fly during training with `bipose_synth::render_training_sample`,
# from the same configuration (OUT/synth_config.json) and seed, in the `Online`
# seed domain, which never coincides with the stored test frames.
#
# Usage: scripts/synth-lmo.sh [OUT]          (from anywhere; default OUT: out/synth-lmo)
#        scripts/synth-lmo.sh --val [OUT]    the validation split that ICP settings are chosen on:
#                                            50 frames per object, seed 2002 (default OUT:
#                                            out/synth-lmo-val); never used for the published table
# Needs the LM-O models at $BIPOSE_SHARED_DATA/lmo/models (default ../shared/data).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${BIPOSE_SHARED_DATA:-$root/../shared/data}"
seed=1002 count=200 out="$root/out/synth-lmo"
if [ "${1:-}" = --val ]; then
  seed=2002 count=50 out="$root/out/synth-lmo-val"
  shift
fi
out="${1:-$out}"
models="$data/lmo/models"
if [ ! -d "$models" ]; then
  echo "synth-lmo: $models not found" >&2
  exit 1
fi
cd "$root"
cargo run --release -p bipose-synth --example synth_dataset -- \
  --models "$models" --out "$out" --train 0 --test "$count" --seed "$seed" --visib 0.3..0.9
