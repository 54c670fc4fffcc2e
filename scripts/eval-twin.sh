#!/usr/bin/env bash
# The sim-to-real gap per object on identical scenes: a checkpoint's network alone (no
# registration) on the real YCB-Video video and on its rendered twins (the same frames, GT poses,
# label masks and occlusion, the GT objects' pixels rendered by the generator: texture colour,
# and clean depth or the fitted sensor model with surface smoothing; see the ignored test
# `write_rendered_twin` in crates/synth/tests/real_frame_swaps.rs). Prints one markdown row per
# checkpoint: ADD(-S) AUC per object on real / clean twin / sensor-model twin, and the largest
# |twin − real| per object. With ROWS=3 it also scores registration alone (our multi-start ICP from
# the scene centroid, no network) and the default (network + seeded registration) on the same three
# splits and prints the three rows (ADD(-S) AUC over all instances, real / clean / sensor model).
#
# Usage: [ROWS=3] scripts/eval-twin.sh OUT CHECKPOINT...   (VIDEO=0049 by default)
# Needs a release build and ../shared/data/ycbv ($BIPOSE_SHARED_DATA).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
out="${1:?usage: scripts/eval-twin.sh OUT CHECKPOINT...}"; shift
[ $# -gt 0 ] || { echo "eval-twin: no checkpoint" >&2; exit 1; }
video="${VIDEO:-0049}"
data="${BIPOSE_SHARED_DATA:-$root/../shared/data}"
bin="${BIN:-./target/release/bipose}"
for noise in clean smooth; do
  twin="out/twin-$video-$noise"
  if [ ! -f "$twin/image_sets/val.txt" ]; then
    TWIN_OUT="$root/$twin" TWIN_NOISE="$noise" TWIN_VIDEO="$video" cargo test --release -q \
      -p bipose-synth --test real_frame_swaps -- --ignored write_rendered_twin >/dev/null
  fi
done
mkdir -p "$out"
rows=("network|--no-icp")
if [ "${ROWS:-1}" = 3 ]; then
  rows+=("register|--set pose.icp=true --set pose.icp_init=centroid"
         "default|--set pose.icp=true --set pose.icp_init=seeded")
fi
for ck in "$@"; do
  tag="$(echo "$ck" | tr '/.' '__')"
  for split in real clean smooth; do
    r="$data/ycbv"; [ "$split" != real ] && r="out/twin-$video-$split"
    for row in "${rows[@]}"; do
      name="$out/$tag-$split-${row%%|*}"
      # shellcheck disable=SC2086 # the row's options are words
      "$bin" eval --dataset ycbv --root "$r" --checkpoint "$ck" ${row#*|} --out "$name" > "$name.log" 2>&1
    done
  done
  python3 - "$ck" "$out/$tag" "${#rows[@]}" <<'PY'
import json, sys
ck, base, n_rows = sys.argv[1], sys.argv[2], int(sys.argv[3])
splits = ("real", "clean", "smooth")
def table(split, row):
    return json.load(open(f"{base}-{split}-{row}/table.json"))
t = {s: table(s, "network") for s in splits}
objs = [r["label"] for r in t["real"]["rows"]]
auc = {s: {r["label"]: r["ad_auc_pct"] for r in t[s]["rows"]} | {"ALL": t[s]["all"]["ad_auc_pct"]} for s in t}
cells = [f"{auc['real'][o]:.2f} / {auc['clean'][o]:.2f} / {auc['smooth'][o]:.2f}" for o in objs + ["ALL"]]
gap = max(max(abs(auc[s][o] - auc["real"][o]) for s in ("clean", "smooth")) for o in objs)
print("| checkpoint | " + " | ".join(objs) + " | ALL | largest per-object gap |")
print("|---|" + "---:|" * (len(objs) + 2))
print(f"| `{ck}` | " + " | ".join(cells) + f" | {gap:.1f} |")
if n_rows == 3:
    print(f"| `{ck}`: row | real | clean twin | sensor-model twin |")
    print("|---|---:|---:|---:|")
    for row, name in (("network", "network alone"), ("register", "registration alone"), ("default", "network + registration")):
        print(f"| {name} | " + " | ".join(f"{table(s, row)['all']['ad_auc_pct']:.2f}" for s in splits) + " |")
PY
done
