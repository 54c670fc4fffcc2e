"""Fixtures written by the Rust side (`crates/model/examples/export_parity.rs`).

The example is built once (`cargo build -p bipose-model --example export_parity`) unless
`BIPOSE_EXPORT_PARITY` names a built binary; each case's fixture folder is written once per test
session under a temporary directory.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
PYDIR = os.path.dirname(HERE)
ROOT = os.path.dirname(PYDIR)
sys.path.insert(0, PYDIR)

from bipose_torch import safetensors_io as st  # noqa: E402

torch.set_num_threads(1)

#: Network cases: name → arguments of `export_parity fixture`. `cfg:` entries are a preset with
#: JSON overrides, written to a config file first.
CASES = {
    "tiny": ["--preset", "tiny", "--seed", "3"],
    "small": ["--preset", "small", "--seed", "5"],
    "synth-lmo": ["--checkpoint", os.path.join(ROOT, "weights", "synth-lmo", "best"), "--seed", "1"],
    "synth-lmo-last": ["--checkpoint", os.path.join(ROOT, "weights", "synth-lmo", "last"), "--seed", "2"],
    "synth-lm": ["--checkpoint", os.path.join(ROOT, "weights", "synth-lm", "best"), "--seed", "4"],
    "tiny-gccn-weighted": {"preset": "tiny", "seed": 6, "set": {
        "attention.source": "gccn", "attention.mode": "weighted", "attention.loss": "kl",
        "broadcast_as_bias": False, "heads.rotation": "6d", "loss.rotation_weight": 0.05,
        "attention.map.temperature": {"kind": "learnable", "init": 0.2},
    }},
    "tiny-none": {"preset": "tiny", "seed": 7, "set": {
        "attention.source": "none", "loss.symmetric_targets": "nearest_symmetry", "loss.rotation_weight": 0.1,
    }},
    "tiny-psn-weighted-inv": {"preset": "tiny", "seed": 8, "set": {
        "attention.mode": "weighted", "attention.for_regression": False, "attention.psn_input": "invariant",
        "attention.psn.in_dim": 14,
    }},
}
#: Cases only some tests use (not parametrised over).
EXTRA = {
    "tiny-train": ["--preset", "tiny", "--seed", "11", "--samples", "8"],
}
if os.environ.get("BIPOSE_PARITY_BIG"):
    CASES["cpu"] = ["--preset", "cpu", "--seed", "9"]
    CASES["paper"] = ["--preset", "paper", "--seed", "10"]


def _binary() -> str:
    b = os.environ.get("BIPOSE_EXPORT_PARITY")
    if b:
        return b
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    path = os.path.join(target, "debug", "examples", "export_parity")
    env = dict(os.environ)
    env.setdefault("CARGO_BUILD_JOBS", "1")
    subprocess.run(["cargo", "build", "-q", "-p", "bipose-model", "--example", "export_parity"], cwd=ROOT, check=True, env=env)
    return path


@pytest.fixture(scope="session")
def export_parity() -> str:
    return _binary()


def _set(cfg: dict, key: str, value) -> None:
    parts = key.split(".")
    d = cfg
    for p in parts[:-1]:
        d = d[p]
    d[parts[-1]] = value


@pytest.fixture(scope="session")
def fixture_root(tmp_path_factory):
    return tmp_path_factory.mktemp("bipose-parity")


_made = {}


def make_fixture(binary: str, root, name: str) -> str:
    if name in _made:
        return _made[name]
    out = os.path.join(str(root), name)
    spec = CASES.get(name) or EXTRA[name]
    if isinstance(spec, dict):
        with open(os.path.join(ROOT, "configs", f"model-{spec['preset']}.json")) as f:
            cfg = json.load(f)
        for k, v in spec["set"].items():
            _set(cfg, k, v)
        os.makedirs(out, exist_ok=True)
        cpath = os.path.join(out, "config-in.json")
        with open(cpath, "w") as f:
            json.dump(cfg, f, indent=2)
        args = ["--config", cpath, "--seed", str(spec["seed"])]
    else:
        args = spec
    subprocess.run([binary, "fixture", out] + args, check=True)
    _made[name] = out
    return out


@pytest.fixture(scope="session")
def fixtures(export_parity, fixture_root):
    """`fixtures(name)` → the case's folder (`checkpoint/`, `fixture.safetensors`)."""
    return lambda name: make_fixture(export_parity, fixture_root, name)


def read_fixture(d: str):
    return st.read(os.path.join(d, "fixture.safetensors"))[0]


def sample_inputs(fx: dict, k: int, device="cpu"):
    """The network inputs of sample k as a batch of one."""
    p = f"s{k}."
    t = lambda n: torch.from_numpy(fx[p + n]).unsqueeze(0).to(device)
    return dict(
        rgb=torch.from_numpy(fx[p + "rgb"]).to(device),
        points=t("points"),
        normals=t("normals"),
        choose=t("choose").long(),
        model_points=t("model_points"),
        model_normals=t("model_normals"),
        model_colors=t("model_colors"),
        cls=torch.from_numpy(fx[p + "cls"]).long().to(device),
    )


def num_samples(fx: dict) -> int:
    k = 0
    while f"s{k}.rgb" in fx:
        k += 1
    return k


def errors(got, ref):
    """`(max |got − ref|, that over max |ref|)`."""
    got = np.asarray(got, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    assert got.shape == ref.shape, (got.shape, ref.shape)
    err = float(np.abs(got - ref).max()) if got.size else 0.0
    scale = float(np.abs(ref).max()) if ref.size else 0.0
    return err, err / scale if scale > 0 else err


REPORT = {}


def record(case: str, what: str, abs_err: float, rel_err: float) -> None:
    REPORT.setdefault(case, {})[what] = (abs_err, rel_err)


def pytest_sessionfinish(session, exitstatus):
    path = os.environ.get("BIPOSE_PARITY_REPORT")
    if path and REPORT:
        with open(path, "w") as f:
            json.dump(REPORT, f, indent=1, sort_keys=True)
