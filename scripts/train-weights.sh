#!/usr/bin/env bash
# Reproduces the shipped checkpoints weights/synth-lm and weights/synth-lmo: the same stages,
# the same --resume overrides, one thread (results are bit-identical for a fixed seed and
# thread count; --resume continues bit-exactly). Each stage resumes the previous one's last/.
#
# Usage: scripts/train-weights.sh SET        SET: synth-lm | synth-lmo
#
# synth-lmo (since 2026-12-22; PSN on rotation-invariant descriptors, distance-only PPF target):
#   stage 1  epochs 0–29  configs/synth-lmo.json with train.epochs=30: lr 1e-3, 1e-4 for 26–29,
#                         window renders (this is run psn-inv-d-s1 of scripts/ablation-tables.sh
#                         at 240 000 samples, committed as weights/in-progress/psn-inv-d-240k-s1,
#                         in history at e718982)
#   stage 2  epochs 30–39 the config as committed: lr 1e-3 for 30–36, 1e-4 for 37–39
#   stage 3  epochs 40–75 (2026-12-25, 2 threads): lr 1e-3 for 40–49 and 56–69, 1e-4 for 50–55
#                         and 70–75
#   One `bipose train --config configs/synth-lmo.json` runs the same 76 epochs with the same
#   learning rates (later milestones do not change earlier epochs); stages 1–2 ran on 1 thread,
#   stage 3 on 2, so only the same split reproduces the bits.
#
# synth-lm (since 2026-12-22; the same attention as synth-lmo):
#   stage 1  epochs 0–29  configs/synth-lm.json with train.epochs=30: lr 1e-3, 1e-4 for 26–29,
#                         window renders (the recipe of scripts/ablation-tables.sh at 240 000
#                         samples), 1 thread
#   stage 2  epochs 30–45 (2026-12-25, 2 threads): lr 1e-3 for 30–39, 1e-4 for 40–45
#
# An epoch is 8000 samples. synth-lm's best/ is the last epoch's weights (last/ without Adam's
# state); synth-lmo's is epoch 70, the best of the 32-sample validation of its run.
# The schedules are the configs' (later milestones do not change earlier epochs); the thread
# split of the stages is what reproduces the bits. Scored with
# scripts/eval-weights.sh on the 400-frame validation splits. Run folder: runs/weights-SET.
# Renders out/SET-val (scripts/SET.sh --val) if it is missing, for scripts/eval-weights.sh.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
set_name="${1:?usage: scripts/train-weights.sh synth-lm|synth-lmo}"
case "$set_name" in synth-lm|synth-lmo) ;; *) echo "train-weights: unknown set $set_name" >&2; exit 2 ;; esac
bin="${BIN:-./target/release/bipose}"
run="runs/weights-$set_name"
val="out/$set_name-val"
[ -d "$val" ] || scripts/"$set_name".sh --val
export RAYON_NUM_THREADS=1
if [ "$set_name" = synth-lmo ]; then
  if [ ! -f "$run/last/state.json" ]; then
    "$bin" train --config configs/synth-lmo.json --set train.epochs=30 --out "$run"
  fi
  "$bin" train --resume "$run" --set train.epochs=40
  RAYON_NUM_THREADS=2 "$bin" train --resume "$run" --set train.epochs=76
  exit 0
fi
if [ ! -f "$run/last/state.json" ]; then
  "$bin" train --config configs/synth-lm.json --set train.epochs=30 --out "$run"
fi
RAYON_NUM_THREADS=2 "$bin" train --resume "$run" --set train.epochs=46
