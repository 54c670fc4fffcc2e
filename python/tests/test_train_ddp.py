"""`python -m bipose_torch.train`: 2 spawned gloo ranks × batch B give the same weights as
1 process × 2B (within 1e-5), the checkpoint loads in bipose, and a resumed run equals an
uninterrupted one."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import PYDIR, errors, read_fixture, record
from bipose_torch import safetensors_io as st
from bipose_torch.data import write_shard


def _shards(fixtures, tmp_path):
    d = fixtures("tiny-train")
    fx = read_fixture(d)
    with open(os.path.join(d, "checkpoint", "config.json")) as f:
        cfg = json.load(f)
    samples = []
    k = 0
    while f"s{k}.rgb" in fx:
        p = f"s{k}."
        samples.append({
            "rgb": fx[p + "rgb"][0], "points": fx[p + "points"], "normals": fx[p + "normals"],
            "choose": fx[p + "choose"], "obj_id": cfg["object_ids"][int(fx[p + "cls"][0])],
            "gt_r": fx[p + "gt_r"], "gt_t": fx[p + "gt_t"], "symmetric": k % 4 == 3,
        })
        k += 1
    shards = tmp_path / "shards"
    shards.mkdir()
    write_shard(str(shards / "a.safetensors"), samples[:5])
    write_shard(str(shards / "b.safetensors"), samples[5:])
    with open(os.path.join(d, "checkpoint", "objects.json")) as f:
        (shards / "objects.json").write_text(f.read())
    return d, str(shards)


def _train(args, env_threads=1):
    env = dict(os.environ, OMP_NUM_THREADS=str(env_threads))
    subprocess.run([sys.executable, "-m", "bipose_torch.train", "--quiet"] + args, check=True, cwd=PYDIR, env=env)


def _weights(out):
    return st.read(os.path.join(out, "last", "weights.safetensors"))[0]


def test_two_ranks_equal_one_process(fixtures, export_parity, tmp_path):
    d, shards = _shards(fixtures, tmp_path)
    # tiny: accumulate = 4 → 1 process × 4 samples, or 2 ranks × 2 samples per step; 2 steps per
    # epoch, 2 epochs, the second one past the symmetric switch.
    common = ["--shards", shards, "--init", os.path.join(d, "checkpoint"), "--epochs", "2", "--lr", "1e-3", "--seed", "3"]
    one, two = str(tmp_path / "one"), str(tmp_path / "two")
    _train(common + ["--out", one])
    _train(common + ["--out", two, "--spawn", "2", "--port", str(29500 + os.getpid() % 1000)])
    w1, w2 = _weights(one), _weights(two)
    assert sorted(w1) == sorted(w2)
    worst = (0.0, 0.0)
    init = st.read(os.path.join(d, "checkpoint", "weights.safetensors"))[0]
    moved = 0
    for n in w1:
        a, r = errors(w2[n], w1[n])
        worst = max(worst, (a, r), key=lambda x: x[1])
        assert r <= 1e-5, (n, a, r)
        moved += not np.array_equal(w1[n], init[n])
    assert moved > len(w1) // 2, "training changed the weights"
    record("ddp", "2x2_vs_1x4_weights", *worst)
    with open(os.path.join(one, "last", "state.json")) as f:
        s = json.load(f)
    assert s["epochs_done"] == 2 and s["global_step"] == 4
    # bipose loads the checkpoint (weights and Adam state, names and shapes checked).
    back = tmp_path / "back.safetensors"
    subprocess.run([export_parity, "roundtrip", os.path.join(one, "last"), str(back)], check=True)
    with open(back, "rb") as f, open(os.path.join(one, "last", "weights.safetensors"), "rb") as g:
        assert f.read() == g.read()


def test_resume_equals_uninterrupted(fixtures, tmp_path):
    d, shards = _shards(fixtures, tmp_path)
    common = ["--shards", shards, "--init", os.path.join(d, "checkpoint"), "--lr", "1e-3", "--seed", "4"]
    full, part = str(tmp_path / "full"), str(tmp_path / "part")
    _train(common + ["--out", full, "--epochs", "2"])
    _train(common + ["--out", part, "--epochs", "1"])
    _train(["--shards", shards, "--out", part, "--resume", "--epochs", "2", "--lr", "1e-3", "--seed", "4"])
    wf, wp = _weights(full), _weights(part)
    for n in wf:
        assert np.array_equal(wf[n], wp[n]), n
