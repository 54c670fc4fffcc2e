#!/usr/bin/env bash
# The swap test on a real YCB-Video video: for one object, the network alone (the paper's
# method, `bipose infer --no-icp`) on each frame with the real or the rendered colour of the
# object under the real or the rendered depth (rendered = the textured mesh at the GT pose,
# inside the GT label; tests/real_frame_swaps.rs of bipose-synth writes the inputs), and under
# the rendered depth after the sensor model's surface smoothing (SMOOTH px, default 5). Prints
# the rotation error (degrees) per frame and input, and the count under 30°. If the rendered
# inputs fix what the real ones get wrong, the renderer is the gap; if they do not, the network is.
#
# Usage: scripts/real-frame-swaps.sh CHECKPOINT OBJECT [VIDEO] [OUT]
#   e.g. scripts/real-frame-swaps.sh weights/ycbv 6 0049 runs/swaps
# Needs python3, a release build and ../shared/data/ycbv ($BIPOSE_SHARED_DATA).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
ck="${1:?usage: scripts/real-frame-swaps.sh CHECKPOINT OBJECT [VIDEO] [OUT]}"
obj="${2:?usage: scripts/real-frame-swaps.sh CHECKPOINT OBJECT [VIDEO] [OUT]}"
video="${3:-0049}"
out="${4:-runs/swaps-$obj-$video}"
data="${BIPOSE_SHARED_DATA:-$root/../shared/data}"
bin="${BIN:-./target/release/bipose}"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
SWAP_OUT="$out" SWAP_OBJ="$obj" SWAP_VIDEO="$video" SWAP_SMOOTH="${SMOOTH:-5}" \
  cargo test -q --release -p bipose-synth --test real_frame_swaps -- --ignored write_swap_inputs >/dev/null
# The YCB-V "uw" camera of every frame here (SOURCE.md of the data), depth in 0.1 mm.
cat > "$out/camera.json" <<'JSON'
{"fx": 1066.778, "fy": 1067.487, "cx": 312.987, "cy": 241.311, "width": 640, "height": 480, "depth_scale": 0.1}
JSON
angle() { # rotation error between gt_rotation.txt and the pose JSON on stdin
  python3 -c '
import json, math, sys
g = [float(v) for v in open(sys.argv[1]).read().split()]
e = [float(v) for v in json.load(sys.stdin)["R"]]
tr = sum(g[3 * i + k] * e[3 * i + k] for i in range(3) for k in range(3))
print(round(math.degrees(math.acos(max(-1.0, min(1.0, (tr - 1) / 2))))))' "$1"
}
printf '| frame | real colour, real depth | rendered colour, real depth | real colour, rendered depth | rendered colour, rendered depth | real colour, rendered depth smoothed |\n|---|---:|---:|---:|---:|---:|\n'
declare -A ok
for dir in "$out"/"$video"-*/; do
  entry=$(cat "$dir/entry.txt"); frame=${entry#*/}
  row="| $entry |"
  for combo in real:real albedo:real real:render albedo:render real:smooth; do
    rgb=${combo%%:*}; dep=${combo#*:}
    case "$dep" in
      real) dpath="$data/ycbv/data/$video/$frame-depth.png" ;;
      render) dpath="$dir/depth_render.png" ;;
      *) dpath="$dir/depth_smooth.png" ;;
    esac
    a=$("$bin" infer --checkpoint "$ck" --rgb "$dir/$rgb.png" --depth "$dpath" --mask "$dir/mask.png" \
          --camera "$out/camera.json" --object "$obj" --no-icp 2>/dev/null | angle "$dir/gt_rotation.txt")
    row="$row $a |"
    [ "$a" -lt 30 ] && ok[$combo]=$(( ${ok[$combo]:-0} + 1 ))
  done
  echo "$row"
done
n=$(ls -d "$out"/"$video"-*/ | wc -l)
echo "| under 30° (of $n) | ${ok[real:real]:-0} | ${ok[albedo:real]:-0} | ${ok[real:render]:-0} | ${ok[albedo:render]:-0} | ${ok[real:smooth]:-0} |"
