#!/usr/bin/env bash
# Ablation "attention on vs off", 2 seeds each, on synth-lmo: the `on` and `off` rows of
# scripts/ablation-tables.sh (on = configs/synth-lmo-paper.json, the paper's attention; off =
# model.attention.source=none, BiCo-Net), with this script's older defaults: EPOCHS=3,
# PER_EPOCH=4000, full-frame renders (EXTRA_SET empty). The published 80 000-sample rows used
# `EPOCHS=10 PER_EPOCH=8000 EXTRA_SET=dataset.render_window=true`.
#
# Usage: scripts/ablation-attention.sh [OUT]   (default runs/ablation-attention)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
export EPOCHS="${EPOCHS:-3}" PER_EPOCH="${PER_EPOCH:-4000}" EXTRA_SET="${EXTRA_SET-}"
exec "$root/scripts/ablation-tables.sh" "${1:-runs/ablation-attention}" on off
