#!/usr/bin/env bash
# Crash-safety and determinism check of `bipose train` (RELIABILITY.md §4).
#
# 1. Reference: one uninterrupted training run of the `tiny` demo config.
# 2. Determinism: a second uninterrupted run with the same seed and thread
#    count must give bit-identical weights (cmp of weights.safetensors), and
#    a run with another thread count is compared too (reported, not required).
#    Weights are compared tensor by tensor (name, dtype, shape, bytes): the
#    safetensors files themselves are not byte-reproducible, because the JSON
#    header's key order changes from run to run.
# 3. Kill/resume: the same run is started, killed with SIGKILL at a random
#    moment, and continued with `--resume`, at least KILLS times. After every
#    kill the checkpoint must be loadable (`--resume --stop-after 0` succeeds
#    whenever last/ exists), and the finished run must be bit-identical to the
#    reference (the trainer promises exact resume).
#
# Usage: scripts/kill-resume.sh [KILLS] [WORKDIR]
#   KILLS    number of SIGKILLs (default 20)
#   WORKDIR  scratch folder (default: a new mktemp -d folder)
#   BIPOSE_BIN   the CLI binary (default target/release/bipose; build it with
#                `cargo build --release -p bipose` first)
#   RAYON_NUM_THREADS  thread count of the reference / killed runs (default 2)
#   KILL_MAX_MS  upper end of the random kill delay above 50 ms (default 1200)
# Exit status 0 when every check passes; the log says which failed.
set -uo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
kills="${1:-20}"
work="${2:-$(mktemp -d -t bipose-kill-resume-XXXXXX)}"
bin="${BIPOSE_BIN:-$root/target/release/bipose}"
threads="${RAYON_NUM_THREADS:-2}"
[ -x "$bin" ] || { echo "kill-resume: $bin not found (cargo build --release -p bipose)" >&2; exit 2; }
mkdir -p "$work"
cd "$work"
# Small but several epochs, no validation (so best/ is not involved), fixed seed.
sets=(--set train.epochs=100 --set train.samples_per_epoch=16 --set train.val_samples=0 --set train.seed=7)
cfg="$root/configs/demo.json"
fail=0
# A run has a checkpoint when last/ exists, or last.old<pid>/ (a kill between the
# trainer's two renames; `RunDir::checkpoint` falls back to it).
has_ckpt() { [ -d "$1/last" ] || compgen -G "$1/last.old*" >/dev/null; }
train() { RAYON_NUM_THREADS="$1" "$bin" train "${@:2}" >>"$work/train.log" 2>&1; }
# same_tensors A B: exit 0 when two safetensors files hold the same tensors bit for bit.
same_tensors() {
  python3 - "$1" "$2" <<'PY'
import json, struct, sys
def load(p):
    b = open(p, "rb").read()
    n = struct.unpack("<Q", b[:8])[0]
    h = json.loads(b[8:8 + n])
    d = b[8 + n:]
    return {k: (v["dtype"], v["shape"], d[v["data_offsets"][0]:v["data_offsets"][1]]) for k, v in h.items() if k != "__metadata__"}
a, b = load(sys.argv[1]), load(sys.argv[2])
diff = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
sys.exit(1 if diff or not a else 0)
PY
}

echo "kill-resume: workdir $work, $kills kills, $threads threads"
t0=$(date +%s.%N)
train "$threads" --config "$cfg" "${sets[@]}" --out "$work/ref" || { echo "FAIL: reference run"; exit 1; }
t1=$(date +%s.%N)
ref_s=$(echo "$t1 - $t0" | bc)
echo "reference run: ${ref_s} s"

train "$threads" --config "$cfg" "${sets[@]}" --out "$work/ref2" || { echo "FAIL: second run"; exit 1; }
if same_tensors "$work/ref/last/weights.safetensors" "$work/ref2/last/weights.safetensors"; then
  echo "determinism: same seed, $threads threads: weights bit-identical"
else
  echo "FAIL determinism: same seed, $threads threads: weights differ"; fail=1
fi
other=$(( threads == 1 ? 2 : 1 ))
train "$other" --config "$cfg" "${sets[@]}" --out "$work/ref_t$other" || { echo "FAIL: run with $other threads"; exit 1; }
if same_tensors "$work/ref/last/weights.safetensors" "$work/ref_t$other/last/weights.safetensors"; then
  echo "determinism: $threads vs $other threads: weights bit-identical"
else
  echo "determinism: $threads vs $other threads: weights differ (allowed; see RELIABILITY.md)"
fi

run="$work/killed"
done_kills=0 starts=0 completed=0 bad=0
# Random kill delays between 0.05 s and 1.25 s (an invocation spends ~0.5 s starting
# up, then ~0.3 s per epoch here): early kills hit start-up and the first
# checkpoint write, later ones mid-epoch or mid-write.
max_ms="${KILL_MAX_MS:-1200}"
while [ "$done_kills" -lt "$kills" ] && [ "$starts" -lt $((kills * 3)) ]; do
  starts=$((starts + 1))
  if has_ckpt "$run"; then
    RAYON_NUM_THREADS="$threads" "$bin" train --resume "$run" >>"$work/train.log" 2>&1 &
  else
    RAYON_NUM_THREADS="$threads" "$bin" train --config "$cfg" "${sets[@]}" --out "$run" >>"$work/train.log" 2>&1 &
  fi
  pid=$!
  delay_ms=$(( 50 + RANDOM % max_ms ))
  sleep "$(printf '%d.%03d' $((delay_ms / 1000)) $((delay_ms % 1000)))"
  if kill -0 "$pid" 2>/dev/null; then
    kill -9 "$pid" 2>/dev/null
    wait "$pid" 2>/dev/null
    done_kills=$((done_kills + 1))
    state="-"; [ -f "$run/last/state.json" ] && state=$(tr -d '\n ' < "$run/last/state.json" | grep -o '"epochs_done":[0-9]*' | cut -d: -f2)
    # The checkpoint left behind must load: resume without training.
    if has_ckpt "$run"; then
      if ! RAYON_NUM_THREADS="$threads" "$bin" train --resume "$run" --stop-after 0 >>"$work/train.log" 2>&1; then
        echo "FAIL: kill $done_kills after ${delay_ms} ms left an unreadable checkpoint"; bad=$((bad + 1))
      fi
    fi
    echo "kill $done_kills after ${delay_ms} ms: epochs_done=${state}"
  else
    wait "$pid"; rc=$?
    [ "$rc" -eq 0 ] || { echo "FAIL: an uninterrupted invocation exited with $rc"; bad=$((bad + 1)); }
    completed=1
    break
  fi
done
# Finish the run.
if [ "$completed" -eq 0 ]; then
  if has_ckpt "$run"; then
    train "$threads" --resume "$run" || { echo "FAIL: final resume"; bad=$((bad + 1)); }
  else
    train "$threads" --config "$cfg" "${sets[@]}" --out "$run" || { echo "FAIL: final run"; bad=$((bad + 1)); }
  fi
fi
leftovers=$(find "$run" -maxdepth 1 \( -name '*.tmp*' -o -name '*.old*' \) | wc -l)
echo "kills: $done_kills, unreadable checkpoints: $bad, stale *.tmp<pid>/*.old<pid> folders left: $leftovers"
for f in weights.safetensors optimizer.safetensors state.json; do
  if { [ "$f" = state.json ] && cmp -s "$work/ref/last/$f" "$run/last/$f"; } ||
     { [ "$f" != state.json ] && same_tensors "$work/ref/last/$f" "$run/last/$f"; }; then
    echo "resumed run vs reference: $f bit-identical"
  else
    echo "FAIL: resumed run vs reference: $f differs"; fail=1
  fi
done
[ "$done_kills" -ge "$kills" ] || { echo "FAIL: only $done_kills kills landed (runs finished too fast)"; fail=1; }
[ "$bad" -eq 0 ] || fail=1
exit "$fail"
