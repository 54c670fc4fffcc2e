#!/bin/bash
# bipose's network against PyTorch on this machine, in one run: the `bench` example and the
# PyTorch timing reference alternated for three rounds (presets `paper` and `cpu`; PyTorch
# with the broadcast globals concatenated ("naive") and folded into a bias ("folded")), then one
# table of medians with the ratio PyTorch-folded time / bipose time per row (> 1: bipose is
# faster). The last line is the worst ratio. Run from the project root with nothing else on the
# machine:
#
#   scripts/bench-vs-torch.sh [OUTDIR]        (default runs/bench-vs-torch)
#
# Needs the timing reference at $TORCH_REF (default ../shared/bench/torch_ref) and a Python with
# torch ≥ 2.1 and numpy at $VENV/bin/python (default ../torch-venv; see the reference's README).
set -euo pipefail
ref=${TORCH_REF:-../shared/bench/torch_ref}
venv=${VENV:-../torch-venv}
out=${1:-runs/bench-vs-torch}
if [ ! -f "$ref/side_by_side.sh" ]; then
  echo "no PyTorch timing reference at $ref (set TORCH_REF)" >&2
  exit 2
fi
if ! "$venv/bin/python" -c "import torch, numpy" 2>/dev/null; then
  echo "no torch + numpy in $venv/bin/python (set VENV; see $ref/README.md)" >&2
  exit 2
fi
cargo build --release -p bipose-model --example bench >&2
rm -rf "$out"
mkdir -p "$out"
cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')
echo "CPU: $cpu; load at start: $(cut -d' ' -f1-3 /proc/loadavg)" | tee "$out/header.txt"
VENV=$venv bash "$ref/side_by_side.sh" "$out" >&2
python3 - "$out" <<'EOF'
import json, re, statistics, sys
out = sys.argv[1]
med = statistics.median
text = open(f"{out}/bipose.txt").read()
ours = {}
for block in re.split(r"^== round", text, flags=re.M)[1:]:
    preset = block.split()[2]
    def grab(pat):
        m = re.search(pat, block)
        return float(m.group(1)) if m else None
    for key, pat in [
        ("infer total", r"inference \(median[^)]*\): network [\d.]+ ms, pose step [\d.]+ ms, total ([\d.]+) ms"),
        ("network forward", r"inference \(median[^)]*\): network ([\d.]+) ms"),
        ("pose step", r"pose step ([\d.]+) ms, total"),
        ("train step, 1 sample", r"training, 1 sample[^:]*: .*step ([\d.]+) ms"),
        ("train step per sample, 2 in parallel", r"= ([\d.]+) ms per sample"),
    ]:
        v = grab(pat)
        if v is not None:
            ours.setdefault((preset, key), []).append(v)
torch = {}
for line in open(f"{out}/torch.jsonl"):
    r = json.loads(line)
    kind = "folded" if r["fold"] else "naive"
    if r["task"] == "infer":
        rows = {"infer total": r["total_ms"], "network forward": r["fwd_ms"], "pose step": r["pose_ms"]}
    else:
        rows = {"train step, 1 sample": r["step_ms_per_sample"],
                "train step per sample, 2 in parallel": r["step_ms_per_sample"]}
    for key, v in rows.items():
        torch.setdefault((r["config"], key, kind), []).append(v)
print()
print("| preset | row | bipose ms | PyTorch naive ms | PyTorch folded ms | folded / bipose |")
print("|---|---|---:|---:|---:|---:|")
worst = None
for (preset, key), vs in sorted(ours.items()):
    b = med(vs)
    n = torch.get((preset, key, "naive"))
    f = torch.get((preset, key, "folded"))
    ratio = med(f) / b if f else None
    print(f"| {preset} | {key} | {b:.1f} | {med(n) if n else float('nan'):.1f} | "
          f"{med(f) if f else float('nan'):.1f} | {ratio:.2f}× |" if ratio else
          f"| {preset} | {key} | {b:.1f} | - | - | - |")
    if ratio and (worst is None or ratio < worst[0]):
        worst = (ratio, f"{preset} {key}")
print()
print(open(f"{out}/header.txt").read().strip() + "; load at end: " + open("/proc/loadavg").read().split()[0])
print(f"worst ratio: {worst[0]:.2f}× ({worst[1]})" if worst else "worst ratio: none measured")
EOF
