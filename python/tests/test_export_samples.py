"""`bipose export-samples` → `python -m bipose_torch.train` → `bipose eval`, end to end on a tiny
procedural dataset: the shards are what the trainer reads, its checkpoint scores in bipose, and a
2-rank run with one rank killed mid-epoch resumes from its last checkpoint to the same weights as
an uninterrupted run (within the 2-rank vs 1-process tolerance).

Needs the `bipose` binary (`cargo build -p bipose`; `BIPOSE_BIN` names another); skips, saying so,
without it.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import PYDIR, ROOT, errors, record
from bipose_torch import safetensors_io as st
from bipose_torch.data import ShardSet

SAMPLES, SHARD, PER_EPOCH, EPOCHS = 256, 64, 96, 3


def _bipose():
    cands = [os.environ.get("BIPOSE_BIN")]
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    cands += [os.path.join(target, p, "bipose") for p in ("release", "debug")]
    found = [c for c in cands if c and os.path.isfile(c) and os.access(c, os.X_OK)]
    for c in sorted(found, key=os.path.getmtime, reverse=True):
        if subprocess.run([c, "export-samples", "--help"], capture_output=True).returncode == 0:
            return c
    why = "has no export-samples command (rebuild it)" if found else "is not built"
    pytest.skip(f"the bipose binary {why}: cargo build -p bipose, or set BIPOSE_BIN")


def _config(tmp_path):
    cfg = {
        "name": "export-e2e",
        "model": {"preset": "tiny"},
        "dataset": {
            "name": "export-e2e-data", "kind": "synth", "root": str(tmp_path / "data"), "objects": [1, 2],
            "synth": {
                "test_per_object": 3, "seed": 5, "obj_ids": [1, 2], "write_full_masks": False,
                "camera": {"fx": 286.0, "fy": 287.0, "cx": 160.0, "cy": 120.0, "width": 320, "height": 240},
                "distance_range": [0.45, 0.75], "view": {"min_pixels": 150},
            },
        },
        "train": {"epochs": 2, "samples_per_epoch": 128, "val_samples": 0, "lr": 1e-3,
                  "lr_milestones": [[0, 1.0]], "seed": 3},
    }
    p = tmp_path / "run.json"
    p.write_text(json.dumps(cfg))
    return str(p)


def _env():
    return dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=PYDIR)


def _train_cmd(shards, out, *extra):
    return [sys.executable, "-m", "bipose_torch.train", "--quiet", "--shards", shards, "--out", out,
            "--epochs", str(EPOCHS), "--samples-per-epoch", str(PER_EPOCH), "--lr", "1e-3", "--seed", "2", *extra]


def _ranks(pid):
    """The processes mp.spawn started for the launcher `pid` (Linux /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            if ppid != pid:
                continue
            with open(f"/proc/{d}/cmdline", "rb") as f:
                if b"spawn_main" in f.read():
                    out.append(int(d))
        except (OSError, ValueError, IndexError):
            pass
    return sorted(out)


def _state(out):
    try:
        with open(os.path.join(out, "last", "state.json")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="finding the spawned ranks needs /proc")
def test_export_train_eval_and_killed_rank_resumes(tmp_path):
    exe = _bipose()
    cfg = _config(tmp_path)
    shards = str(tmp_path / "shards")
    r = subprocess.run([exe, "export-samples", "--config", cfg, "--out", shards, "--samples", str(SAMPLES),
                        "--shard-size", str(SHARD)], capture_output=True, text=True, check=True)
    assert "wrote 4 shards (256 samples" in r.stdout, r.stdout + r.stderr
    with open(os.path.join(shards, "index.json")) as f:
        index = json.load(f)
    assert [s["count"] for s in index["shards"]] == [SHARD] * 4
    data = ShardSet(shards)
    assert len(data) == SAMPLES
    stream = np.concatenate([st.read(os.path.join(shards, s["file"]))[0]["index"] for s in index["shards"]])
    assert np.array_equal(stream, np.arange(SAMPLES)), "shards in stream order"
    assert set(np.unique(data.t["obj_id"])) <= {1, 2}
    k, n = data.t["points"].shape[:2]
    assert data.t["rgb"].shape == (k, 3, 32, 32) and n == 128
    mcfg = os.path.join(shards, "model_config.json")

    # The reference: one process, uninterrupted.
    ref = str(tmp_path / "ref")
    subprocess.run(_train_cmd(shards, ref, "--config", mcfg), check=True, cwd=PYDIR, env=_env())
    steps = EPOCHS * (PER_EPOCH // 4)  # tiny: accumulate 4
    assert _state(ref)["global_step"] == steps

    # Two ranks; one is killed once the first epoch's checkpoint is written.
    run = str(tmp_path / "ddp")
    port = str(29600 + os.getpid() % 1000)
    p = subprocess.Popen(_train_cmd(shards, run, "--config", mcfg, "--spawn", "2", "--port", port),
                         cwd=PYDIR, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.time() + 90
    killed = None
    while time.time() < deadline and p.poll() is None:
        s = _state(run)
        if s and s["epochs_done"] >= 1:
            ranks = _ranks(p.pid)
            if ranks:
                killed = ranks[-1]
                os.kill(killed, signal.SIGKILL)
                break
        time.sleep(0.05)
    log = p.communicate(timeout=60)[0].decode(errors="replace")
    assert killed is not None, f"no rank to kill (launcher exit {p.returncode}):\n{log}"
    assert p.returncode != 0, f"the launcher must fail when a rank dies:\n{log}"
    before = _state(run)
    assert 1 <= before["epochs_done"] < EPOCHS, before
    subprocess.run(_train_cmd(shards, run, "--resume", "--spawn", "2", "--port", port),
                   check=True, cwd=PYDIR, env=_env())
    after = _state(run)
    assert after["epochs_done"] == EPOCHS and after["global_step"] == steps, after
    w, wr = (st.read(os.path.join(d, "last", "weights.safetensors"))[0] for d in (run, ref))
    worst = max((errors(w[k], wr[k]) for k in wr), key=lambda e: e[1])
    record("export", "killed_2rank_resume_vs_1proc_weights", *worst)
    assert worst[1] <= 2e-4, worst

    # bipose scores the resumed checkpoint on the dataset's test split.
    ev = subprocess.run([exe, "eval", "--dataset", f"bop:{tmp_path / 'data'}", "--checkpoint",
                         os.path.join(run, "last"), "--out", str(tmp_path / "eval"), "--no-bop-ar"],
                        capture_output=True, text=True, check=True)
    m = re.search(r"ADD\(-S\)<0\.1d ALL ([0-9.]+) %", ev.stdout)
    assert m, ev.stdout + ev.stderr
    assert "6 GT instances" in ev.stdout, ev.stdout
    print(f"killed rank {killed} after {before['epochs_done']} epochs; resumed vs uninterrupted weights: max abs "
          f"{worst[0]:.2e}, rel {worst[1]:.2e}; bipose eval: ADD(-S)<0.1d ALL {m.group(1)} %")
