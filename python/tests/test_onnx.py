"""The ONNX export run with onnxruntime on CPU, against the Rust forward (1e-4 relative)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import PYDIR, errors, num_samples, read_fixture, record

ort = pytest.importorskip(
    "onnxruntime",
    reason="onnxruntime is not installed (/usr/bin/python3 -m pip install onnxruntime --break-system-packages); the ONNX parity test is skipped",
)

TOL = 1e-4


@pytest.mark.parametrize("case", ["tiny", "synth-lmo", "tiny-gccn-weighted"])
def test_onnx_matches_rust(case, fixtures, tmp_path):
    d = fixtures(case)
    fx = read_fixture(d)
    out = str(tmp_path / f"{case}.onnx")
    # The command line, as a user runs it.
    subprocess.run(
        [sys.executable, "-m", "bipose_torch.export_onnx", "--checkpoint", os.path.join(d, "checkpoint"), "--out", out, "--check"],
        check=True, cwd=PYDIR, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(out, so, providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]
    k_all = num_samples(fx)
    # Both samples in one batch: the batch dimension is dynamic.
    feed = {
        "rgb": np.concatenate([fx[f"s{k}.rgb"] for k in range(k_all)]),
        "choose": np.stack([fx[f"s{k}.choose"] for k in range(k_all)]).astype(np.int64),
        "cls": np.concatenate([fx[f"s{k}.cls"] for k in range(k_all)]).astype(np.int64),
    }
    for n in ("points", "normals", "model_points", "model_normals", "model_colors"):
        feed[n] = np.stack([fx[f"s{k}.{n}"] for k in range(k_all)])
    res = dict(zip(names, sess.run(None, feed)))
    worst = {}
    for k in range(k_all):
        for n in names:
            a, r = errors(res[n][k], fx[f"s{k}.out.{n}"])
            wa, wr = worst.get(n, (0.0, 0.0))
            worst[n] = (max(wa, a), max(wr, r))
    for n, (a, r) in worst.items():
        record(case, "onnx." + n, a, r)
    bad = {n: v for n, v in worst.items() if v[1] > TOL}
    assert not bad, bad
